"""The GPS and heading instrument adapters: services that read a real instrument's protocol
and publish what the estimator and guidance read, `sensors/gps/fix` and
`sensors/ahrs/heading`.

- `gps`: NMEA 0183 (GGA, RMC, VTG) over a serial port or UDP, or gpsd's JSON over TCP
  (`?WATCH={"enable":true,"json":true}`, TPV and SKY reports). With `heading = true` the
  same NMEA stream's HDT/HDG/THS are published too (a GNSS compass on one port).
- `heading`: NMEA HDT, HDG (magnetic, corrected by the variation) or THS over serial or UDP.

Bytes that are not sentences, bad checksums, fixes of too low a quality or that jump
further than the vehicle could have moved are refused, counted by reason in the status
and logged (rate limited); nothing crashes. A device that goes away is reopened with
backoff (services/instruments/links.py). Fixes are stamped on the service's clock when they arrive;
their age (the receiver's time against this computer's) is measured on the wall clock.
"""

from __future__ import annotations

import json
import logging
import math
import statistics
import time
from collections import deque
from dataclasses import dataclass

from ...schemas import messages as m
from .links import Link, LinkParams
from ..shell.runtime import Service
from . import nmea

log = logging.getLogger("sonarnav")

GPSD_WATCH = b'?WATCH={"enable":true,"json":true};\n'


def _rate_limited(n: int) -> bool:
    return n <= 5 or n % 100 == 0


@dataclass(frozen=True)
class GpsParams:
    source: str = "nmea"  # "nmea": sentences over `link` (serial or udp); "gpsd": gpsd's JSON over tcp
    link: LinkParams = LinkParams(kind="serial", device="/dev/sonarnav-gps", baud=9600)
    gate: nmea.FixGate = nmea.FixGate()
    heading: bool = False  # also publish HDT/HDG/THS from the same NMEA stream (a GNSS compass)
    magnetic_variation: str = ""  # for HDG without a variation field: e.g. "2.1W"; "": from RMC or refused
    require_checksum: bool = True
    silence_warning_s: float = 3.0  # nothing usable for this long: a warning (once, until it returns)

    def __post_init__(self):
        if self.source not in ("nmea", "gpsd"):
            raise ValueError(f"source must be 'nmea' or 'gpsd', not {self.source!r}")
        if self.source == "nmea" and self.link.kind not in ("serial", "udp"):
            raise ValueError("NMEA comes over a serial or a udp link (link.kind)")
        if self.source == "gpsd" and self.link.kind != "tcp":
            raise ValueError("gpsd is read over tcp: set link.kind = \"tcp\" and link.connect = \"127.0.0.1:2947\"")
        if self.heading and self.source != "nmea":
            raise ValueError("heading = true needs NMEA (gpsd reports no heading sentences)")
        nmea.parse_variation(self.magnetic_variation)
        if self.silence_warning_s <= 0:
            raise ValueError("silence_warning_s must be positive")


@dataclass(frozen=True)
class HeadingParams:
    link: LinkParams = LinkParams(kind="udp", listen="0.0.0.0:10111")
    magnetic_variation: str = ""  # for HDG without a variation field: e.g. "2.1W"
    require_checksum: bool = True
    silence_warning_s: float = 1.0

    def __post_init__(self):
        if self.link.kind not in ("serial", "udp"):
            raise ValueError("headings come over a serial or a udp link (link.kind)")
        nmea.parse_variation(self.magnetic_variation)
        if self.silence_warning_s <= 0:
            raise ValueError("silence_warning_s must be positive")


