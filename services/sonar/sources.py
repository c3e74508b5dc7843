"""Where the sonar service's pings come from, one class a source, chosen by config (`source`).

A source is asked for the pings that have come (or been made) at each of the service's
ticks, as SonarPings to publish. "sim" renders them from the simulated world's truth (the
only source that reads it), and may also send each as an 83B datagram, as DeltaT.exe does,
or be an Oculus head on TCP; "udp" receives 83B datagrams from DeltaT.exe (or the
simulator); "oculus" is a client of a Blueprint Subsea Oculus M-series head (or the
simulated one); "file" replays a recorded file (83B, ARIS, or a captured Oculus stream) at
the pace it was recorded. A datagram or message that is not a valid ping is rejected with
the reason logged and counted; the source carries on.
"""

from __future__ import annotations

import datetime as dt
import logging
import math
import socket
from dataclasses import replace

import numpy as np

from ...schemas import messages as m
from ..shared import walls
from ..shell.config import ConfigError
from ..instruments.links import host_port
from . import deltat, files, oculus
from .core import Shoal, render_ping
from .oculus_link import OculusClient, OculusHead

log = logging.getLogger(__name__)
EPOCH = dt.datetime(2000, 1, 1)  # 83B time of simulated stamp 0


def sonar_ping(stamp, ping_number, image, angles, resolution, sound_speed, frequency,
               beam_width_rad: float = -1.0) -> m.SonarPing:
    return m.SonarPing(stamp_s=max(0.0, stamp), ping_number=ping_number, intensities=image, beam_angles_rad=angles,
                       range_resolution_m=resolution, sound_speed_m_s=sound_speed, frequency_hz=frequency,
                       beam_width_rad=beam_width_rad)


class Source:
    reads_truth = False
    period_s = 0.01  # how often the service asks: a head's pings are taken as they come

    def pings(self, now: float) -> list[m.SonarPing]:
        return []

    def on_truth(self, truth: m.Truth) -> None:
        pass

    def poll(self, now: float) -> None:
        """Every pass of the service's main loop, between ticks."""

    def close(self) -> None:
        pass

    def detail(self) -> dict:
        return {}


class SimulatedHead(Source):
    """The simulated instrument: a ping of the truth at each tick (`rate_hz`)."""

    reads_truth = True

    def __init__(self, params):
        self.params, sp = params, params.sonar
        self.period_s = 1.0 / params.rate_hz
        self.rng = np.random.default_rng(params.seed)
        # fish and bubbles: their own random stream, so turning them on changes nothing else
        self.shoal = Shoal(sp, np.random.default_rng([params.seed, 1])) \
            if sp.fish_rate_hz > 0 and sp.model == "realistic" else None
        # a ping of an empty world, from a generator of its own: the model's tables (the
        # speckle's quantiles) are built now, not on the first ping of the run
        render_ping(sp, np.zeros(2), 0.0, [], np.random.default_rng(0))
        self.truth: m.Truth | None = None
        self.ping_number = 0
        self.emitter = None
        if params.emit_83b:
            self.emit_to = host_port(params.emit_83b, "emit_83b")
            self.emitter = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.oculus_head = OculusHead(params.oculus) if params.oculus.serve else None

    def on_truth(self, truth):
        self.truth = truth

    def pings(self, now):
        t = self.truth
        if t is None:
            return []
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
        out = [sonar_ping(t.stamp_s, self.ping_number, image, sp.beam_angles_rad, sp.range_resolution_m,
                          sp.sound_speed_m_s, sp.frequency_hz, math.radians(sp.beam_width_deg))] \
            if self.params.publish else []
        self.ping_number += 1
        return out

    def poll(self, now):
        if self.oculus_head is not None:
            self.oculus_head.poll()  # a client's fire messages, between pings

    def close(self):
        for s in (self.emitter, self.oculus_head):
            if s is not None:
                s.close()

    def detail(self):
        made = {"pings": self.ping_number}  # made, whether published or only sent as 83B
        if self.oculus_head is None:
            return made
        return {**made, "oculus_client": float(self.oculus_head.client is not None),
                "oculus_dropped": self.oculus_head.dropped}


