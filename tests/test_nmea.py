"""NMEA 0183 and gpsd, as the GPS and heading adapters read them: framing of a dirty byte
stream, checksums (pynmeagps), fixes assembled per epoch, and the gate that refuses poor
or impossible fixes. Sentences are written with pynmeagps, as the simulated instruments
write them."""

import math

import pytest

from sonarnav.services.instruments import nmea
from sonarnav.services.plant.instruments import gps_sentences, heading_sentence

WALL = 1_797_000_000.0  # a UNIX time (2026-12-11), the wall clock of these tests


def read(data: bytes, require_checksum=True):
    c = nmea.Counters()
    framer = nmea.Framer(c)
    msgs = [m for s in framer.feed(data) if (m := nmea.parse(s, c, require_checksum)) is not None]
    return msgs, c


def fixes(data: bytes, now=10.0, wall=WALL):
    msgs, c = read(data)
    a = nmea.GpsAssembler()
    return [f for m in msgs if (f := a.sentence(m, now, wall)) is not None], c


def test_one_epoch_gives_one_fix_with_its_quality_speed_and_age():
    data = gps_sentences(43.2965, 5.3698, 1.0, 90.0, WALL - 0.25, quality=2, satellites=9, hdop=1.2)
    (fix,), c = fixes(data)
    assert c.sentences == 3 and c.checksum_errors == c.malformed == c.garbage_bytes == 0
    assert fix.latitude_deg == pytest.approx(43.2965, abs=1e-7) and fix.longitude_deg == pytest.approx(5.3698, abs=1e-7)
    assert (fix.fix_quality, fix.satellites, fix.hdop) == (2, 9, 1.2)
    assert fix.age_s == pytest.approx(0.25, abs=0.011)  # GGA's time has 10 ms steps
    # the speed and course come from the epoch's RMC/VTG, which follow the GGA: the next fix has them
    (fix2,), _ = fixes(data + data)[0][1:], None
    assert fix2.speed_m_s == pytest.approx(1.0, abs=1e-3) and fix2.course_rad == pytest.approx(math.pi / 2, abs=1e-4)


@pytest.mark.parametrize("mangle, counter", [
    (lambda s: s[:-4] + b"00\r\n" if s[-4:-2] != b"00" else s[:-4] + b"FF\r\n", "checksum_errors"),
    (lambda s: s.replace(b"*", b"#"), "malformed"),  # no checksum at all
    (lambda s: s[:20] + s, "malformed"),  # truncated: a new '$' begins inside it
    (lambda s: b"\x00\xff\x13garbage" + s, "garbage_bytes"),
    (lambda s: s[:10] + bytes([0xB5]) + s[10:], "garbage_bytes"),  # a byte no sentence holds (a baud mismatch)
    (lambda s: s[:-2] + b"A" * 200 + b"\r\n", "garbage_bytes"),  # an over-long line
])
def test_a_dirty_stream_is_counted_and_the_good_sentences_still_read(mangle, counter):
    good = gps_sentences(43.0, 5.0, 0.0, 0.0, WALL)
    gga = good.split(b"\r\n")[0] + b"\r\n"
    msgs, c = read(mangle(gga) + good)
    assert getattr(c, counter) >= 1
    assert [m.msgID for m in msgs][-3:] == ["GGA", "RMC", "VTG"]


def test_interleaved_sentences_from_two_talkers():
    a = gps_sentences(43.0, 5.0, 0.0, 0.0, WALL, talker="GP")
    b = heading_sentence("HDT", 12.5)
    msgs, c = read(a[:30] + b + a)  # the first GGA is cut by the HDT, then everything again whole
    assert [m.msgID for m in msgs] == ["HDT", "GGA", "RMC", "VTG"] and c.malformed == 1


def test_without_checksum_is_refused_unless_allowed():
    line = b"$GPHDT,12.5,T\r\n"
    assert read(line)[0] == [] and read(line)[1].malformed == 1
    assert read(line, require_checksum=False)[0][0].headingT == 12.5


def test_rmc_alone_gives_fixes_and_with_gga_it_does_not_duplicate():
    rmc = gps_sentences(43.0, 5.0, 0.5, 10.0, WALL).split(b"\r\n")[1] + b"\r\n"
    fs, _ = fixes(rmc)
    assert len(fs) == 1 and fs[0].fix_quality == 1 and fs[0].satellites == -1
    fs, _ = fixes(gps_sentences(43.0, 5.0, 0.5, 10.0, WALL))
    assert len(fs) == 1  # GGA's


def test_age_across_midnight():
    assert nmea.age_from_time_of_day(86399.5, 86400.0 * 10 + 0.3) == pytest.approx(0.8)
    assert nmea.age_from_time_of_day(None, WALL) == -1.0


# --- the gate -----------------------------------------------------------------------------

def fix(lat=43.0, lon=5.0, t=0.0, **kw):
    base = dict(fix_quality=1, hdop=1.0, satellites=8, age_s=0.1)
    base.update(kw)
    return nmea.Fix(stamp_s=t, latitude_deg=lat, longitude_deg=lon, **base)


@pytest.mark.parametrize("f, reason", [
    (fix(fix_quality=0), "no_fix"),
    (fix(fix_mode=1), "no_fix"),
    (fix(fix_quality=6), "low_quality"),  # estimated (dead reckoning) below a required DGPS
    (fix(hdop=7.5), "hdop"),
    (fix(satellites=3), "satellites"),
    (fix(age_s=4.0), "stale"),
])
def test_the_gate_refuses_poor_fixes_by_name(f, reason):
    gate = nmea.FixGate(min_fix_quality=2 if reason == "low_quality" else 1)
    r = nmea.gate(f, gate, nmea.GateState())
    assert r is not None and r.reason == reason