class InstrumentAdapter(Service):
    """A link, a framer, counters, and the warnings every adapter gives: silent, or bytes
    that never make a sentence (a wrong baud rate)."""

    what = "instrument"

    def __init__(self, params, bus, link: LinkParams):
        super().__init__(params, bus)
        self.counters = nmea.Counters()
        self.framer = nmea.Framer(self.counters)
        self.refused: dict[str, int] = {}
        self.published = 0
        self.latency_ms: deque[float] = deque(maxlen=200)  # bytes in -> message out, wall
        self.last_good_wall = time.monotonic()
        self.silent_warned = False
        self.bad_at_good = 0
        self.garbage_warned_at = 0
        self.link = Link(link, self.name, wake=lambda: self.wake(), on_open=self.on_open).start()

    def on_open(self, link: Link) -> None:
        """In the link's thread, each time it opens."""

    def refuse(self, r: nmea.Refusal) -> None:
        n = self.refused[r.reason] = self.refused.get(r.reason, 0) + 1
        if _rate_limited(n):
            log.warning("%s: refused (%s, %d so far): %s", self.name, r.reason, n, r.detail)

    def _bad(self) -> int:
        c = self.counters
        return c.garbage_bytes + c.checksum_errors + c.malformed

    def good(self) -> None:
        self.last_good_wall = time.monotonic()
        self.bad_at_good = self._bad()
        self.garbage_warned_at = 0
        if self.silent_warned:
            log.info("%s: %s back", self.name, self.what)
            self.silent_warned = False

    def sentences(self, now: float, require_checksum: bool):
        """(message, wall time its bytes arrived) for every valid sentence received."""
        for wall, data in self.link.take():
            for s in self.framer.feed(data):
                msg = nmea.parse(s, self.counters, require_checksum)
                if msg is not None:
                    yield msg, wall

    def watch(self, silence_s: float) -> None:
        quiet = time.monotonic() - self.last_good_wall
        if quiet > silence_s and not self.silent_warned:
            self.silent_warned = True
            why = "the link is down" if not self.link.connected else "nothing usable arrives"
            log.warning("%s: no %s for %.1f s (%s; %s)", self.name, self.what, quiet, self.link.params.describe(), why)
        bad = self._bad() - self.bad_at_good  # since the last good reading
        if self.silent_warned and bad >= self.garbage_warned_at + 200:
            self.garbage_warned_at = bad
            hint = f"check the baud rate ({self.link.params.baud} configured)" if self.link.params.kind == "serial" \
                else "is it NMEA?"
            log.warning("%s: %d bytes or sentences arrive that are not valid NMEA: %s", self.name, bad, hint)

    def sent(self, wall_in: float) -> None:
        self.published += 1
        self.latency_ms.append(1e3 * (time.time() - wall_in))

    def detail(self):
        d = self.counters.as_dict()
        d.update({f"refused_{k}": float(v) for k, v in self.refused.items()})
        d.update(published_readings=float(self.published), link_up=float(self.link.connected),
                 link_opens=float(self.link.opens), link_failures=float(self.link.failures),
                 bytes_in=float(self.link.bytes_in))
        if self.link.reconnect_s:
            d["last_reconnect_s"] = self.link.reconnect_s[-1]
        if self.latency_ms:
            d["latency_ms_median"] = statistics.median(self.latency_ms)
            d["latency_ms_max"] = max(self.latency_ms)
        return d

    def shutdown(self, now):
        self.link.close()


