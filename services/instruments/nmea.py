"""What a GPS receiver or a heading sensor says, and whether to believe it: NMEA 0183
sentences (GGA, RMC, VTG from GP/GN/GL/GA/GB talkers; HDT, HDG, THS from any talker) and
gpsd's TPV/SKY reports, decoded into fixes and headings, with every refusal named.

Pure: bytes and times in, fixes, headings and refusals out. The sentences are parsed and
their checksums checked by pynmeagps; this module frames the byte stream (garbage,
truncated and interleaved sentences are counted, never fatal), assembles a fix from the
sentences of one epoch and gates it: fix quality, HDOP, satellites, age, and a jump
further than the vehicle could have moved.
"""

from __future__ import annotations

import calendar
import math
from dataclasses import dataclass, field

from pynmeagps import VALCKSUM, NMEAMessage, NMEAParseError, NMEAReader, NMEATypeError

from ..shared.geodesy import latlon_to_local

GPS_TALKERS = ("GP", "GN", "GL", "GA", "GB")
GPS_SENTENCES = ("GGA", "RMC", "VTG", "GST")
HEADING_SENTENCES = ("HDT", "HDG", "THS")
MAX_SENTENCE = 120  # NMEA 0183 allows 82 characters; some receivers send longer proprietary ones
KNOT_M_S = 1852.0 / 3600.0


@dataclass(frozen=True)
class Fix:
    stamp_s: float  # when it arrived, on the service's clock
    latitude_deg: float
    longitude_deg: float
    fix_quality: int  # GGA's: 0 none, 1 GPS, 2 DGPS, 4 RTK fixed, 5 RTK float, 6 estimated
    hdop: float = 0.0  # 0: not reported
    satellites: int = -1  # -1: not reported
    fix_mode: int = 0  # gpsd's: 0 unknown, 1 no fix, 2 2-D, 3 3-D
    age_s: float = -1.0  # receipt time less the receiver's time of the fix; -1: unknown
    speed_m_s: float = -1.0  # over ground; -1: not reported
    course_rad: float = 0.0  # over ground, true
    sigma_m: float = -1.0  # 1-sigma error per axis from the latest GST; -1: not reported


@dataclass(frozen=True)
class HeadingReading:
    stamp_s: float
    heading_rad: float  # true, compass convention, wrapped to [-pi, pi)
    sentence: str  # HDT, HDG or THS


@dataclass(frozen=True)
class Refusal:
    reason: str  # a short word, counted by reason
    detail: str  # what a log line says


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def time_of_day_s(t) -> float | None:
    """A pynmeagps time (datetime.time) as seconds of the UTC day."""
    if t is None or t == "" or not hasattr(t, "hour"):
        return None
    return t.hour * 3600 + t.minute * 60 + t.second + t.microsecond * 1e-6


def age_from_time_of_day(fix_tod_s: float | None, wall_s: float) -> float:
    """Age of a fix stamped with a UTC time of day, at UNIX time `wall_s` (-1: unknown)."""
    if fix_tod_s is None:
        return -1.0
    d = (wall_s % 86400.0) - fix_tod_s
    return (d + 43200.0) % 86400.0 - 43200.0  # across midnight


# --- framing ----------------------------------------------------------------------------


@dataclass
class Counters:
    sentences: int = 0
    checksum_errors: int = 0
    malformed: int = 0
    garbage_bytes: int = 0
    ignored: int = 0  # valid sentences of types that are not read here

    def as_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in self.__dict__.items()}


class Framer:
    """Bytes to sentences: from '$' (or '!', the encapsulation sentences of AIS) to CR/LF. A
    start inside a sentence starts a new one (the first was cut short); bytes outside
    sentences and over-long lines are garbage."""

    def __init__(self, counters: Counters):
        self.counters = counters
        self._buf = bytearray()
        self._in = False

    def feed(self, data: bytes) -> list[bytes]:
        out = []
        for b in data:
            if b == 0x24 or b == 0x21:  # '$' or '!'
                if self._in and self._buf:
                    self.counters.malformed += 1  # truncated: a new sentence began inside it
                self._buf = bytearray((b,))
                self._in = True
            elif not self._in:
                if b not in (0x0D, 0x0A):
                    self.counters.garbage_bytes += 1
            elif b in (0x0D, 0x0A):
                out.append(bytes(self._buf) + b"\r\n")
                self._buf = bytearray()
                self._in = False
            elif b < 0x20 or b > 0x7E or len(self._buf) >= MAX_SENTENCE:
                # not printable ASCII (a baud-rate mismatch looks like this), or too long
                self.counters.garbage_bytes += len(self._buf) + 1
                self._buf = bytearray()
                self._in = False
            else:
                self._buf.append(b)
        return out