def configured_beam_width_rad(params) -> float:
    """A real head's beam width as its config gives it (-1: not known)."""
    return math.radians(params.beam_width_deg) if params.beam_width_deg > 0 else -1.0


class DeltaTReceiver(Source):
    """83B datagrams from DeltaT.exe (or the simulator's emitter) on `listen`."""

    def __init__(self, params):
        self.beam_width_rad = configured_beam_width_rad(params)
        self.rejected = 0
        self.receiver = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.receiver.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.receiver.bind(host_port(params.listen, "listen"))
        self.receiver.setblocking(False)
        log.info("sonar: receiving 83B on udp %s", params.listen)

    def pings(self, now):
        out = []
        while True:
            try:
                data = self.receiver.recv(1 << 17)
            except BlockingIOError:
                return out
            try:
                r = deltat.decode(data)
            except deltat.DeltaTError as exc:
                self.rejected += 1
                if self.rejected <= 10 or self.rejected % 100 == 0:
                    log.warning("sonar: rejected an 83B datagram (%d so far): %s", self.rejected, exc)
                continue
            out.append(sonar_ping(now, r.ping_number, r.intensities, r.beam_angles_rad, r.range_resolution_m,
                                  r.sound_speed_m_s, r.frequency_hz, self.beam_width_rad))

    def close(self):
        self.receiver.close()

    def detail(self):
        return {"rejected_83b": self.rejected}


class OculusSource(Source):
    """A client of an Oculus M-series head: what it asks of it, and the pings it sends."""

    def __init__(self, params):
        self.beam_width_rad = configured_beam_width_rad(params)
        self.oculus_client = OculusClient(params.oculus)
        log.info("sonar: Oculus client for %s", params.oculus.address if params.oculus.address != "auto" else
                 f"the head its status broadcasts on udp {params.oculus.status_listen} give")

    def pings(self, now):
        out = []
        for r in self.oculus_client.poll():
            try:
                out.append(sonar_ping(now, r.ping_id, oculus.sonar_image(r), r.bearings_rad.astype(np.float32),
                                      r.range_resolution_m, r.speed_of_sound_m_s, r.frequency_hz, self.beam_width_rad))
            except ValueError as exc:  # what SonarPing itself refuses (a single beam, say)
                self.oculus_client.reject("ping", exc)
        return out

    def close(self):
        self.oculus_client.close()

    def detail(self):
        c = self.oculus_client
        return {"rejected_oculus": c.rejected, "oculus_connected": float(c.connected),
                "oculus_connections": c.connections}


class FileReplay(Source):
    """A recording's pings at the pace they were recorded, stamped with the time now."""

    def __init__(self, params):
        self.beam_width_rad = configured_beam_width_rad(params)
        self.loop = params.loop
        try:
            self.records = list(files.read_pings(params.path))
        except files.SonarFileError as exc:
            raise ConfigError(f"sonar: cannot replay {params.path}: {exc}") from None
        log.info("sonar: replaying %d pings from %s", len(self.records), params.path)
        self.next_record = 0
        self.origin: tuple[float, float] | None = None  # (now, the recorded time) at the start

    def pings(self, now):
        if self.next_record >= len(self.records):
            if not self.loop or not self.records:
                return []
            self.next_record, self.origin = 0, None
        if self.origin is None:
            self.origin = (now, self.records[self.next_record][0])
        t0, first = self.origin
        out = []
        while self.next_record < len(self.records):
            when, ping = self.records[self.next_record]
            if when - first > now - t0:
                break  # at the pace it was recorded
            out.append(replace(ping, stamp_s=max(0.0, now), beam_width_rad=self.beam_width_rad))
            self.next_record += 1
        return out

    def detail(self):
        return {"replayed": self.next_record}


SOURCES = {"sim": SimulatedHead, "udp": DeltaTReceiver, "oculus": OculusSource, "file": FileReplay}