class GpsAdapter(InstrumentAdapter):
    name = "gps"
    Params = GpsParams
    subscribes = ()
    publishes = ("sensors/gps/fix", "sensors/ahrs/heading")
    what = "usable fix"

    @classmethod
    def publishes_for(cls, params):
        return cls.publishes if params.heading else ("sensors/gps/fix",)

    def __init__(self, params: GpsParams, bus):
        self.assembler = nmea.GpsAssembler()
        self.gpsd = nmea.GpsdAssembler()
        self.gate_state = nmea.GateState()
        self.variation = nmea.parse_variation(params.magnetic_variation)
        self.gpsd_lines = bytearray()
        self.last_fix: nmea.Fix | None = None
        super().__init__(params, bus, params.link)

    def on_open(self, link):
        if self.params.source == "gpsd":
            self.gpsd_lines = bytearray()
            link.write(GPSD_WATCH)

    def poll(self, now):
        if self.params.source == "gpsd":
            self._gpsd(now)
        else:
            for msg, wall in self.sentences(now, self.params.require_checksum):
                if msg.talker in nmea.GPS_TALKERS and msg.msgID in nmea.GPS_SENTENCES:
                    fix = self.assembler.sentence(msg, now, time.time())
                    if fix is not None:
                        self._fix(fix, wall)
                elif self.params.heading and msg.msgID in nmea.HEADING_SENTENCES:
                    var = self.variation if self.variation is not None else self.assembler.variation_deg
                    r = nmea.heading_from(msg, now, var)
                    if isinstance(r, nmea.Refusal):
                        self.refuse(r)
                    elif r is not None:
                        self.bus.publish("sensors/ahrs/heading", m.Heading(stamp_s=max(0.0, now),
                                                                           heading_rad=r.heading_rad))
                        self.sent(wall)
                else:
                    self.counters.ignored += 1
        self.watch(self.params.silence_warning_s)

    def _gpsd(self, now):
        for wall, data in self.link.take():
            self.gpsd_lines += data
            *lines, rest = self.gpsd_lines.split(b"\n")
            self.gpsd_lines = bytearray(rest[-65536:])
            for line in lines:
                if not line.strip():
                    continue
                try:
                    obj = json.loads(line)
                    if not isinstance(obj, dict):
                        raise ValueError("not a JSON object")
                except ValueError as exc:
                    self.counters.malformed += 1
                    if _rate_limited(self.counters.malformed):
                        log.warning("gps: gpsd sent a line that is not a report (%d so far): %s", self.counters.malformed,
                                    exc)
                    continue
                self.counters.sentences += 1
                fix = self.gpsd.report(obj, now, time.time())
                if fix is not None:
                    self._fix(fix, wall)

    def _fix(self, fix: nmea.Fix, wall_in: float) -> None:
        self.last_fix = fix
        refusal = nmea.gate(fix, self.params.gate, self.gate_state)
        if refusal is not None:
            self.refuse(refusal)
            return
        self.good()
        self.bus.publish("sensors/gps/fix", m.GpsFix(
            stamp_s=max(0.0, fix.stamp_s), latitude_deg=fix.latitude_deg, longitude_deg=fix.longitude_deg,
            fix_quality=fix.fix_quality, hdop=min(100.0, fix.hdop), satellites=min(255, fix.satellites),
            fix_mode=fix.fix_mode, age_s=max(0.0, fix.age_s) if fix.age_s != -1.0 else -1.0,
            speed_m_s=min(1000.0, fix.speed_m_s), course_rad=fix.course_rad, sigma_m=min(1e4, fix.sigma_m)))
        self.sent(wall_in)

    def detail(self):
        d = super().detail()
        if self.last_fix is not None:
            d.update(fix_quality=float(self.last_fix.fix_quality), hdop=self.last_fix.hdop,
                     satellites=float(self.last_fix.satellites), fix_age_s=self.last_fix.age_s)
        return d


class HeadingAdapter(InstrumentAdapter):
    name = "heading"
    Params = HeadingParams
    subscribes = ()
    publishes = ("sensors/ahrs/heading",)
    what = "heading"

    def __init__(self, params: HeadingParams, bus):
        self.variation = nmea.parse_variation(params.magnetic_variation)
        self.last_heading_deg = math.nan
        super().__init__(params, bus, params.link)

    def poll(self, now):
        for msg, wall in self.sentences(now, self.params.require_checksum):
            if msg.msgID not in nmea.HEADING_SENTENCES:
                self.counters.ignored += 1
                continue
            r = nmea.heading_from(msg, now, self.variation)
            if isinstance(r, nmea.Refusal):
                self.refuse(r)
                continue
            if r is None:
                continue
            self.good()
            self.last_heading_deg = math.degrees(r.heading_rad)
            self.bus.publish("sensors/ahrs/heading", m.Heading(stamp_s=max(0.0, now), heading_rad=r.heading_rad))
            self.sent(wall)
        self.watch(self.params.silence_warning_s)

    def detail(self):
        d = super().detail()
        if math.isfinite(self.last_heading_deg):
            d["heading_deg"] = self.last_heading_deg
        return d