def parse(sentence: bytes, counters: Counters, require_checksum: bool = True) -> NMEAMessage | None:
    """One framed sentence, checksum checked; None (counted) when it is not valid."""
    if b"*" not in sentence:
        if require_checksum:
            counters.malformed += 1
            return None
        # a talker that sends no checksum (allowed by NMEA 0183 for some sentences): give it
        # the right one, so that the parser (which wants one) reads it
        body = sentence[1:].rstrip(b"\r\n")
        x = 0
        for b in body:
            x ^= b
        sentence = b"$" + body + b"*%02X\r\n" % x
    try:
        msg = NMEAReader.parse(sentence, validate=VALCKSUM)
    except NMEAParseError as exc:
        if "checksum" in str(exc).lower():
            counters.checksum_errors += 1
        else:
            counters.malformed += 1
        return None
    except (NMEATypeError, ValueError, IndexError, TypeError):
        counters.malformed += 1
        return None
    if msg is None:
        counters.malformed += 1
        return None
    counters.sentences += 1
    return msg


# --- gating -------------------------------------------------------------------------------


@dataclass(frozen=True)
class FixGate:
    """What a fix must be to be used."""

    min_fix_quality: int = 1  # GGA quality: 1 GPS, 2 DGPS, 4 RTK; 6 (dead reckoning) counts as 1
    max_hdop: float = 5.0
    min_satellites: int = 4
    max_age_s: float = 1.5  # older than this when it arrives: refused (a receiver that buffers)
    max_speed_m_s: float = 5.0  # the vehicle's top speed, with margin: a jump faster than this is refused
    jump_allowance_m: float = 5.0  # plus this much, for the receiver's own noise
    rejoin_fixes: int = 3  # this many fixes in a row agreeing on a new place: the receiver is believed again

    def __post_init__(self):
        if not (0 <= self.min_fix_quality <= 9):
            raise ValueError("min_fix_quality must be in 0..9")
        if self.max_hdop <= 0 or self.max_age_s <= 0 or self.max_speed_m_s <= 0 or self.jump_allowance_m < 0:
            raise ValueError("max_hdop, max_age_s and max_speed_m_s must be positive, jump_allowance_m not negative")
        if self.rejoin_fixes < 1:
            raise ValueError("rejoin_fixes must be at least 1")


@dataclass
class GateState:
    last: Fix | None = None  # the last fix used
    candidate: Fix | None = None  # a fix that jumped; others that agree with it rejoin
    agreeing: int = 0


def _distance_m(a: Fix, b: Fix) -> float:
    x, y = latlon_to_local(b.latitude_deg, b.longitude_deg, a.latitude_deg, a.longitude_deg)
    return math.hypot(x, y)


def _quality_rank(q: int) -> int:
    # 6 (estimated/dead reckoning) is weaker than a GPS fix; 5 (RTK float) than 4 (RTK fixed)
    return {0: 0, 6: 1, 1: 1, 3: 1, 8: 0, 7: 0, 2: 2, 9: 2, 5: 3, 4: 4}.get(q, 0)


def gate(fix: Fix, g: FixGate, st: GateState) -> Refusal | None:
    """None when the fix may be used (and st is updated), else why not."""
    if fix.fix_quality == 0 or fix.fix_mode == 1:
        return Refusal("no_fix", "the receiver has no fix")
    if _quality_rank(fix.fix_quality) < _quality_rank(g.min_fix_quality):
        return Refusal("low_quality", f"fix quality {fix.fix_quality} is below {g.min_fix_quality}")
    if fix.hdop > g.max_hdop:
        return Refusal("hdop", f"HDOP {fix.hdop:.1f} is above {g.max_hdop:g}")
    if 0 <= fix.satellites < g.min_satellites:
        return Refusal("satellites", f"{fix.satellites} satellites, fewer than {g.min_satellites}")
    if fix.age_s > g.max_age_s:
        return Refusal("stale", f"the fix is {fix.age_s:.2f} s old (at most {g.max_age_s:g})")
    last = st.last
    if last is not None:
        dt = max(0.0, fix.stamp_s - last.stamp_s)
        reach = g.max_speed_m_s * dt + g.jump_allowance_m
        d = _distance_m(last, fix)
        if d > reach:
            c = st.candidate
            if c is not None and _distance_m(c, fix) <= g.max_speed_m_s * max(0.0, fix.stamp_s - c.stamp_s) \
                    + g.jump_allowance_m:
                st.agreeing += 1
            else:
                st.candidate, st.agreeing = fix, 1
            if st.agreeing < g.rejoin_fixes:
                return Refusal("jump", f"{d:.1f} m from the last fix {dt:.2f} s before (at most {reach:.1f} m)")
    st.last, st.candidate, st.agreeing = fix, None, 0
    return None


