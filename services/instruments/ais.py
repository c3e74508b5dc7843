"""The AIS receiver adapter: other vessels' AIS reports, which the planner's tracker takes
before the sonar sees them (a vessel crossing from abeam is outside the sonar's ±60°
sector until it is a few metres off: too late for a sonar alone).

An AIS receiver (or a transponder's NMEA output) sends `!AIVDM` encapsulation sentences,
over a serial port at 38400 baud or over UDP. They are decoded with pyais:

- position reports: messages 1, 2, 3 (class A), 18 and 19 (class B) -> `sensors/ais/report`;
- static reports: 5 (class A, two sentences) and 24 part B (class B) give the vessel's size
  (to bow + to stern, to port + to starboard), kept per MMSI and sent with its positions.

Sentences with a bad checksum, parts that never make a whole message, and reports with no
position ("not available": 91 N, 181 E) are refused and counted by reason; nothing crashes.
AIS is silent when no vessel is about, so silence is only warned of when the link is down.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass

from pyais.exceptions import AISBaseException
from pyais.messages import NMEAMessage

from ...schemas import messages as m
from . import nmea
from .adapters import InstrumentAdapter
from .links import LinkParams

log = logging.getLogger("sonarnav")

KNOT_M_S = 1852.0 / 3600.0
POSITION_TYPES = {1: "A", 2: "A", 3: "A", 18: "B", 19: "B"}
STATIC_TYPES = (5, 19, 24)
FRAGMENTS_KEPT_S = 2.0  # the parts of a message arrive back to back; older ones are abandoned


@dataclass(frozen=True)
class AisParams:
    link: LinkParams = LinkParams(kind="udp", listen="0.0.0.0:10110")
    silence_warning_s: float = 10.0  # a link down this long: a warning

    def __post_init__(self):
        if self.link.kind not in ("serial", "udp"):
            raise ValueError("AIS comes over a serial or a udp link (link.kind)")
        if self.silence_warning_s <= 0:
            raise ValueError("silence_warning_s must be positive")


class AisAssembler:
    """Framed sentences in, `AisReport`s or `nmea.Refusal`s out: multi-part messages put
    together, each vessel's size remembered from its static reports."""

    def __init__(self):
        self.parts: dict[tuple, tuple[float, list[NMEAMessage]]] = {}
        self.sizes: dict[int, tuple[float, float]] = {}  # mmsi -> (length, beam) in metres

    def sentence(self, raw: bytes, now_s: float) -> m.AisReport | nmea.Refusal | None:
        try:
            s = NMEAMessage(raw.rstrip(b"\r\n"))
        except AISBaseException as exc:
            return nmea.Refusal("malformed", f"{raw[:40]!r}: {exc}")
        if not s.is_valid:
            return nmea.Refusal("checksum", f"{raw[:40]!r}")
        if s.frag_cnt > 1:
            key = (s.talker, s.seq_id, s.channel)
            for k in [k for k, (t, _) in self.parts.items() if now_s - t > FRAGMENTS_KEPT_S or now_s < t]:
                del self.parts[k]
            got = self.parts.setdefault(key, (now_s, []))[1]
            if s.frag_num != len(got) + 1:
                del self.parts[key]
                return nmea.Refusal("fragments", f"part {s.frag_num} of {s.frag_cnt} out of order")
            got.append(s)
            if len(got) < s.frag_cnt:
                return None
            del self.parts[key]
            try:
                s = NMEAMessage.assemble_from_iterable(got)
            except AISBaseException as exc:
                return nmea.Refusal("fragments", str(exc))
        try:
            msg = s.decode()
        except (AISBaseException, ValueError, IndexError) as exc:
            return nmea.Refusal("malformed", f"{raw[:40]!r}: {exc}")
        kind = getattr(msg, "msg_type", None)
        if kind in STATIC_TYPES:
            self._size(msg)
        if kind not in POSITION_TYPES:
            return None if kind in STATIC_TYPES else nmea.Refusal("ignored", f"message type {kind}")
        return self._position(msg, POSITION_TYPES[kind], now_s)

    def _size(self, msg) -> None:
        if getattr(msg, "msg_type", 0) == 24 and getattr(msg, "partno", 0) != 1:
            return  # part A is the name
        dims = [getattr(msg, k, 0) or 0 for k in ("to_bow", "to_stern", "to_port", "to_starboard")]
        if dims[0] + dims[1] > 0:
            self.sizes[int(msg.mmsi)] = (float(dims[0] + dims[1]), float(dims[2] + dims[3]))

    def _position(self, msg, ais_class: str, now_s: float) -> m.AisReport | nmea.Refusal:
        lat, lon = msg.lat, msg.lon
        if lat is None or lon is None or abs(lat) > 90 or abs(lon) > 180:
            return nmea.Refusal("no_position", f"MMSI {msg.mmsi}: position not available")
        if not 1 <= int(msg.mmsi) <= 999_999_999:
            return nmea.Refusal("malformed", f"MMSI {msg.mmsi}")
        speed_kn = msg.speed if msg.speed is not None and msg.speed < 102.2 else None  # 102.3: not available
        course = msg.course if msg.course is not None and msg.course < 360.0 else None  # 360: not available
        if speed_kn is None or course is None:
            # without a velocity a vessel cannot be predicted; the heading is no course over ground
            return nmea.Refusal("no_velocity", f"MMSI {msg.mmsi}: speed or course not available")
        length, beam = self.sizes.get(int(msg.mmsi), (0.0, 0.0))
        course_rad = math.radians(course)
        return m.AisReport(stamp_s=max(0.0, now_s), mmsi=int(msg.mmsi), latitude_deg=float(lat),
                           longitude_deg=float(lon), speed_m_s=min(60.0, speed_kn * KNOT_M_S),
                           course_rad=course_rad - 2 * math.pi if course_rad >= math.pi else course_rad,
                           length_m=min(length, 1000.0), beam_m=min(beam, 200.0), ais_class=ais_class)


class AisAdapter(InstrumentAdapter):
    name = "ais"
    Params = AisParams
    subscribes = ()
    publishes = ("sensors/ais/report",)
    what = "AIS link"

    def __init__(self, params: AisParams, bus):
        self.assembler = AisAssembler()
        self.vessels: set[int] = set()
        super().__init__(params, bus, params.link)

    def poll(self, now):
        for wall, data in self.link.take():
            for raw in self.framer.feed(data):
                r = self.assembler.sentence(raw, now)
                if isinstance(r, nmea.Refusal) and r.reason in ("checksum", "malformed"):
                    if r.reason == "checksum":
                        self.counters.checksum_errors += 1
                    else:
                        self.counters.malformed += 1
                    continue
                self.counters.sentences += 1  # an AIS sentence, whatever it says
                if isinstance(r, nmea.Refusal):
                    if r.reason == "ignored":
                        self.counters.ignored += 1
                    else:
                        self.refuse(r)
                elif r is not None:
                    self.good()
                    self.vessels.add(r.mmsi)
                    self.bus.publish("sensors/ais/report", r)
                    self.sent(wall)
        if self.link.connected and self._bad() == self.bad_at_good and not self.silent_warned:
            self.last_good_wall = time.monotonic()  # no vessel about is no fault; bytes that are not AIS are
        self.watch(self.params.silence_warning_s)

    def detail(self):
        d = super().detail()
        d["vessels"] = float(len(self.vessels))
        return d