def test_unknown_hdop_and_satellites_are_not_held_against_a_fix():
    assert nmea.gate(fix(hdop=0.0, satellites=-1, age_s=-1.0), nmea.FixGate(), nmea.GateState()) is None


def test_a_jump_is_refused_until_the_receiver_agrees_with_itself():
    g, st = nmea.FixGate(max_speed_m_s=2.0, jump_allowance_m=3.0, rejoin_fixes=3), nmea.GateState()
    metre = 1 / 111_195.0  # degrees of latitude
    assert nmea.gate(fix(t=0.0), g, st) is None
    assert nmea.gate(fix(lat=43.0 + 4 * metre, t=1.0), g, st) is None  # 4 m in 1 s: within 2 m/s + 3 m
    r = nmea.gate(fix(lat=43.0 + 60 * metre, t=2.0), g, st)  # a multipath jump of 56 m
    assert r.reason == "jump" and "56" in r.detail
    assert nmea.gate(fix(lat=43.0 + 5 * metre, t=3.0), g, st) is None  # back on track: used, candidate dropped
    # the boat really is elsewhere (a restart after a tow): three fixes that agree are believed
    out = [nmea.gate(fix(lat=43.0 + 500 * metre + i * metre, t=10.0 + i), g, st) for i in range(3)]
    assert [r.reason if r else None for r in out] == ["jump", "jump", None]


# --- headings -------------------------------------------------------------------------------

def heading(sentence: bytes, variation=None):
    (msg,), _ = read(sentence)
    return nmea.heading_from(msg, 1.0, variation)


@pytest.mark.parametrize("kind", ["HDT", "THS"])
def test_true_headings(kind):
    r = heading(heading_sentence(kind, 271.5))
    assert r.sentence == kind and math.degrees(r.heading_rad) == pytest.approx(-88.5)


def test_hdg_is_corrected_by_its_own_variation_then_by_the_configured_one():
    r = heading(heading_sentence("HDG", 100.0, variation_deg=-2.5))  # magnetic 102.5, variation 2.5 W
    assert math.degrees(r.heading_rad) == pytest.approx(100.0, abs=0.01)
    (bare,), _ = read(b"$HCHDG,102.5,,,,*" + b"%02X" % _xor(b"HCHDG,102.5,,,,") + b"\r\n")
    assert nmea.heading_from(bare, 1.0, None).reason == "no_variation"
    assert math.degrees(nmea.heading_from(bare, 1.0, nmea.parse_variation("2.5W")).heading_rad) == \
        pytest.approx(100.0)


def _xor(body: bytes) -> int:
    x = 0
    for b in body:
        x ^= b
    return x


def test_ths_not_autonomous_is_refused():
    line = b"GNTHS,77.5,V"
    (msg,), _ = read(b"$" + line + b"*%02X\r\n" % _xor(line))
    assert nmea.heading_from(msg, 1.0, None).reason == "invalid"


@pytest.mark.parametrize("text, value", [("2.1W", -2.1), ("3E", 3.0), ("", None), (" 0.5e ", 0.5)])
def test_variation_text(text, value):
    assert nmea.parse_variation(text) == value


@pytest.mark.parametrize("text", ["2.1", "W", "x2E", "200E"])
def test_bad_variation_text_says_how_to_write_it(text):
    with pytest.raises(ValueError, match="E or W|degrees|0-180"):
        nmea.parse_variation(text)


# --- gpsd -----------------------------------------------------------------------------------

def test_gpsd_tpv_with_sky():
    a = nmea.GpsdAssembler()
    assert a.report({"class": "SKY", "hdop": 1.4, "uSat": 7}, 1.0, WALL) is None
    f = a.report({"class": "TPV", "mode": 3, "status": 2, "lat": 43.1, "lon": 5.2, "speed": 0.4, "track": 180.0,
                  "time": "2026-12-11T08:39:59.500Z"}, 2.0, nmea.iso_to_unix("2026-12-11T08:40:00.000Z"))
    assert (f.fix_quality, f.fix_mode, f.hdop, f.satellites) == (2, 3, 1.4, 7)
    assert f.age_s == pytest.approx(0.5) and f.speed_m_s == 0.4 and abs(f.course_rad) == pytest.approx(math.pi)


@pytest.mark.parametrize("report", [
    {"class": "TPV", "mode": 1, "time": "2026-12-11T08:40:00.000Z"},
    {"class": "TPV", "mode": 3},  # no position
    {"class": "TPV", "mode": 3, "lat": 95.0, "lon": 5.0},  # not a position
])
def test_gpsd_without_a_fix(report):
    f = nmea.GpsdAssembler().report(report, 1.0, WALL)
    assert nmea.gate(f, nmea.FixGate(), nmea.GateState()).reason == "no_fix"


def test_gpsd_other_classes_are_ignored():
    assert nmea.GpsdAssembler().report({"class": "VERSION", "release": "3.25"}, 1.0, WALL) is None


def test_the_receivers_gst_error_estimate_is_carried_by_the_next_fixes():
    epoch = gps_sentences(43.0, 5.0, 0.5, 10.0, WALL, sigma_m=0.8)
    assert b"GST," in epoch
    fs, c = fixes(epoch + epoch)
    assert c.checksum_errors == c.malformed == 0
    assert fs[0].sigma_m == -1.0  # GST follows the epoch's GGA: the first fix has none yet
    assert fs[1].sigma_m == pytest.approx(0.8)
    assert fixes(gps_sentences(43.0, 5.0, 0.5, 10.0, WALL))[0][0].sigma_m == -1.0  # no GST, no sigma
