"""sonar: publishes sonar pings.

Sources: "sim" renders them from the simulated world's truth (the only adapter that reads
it) and can also send each as an 83B datagram, as DeltaT.exe does, or be an Oculus head on
TCP; "udp" receives 83B datagrams from DeltaT.exe (or the simulator); "oculus" is a client of a
Blueprint Subsea Oculus M-series head (or the simulated one); "file" replays a recorded file
(83B, ARIS, or a captured Oculus stream: files.py) at the pace it was recorded. Every source publishes the same SonarPing. A datagram or
message that is not a valid ping is rejected with the reason logged and counted; the service
carries on.
"""

from __future__ import annotations

import datetime as dt
import logging
import socket
from dataclasses import dataclass, replace

import numpy as np

from ...schemas import messages as m
from ..config import ConfigError
from ..links import host_port
from .. import walls
from ..runtime import Service
from . import deltat, files, oculus
from .core import Shoal, SonarParams, render_ping
from .oculus_link import OculusClient, OculusHead, OculusLink

log = logging.getLogger(__name__)
SOURCES = ("sim", "udp", "oculus", "file")
EPOCH = dt.datetime(2000, 1, 1)  # 83B time of simulated stamp 0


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
        return cls.subscribes if params.source == "sim" else ()  # only the simulated head reads the truth

    def __init__(self, params: SonarServiceParams, bus):
        super().__init__(params, bus)
        self.period_s = 1.0 / params.rate_hz if params.source == "sim" else 0.01
        self.oculus_client = OculusClient(params.oculus) if params.source == "oculus" else None
        self.oculus_head = OculusHead(params.oculus) if params.oculus.serve else None
        if self.oculus_client is not None:
            log.info("sonar: Oculus client for %s", params.oculus.address if params.oculus.address != "auto" else
                     f"the head its status broadcasts on udp {params.oculus.status_listen} give")
        self.rng = np.random.default_rng(params.seed)
        sp = params.sonar
        # fish and bubbles: their own random stream, so turning them on changes nothing else
        self.shoal = Shoal(sp, np.random.default_rng([params.seed, 1])) \
            if sp.fish_rate_hz > 0 and sp.model == "realistic" else None
        if params.source == "sim":
            # a ping of an empty world, from a generator of its own: the model's tables (the
            # speckle's quantiles: 58 ms) are built now, not on the first ping of the run
            render_ping(sp, np.zeros(2), 0.0, [], np.random.default_rng(0))
        self.truth: m.Truth | None = None
        self.ping_number = 0
        self.rejected_83b = 0
        self.emitter = self.receiver = None
        self.records: list[tuple[float, m.SonarPing]] = []
        self.next_record = 0
        self.replay_origin: tuple[float, float] | None = None  # (now, the recorded time) at the start
        if params.emit_83b:
            self.emit_to = host_port(params.emit_83b, "emit_83b")
            self.emitter = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if params.source == "udp":
            self.receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.receiver.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            self.receiver.bind(host_port(params.listen, "listen"))
            self.receiver.setblocking(False)
            log.info("sonar: receiving 83B on udp %s", params.listen)
        if params.source == "file":
            try:
                self.records = list(files.read_pings(params.path))
            except files.SonarFileError as exc:
                raise ConfigError(f"sonar: cannot replay {params.path}: {exc}") from None
            log.info("sonar: replaying %d pings from %s", len(self.records), params.path)

    def on_message(self, suffix, msg, now):
        self.truth = msg

    def iterate(self, now):
        if self.params.source == "sim":
            self._simulate()
        elif self.params.source == "udp":
            self._receive(now)
        elif self.params.source == "oculus":
            self._receive_oculus(now)
        else:
            self._replay(now)

    def _simulate(self):
        t = self.truth
        if t is None:
            return
        sp = self.params.sonar
        position = np.array([t.x_m, t.y_m])
        transients = self.shoal.step(t.stamp_s, position, t.heading_rad) if self.shoal else ()
        image = render_ping(sp, position, t.heading_rad, [(o.x_m, o.y_m, o.radius_m) for o in t.obstacles],
                            self.rng, transients, [walls.of_message(w) for w in t.walls])
        if self.emitter is not None:
            when = EPOCH + dt.timedelta(seconds=round(t.stamp_s, 2))
            datagram = deltat.encode(self.ping_number, when, image, sp.beam_angles_rad, sp.range_resolution_m,
                                     sp.max_range_m, sp.sound_speed_m_s, sp.frequency_hz)
            try:
                self.emitter.sendto(datagram, self.emit_to)
            except OSError as exc:
                log.warning("sonar: cannot send 83B to %s: %s", self.params.emit_83b, exc)
        if self.oculus_head is not None:
            self.oculus_head.send(self.ping_number, image, sp.beam_angles_rad, sp.range_resolution_m,
                                  sp.sound_speed_m_s, sp.frequency_hz, t.stamp_s)
        if self.params.publish:
            self._publish(t.stamp_s, self.ping_number, image, sp.beam_angles_rad, sp.range_resolution_m,
                          sp.sound_speed_m_s, sp.frequency_hz)
        self.ping_number += 1

    def _receive(self, now):
        while True:
            try:
                data = self.receiver.recv(1 << 17)
            except BlockingIOError:
                return
            try:
                r = deltat.decode(data)
            except deltat.DeltaTError as exc:
                self.rejected_83b += 1
                if self.rejected_83b <= 10 or self.rejected_83b % 100 == 0:
                    log.warning("sonar: rejected an 83B datagram (%d so far): %s", self.rejected_83b, exc)
                continue
            self._publish_record(r, now)

    def _receive_oculus(self, now):
        for r in self.oculus_client.poll():
            try:
                image = oculus.sonar_image(r)
                angles = r.bearings_rad.astype(np.float32)
                self.ping_number += 1
                self._publish(now, r.ping_id, image, angles, r.range_resolution_m, r.speed_of_sound_m_s,
                              r.frequency_hz)
            except ValueError as exc:  # what SonarPing itself refuses (a single beam, say)
                self.oculus_client.reject("ping", exc)

    def poll(self, now):
        if self.oculus_head is not None:
            self.oculus_head.poll()  # a client's fire messages, between pings

    def _replay(self, now):
        if self.next_record >= len(self.records):
            if not self.params.loop or not self.records:
                return
            self.next_record, self.replay_origin = 0, None
        if self.replay_origin is None:
            self.replay_origin = (now, self.records[self.next_record][0])
        t0, first = self.replay_origin
        while self.next_record < len(self.records):
            when, ping = self.records[self.next_record]
            if when - first > now - t0:
                return  # at the pace it was recorded
            self.ping_number += 1  # pings published
            self.bus.publish("sensors/sonar/ping", replace(ping, stamp_s=max(0.0, now)))
            self.next_record += 1

    def _publish_record(self, r: deltat.Record, now):
        self.ping_number += 1  # pings published
        self._publish(now, r.ping_number, r.intensities, r.beam_angles_rad, r.range_resolution_m,
                      r.sound_speed_m_s, r.frequency_hz)

    def _publish(self, stamp, ping_number, image, angles, resolution, sound_speed, frequency):
        self.bus.publish("sensors/sonar/ping", m.SonarPing(
            stamp_s=max(0.0, stamp), ping_number=ping_number, intensities=image, beam_angles_rad=angles,
            range_resolution_m=resolution, sound_speed_m_s=sound_speed, frequency_hz=frequency))

    def shutdown(self, now):
        for s in (self.emitter, self.receiver, self.oculus_client, self.oculus_head):
            if s is not None:
                s.close()

    def detail(self):
        out = {"pings": self.ping_number, "rejected_83b": self.rejected_83b, "replayed": self.next_record}
        if self.oculus_client is not None:
            out.update(rejected_oculus=self.oculus_client.rejected, oculus_connected=float(self.oculus_client.connected),
                       oculus_connections=self.oculus_client.connections)
        if self.oculus_head is not None:
            out.update(oculus_client=float(self.oculus_head.client is not None), oculus_dropped=self.oculus_head.dropped)
        return out