# --- NMEA fixes -----------------------------------------------------------------------------


@dataclass
class GpsAssembler:
    """A fix per epoch from GGA (position, quality, HDOP, satellites, time), with the speed
    and course of the latest RMC/VTG; a receiver that sends RMC without GGA gets its fixes
    from RMC (quality 1 when its status is A)."""

    gga_seen_at_s: float = -math.inf
    speed_m_s: float = -1.0
    course_rad: float = 0.0
    variation_deg: float | None = None  # RMC's magnetic variation, east positive (for HDG)
    sigma_m: float = -1.0  # GST's, the latest
    gst_seen_at_s: float = -math.inf

    def sentence(self, msg: NMEAMessage, now_s: float, wall_s: float) -> Fix | None:
        kind = msg.msgID
        if kind == "GST":  # the receiver's own error estimate: 1-sigma of latitude and longitude
            lat_sd, lon_sd = _num(msg.stdLat), _num(msg.stdLong)
            if lat_sd is not None and lon_sd is not None and lat_sd > 0 and lon_sd > 0:
                self.sigma_m = math.sqrt((lat_sd ** 2 + lon_sd ** 2) / 2)
                self.gst_seen_at_s = now_s
            return None
        sigma = self.sigma_m if now_s - self.gst_seen_at_s <= 2.0 else -1.0
        if kind == "VTG":
            if _num(msg.sogk) is not None:
                self.speed_m_s = _num(msg.sogk) / 3.6
            elif _num(msg.sogn) is not None:
                self.speed_m_s = _num(msg.sogn) * KNOT_M_S
            if _num(msg.cogt) is not None:
                self.course_rad = wrap(math.radians(_num(msg.cogt)))
            return None
        if kind == "RMC":
            if _num(msg.spd) is not None:
                self.speed_m_s = _num(msg.spd) * KNOT_M_S
            if _num(msg.cog) is not None:
                self.course_rad = wrap(math.radians(_num(msg.cog)))
            if _num(msg.mv) is not None and msg.mvEW in ("E", "W"):
                self.variation_deg = _num(msg.mv) * (1 if msg.mvEW == "E" else -1)
            if now_s - self.gga_seen_at_s <= 2.0:
                return None  # the GGA of the epoch carries the fix
            lat, lon = _num(msg.lat), _num(msg.lon)
            ok = msg.status == "A" and lat is not None and lon is not None
            return Fix(stamp_s=now_s, latitude_deg=lat or 0.0, longitude_deg=lon or 0.0,
                       fix_quality=1 if ok else 0, age_s=age_from_time_of_day(time_of_day_s(msg.time), wall_s),
                       speed_m_s=self.speed_m_s, course_rad=self.course_rad, sigma_m=sigma)
        if kind == "GGA":
            self.gga_seen_at_s = now_s
            lat, lon, q = _num(msg.lat), _num(msg.lon), _num(msg.quality)
            quality = int(q) if q is not None and lat is not None and lon is not None else 0
            hdop, sats = _num(msg.HDOP), _num(msg.numSV)
            return Fix(stamp_s=now_s, latitude_deg=lat or 0.0, longitude_deg=lon or 0.0, fix_quality=quality,
                       hdop=hdop if hdop is not None else 0.0, satellites=int(sats) if sats is not None else -1,
                       age_s=age_from_time_of_day(time_of_day_s(msg.time), wall_s),
                       speed_m_s=self.speed_m_s, course_rad=self.course_rad, sigma_m=sigma)
        return None


def _num(v) -> float | None:
    if v is None or v == "":
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


# --- headings -------------------------------------------------------------------------------


