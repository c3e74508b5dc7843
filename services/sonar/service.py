"""sonar: publishes sonar pings, from the source its config names (sources.py: the simulated
head, DeltaT 83B datagrams, an Oculus head, or a recorded file). Every source publishes the
same SonarPing."""

from __future__ import annotations

from dataclasses import dataclass

from ..instruments.links import host_port
from ..shell.runtime import Service
from . import deltat, files
from .core import SonarParams
from .oculus_link import OculusLink
from .sources import SOURCES


@dataclass(frozen=True)
class SonarServiceParams:
    source: str = "sim"  # "sim", "udp" (83B datagrams), "oculus" or "file" (a recorded file)
    rate_hz: float = 10.0  # sim: pings per second
    seed: int = 2  # sim: the noise's random generator
    sonar: SonarParams = SonarParams()  # sim: the simulated instrument
    emit_83b: str = ""  # sim: also send every ping as an 83B datagram to HOST:PORT
    publish: bool = True  # sim: publish the pings (false when a "udp" sonar publishes what it sends)
    listen: str = "0.0.0.0:4040"  # udp: where DeltaT.exe sends its 83B datagrams
    path: str = ""  # file: the recording (83B, .aris, or a captured Oculus stream)
    loop: bool = False  # file: start again at its end
    oculus: OculusLink = OculusLink()  # oculus: the head and what to ask of it; sim: `serve` to be one
    # udp, oculus, file: the head's horizontal beam width, carried on its pings for segmentation
    # and the planner (the DeltaT's and an Oculus M750d's at 750 kHz are about 1 degree); -1: not
    # known, and they use their own. The simulated head carries its own (sonar.beam_width_deg)
    beam_width_deg: float = -1.0

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {', '.join(SOURCES)}, not {self.source!r}")
        limit = self.sonar.max_ping_rate_hz
        if not (0 < self.rate_hz <= limit):
            raise ValueError(f"rate_hz must be in (0, {limit:.1f}]: at {self.sonar.max_range_m:g} m range an echo "
                             f"takes {2 * self.sonar.max_range_m / self.sonar.sound_speed_m_s * 1e3:.0f} ms to return")
        if self.emit_83b:
            host_port(self.emit_83b, "emit_83b")
            if self.sonar.n_beams > deltat.MAX_BEAMS:
                raise ValueError(f"emit_83b: 83B holds at most {deltat.MAX_BEAMS} beams, not {self.sonar.n_beams}")
        if self.source == "udp":
            host_port(self.listen, "listen")
        if not (self.beam_width_deg == -1.0 or 0 < self.beam_width_deg < 90):
            raise ValueError(f"beam_width_deg must be -1 (not known) or in (0, 90), not {self.beam_width_deg}")
        if self.oculus.serve and self.source != "sim":
            raise ValueError("oculus.serve (the simulated head) needs source 'sim'")
        if self.source == "file":
            if not self.path:
                raise ValueError("source 'file' needs path, the recording to replay")
            try:
                next(files.read_pings(self.path), None)  # the first ping, before any session opens
            except files.SonarFileError as exc:
                raise ValueError(f"cannot replay {self.path}: {exc}") from None


class Sonar(Service):
    name = "sonar"
    Params = SonarServiceParams
    subscribes = ("sim/truth",)
    publishes = ("sensors/sonar/ping",)

    @classmethod
    def subscribes_for(cls, params):
        return cls.subscribes if SOURCES[params.source].reads_truth else ()  # only the simulated head reads the truth

    def __init__(self, params: SonarServiceParams, bus):
        super().__init__(params, bus)
        self.source = SOURCES[params.source](params)
        self.period_s = self.source.period_s
        self.published = 0

    def on_message(self, suffix, msg, now):
        self.source.on_truth(msg)

    def iterate(self, now):
        for ping in self.source.pings(now):
            self.bus.publish("sensors/sonar/ping", ping)
            self.published += 1

    def poll(self, now):
        self.source.poll(now)

    def shutdown(self, now):
        self.source.close()

    def detail(self):
        return {"pings": self.published, "rejected_83b": 0, "replayed": 0, **self.source.detail()}