def parse_variation(text: str) -> float | None:
    """'2.1W' / '3E' -> degrees, east positive; '' -> None."""
    t = text.strip().upper()
    if not t:
        return None
    if t[-1] not in "EW":
        raise ValueError(f"magnetic variation {text!r} must end in E or W, e.g. '2.1W'")
    try:
        v = float(t[:-1])
    except ValueError:
        raise ValueError(f"magnetic variation {text!r} must be degrees then E or W, e.g. '2.1W'") from None
    if not 0 <= v <= 180:
        raise ValueError(f"magnetic variation {text!r} must be 0-180 degrees")
    return v if t[-1] == "E" else -v


def heading_from(msg: NMEAMessage, now_s: float, variation_deg: float | None) -> HeadingReading | Refusal | None:
    """A true heading from HDT, THS, or HDG (magnetic + deviation + variation, east
    positive; the sentence's variation first, else `variation_deg`)."""
    kind = msg.msgID
    if kind == "HDT":
        h = _num(msg.headingT)
        if h is None:
            return Refusal("empty", "HDT without a heading")
        return HeadingReading(now_s, wrap(math.radians(h)), "HDT")
    if kind == "THS":
        h = _num(msg.headt)
        if msg.mi not in ("A", "E"):  # V invalid, M manual input, S simulator
            return Refusal("invalid", f"THS mode {msg.mi!r} (only A autonomous and E estimated are used)")
        if h is None:
            return Refusal("empty", "THS without a heading")
        return HeadingReading(now_s, wrap(math.radians(h)), "THS")
    if kind == "HDG":
        h = _num(msg.headingM)
        if h is None:
            return Refusal("empty", "HDG without a heading")
        dev = _num(msg.deviation) or 0.0
        if msg.deviationEW == "W":
            dev = -dev
        var = _num(msg.variation)
        if var is not None and msg.variationEW in ("E", "W"):
            var = var if msg.variationEW == "E" else -var
        else:
            var = variation_deg
        if var is None:
            return Refusal("no_variation", "HDG gives a magnetic heading without variation and none is configured "
                                           "(set magnetic_variation, e.g. \"2.1W\")")
        return HeadingReading(now_s, wrap(math.radians(h + dev + var)), "HDG")
    return None


# --- gpsd -----------------------------------------------------------------------------------


def iso_to_unix(text: str) -> float | None:
    """gpsd's ISO 8601 UTC time ('2026-12-14T19:50:38.740Z') as UNIX seconds."""
    try:
        date, clock = text.rstrip("Z").split("T")
        y, mo, d = (int(x) for x in date.split("-"))
        hh, mm, ss = clock.split(":")
        return calendar.timegm((y, mo, d, int(hh), int(mm), 0, 0, 0, 0)) + float(ss)
    except (ValueError, AttributeError):
        return None


@dataclass
class GpsdAssembler:
    """TPV reports into fixes, with HDOP and satellites from the latest SKY."""

    hdop: float = 0.0
    satellites: int = -1
    watch: dict = field(default_factory=dict)

    def report(self, obj: dict, now_s: float, wall_s: float) -> Fix | None:
        cls = obj.get("class")
        if cls == "SKY":
            if isinstance(obj.get("hdop"), (int, float)):
                self.hdop = float(obj["hdop"])
            if isinstance(obj.get("uSat"), int):
                self.satellites = obj["uSat"]
            elif isinstance(obj.get("satellites"), list):
                self.satellites = sum(1 for s in obj["satellites"] if isinstance(s, dict) and s.get("used"))
            return None
        if cls != "TPV":
            return None
        mode = obj.get("mode", 0)
        mode = mode if isinstance(mode, int) and 0 <= mode <= 3 else 0
        lat, lon = obj.get("lat"), obj.get("lon")
        has_pos = isinstance(lat, (int, float)) and isinstance(lon, (int, float)) and -90 <= lat <= 90 \
            and -180 <= lon <= 180
        status = obj.get("status", 1)
        quality = 0 if mode < 2 or not has_pos else {2: 2, 3: 4, 4: 5, 5: 6}.get(status, 1)
        t = iso_to_unix(obj["time"]) if isinstance(obj.get("time"), str) else None
        speed = float(obj["speed"]) if isinstance(obj.get("speed"), (int, float)) else -1.0
        track = float(obj["track"]) if isinstance(obj.get("track"), (int, float)) else 0.0
        return Fix(stamp_s=now_s, latitude_deg=float(lat) if has_pos else 0.0,
                   longitude_deg=float(lon) if has_pos else 0.0, fix_quality=quality, hdop=self.hdop,
                   satellites=self.satellites, fix_mode=mode, age_s=wall_s - t if t is not None else -1.0,
                   speed_m_s=speed, course_rad=wrap(math.radians(track)))
