"""The DeltaT's 83B record: round trip, the header checks, files of records."""

import datetime as dt
import struct

import numpy as np
import pytest

from sonarnav.services.sonar import deltat
from sonarnav.services.sonar.core import SonarParams, render_ping

SONAR = SonarParams()
WHEN = dt.datetime(2026, 12, 14, 16, 5, 7, 250000)


def record(ping_number=7):
    image = render_ping(SONAR, np.zeros(2), 0.0, [(0.0, 10.0, 0.5)], np.random.default_rng(0))
    return image, deltat.encode(ping_number, WHEN, image, SONAR.beam_angles_rad, SONAR.range_resolution_m,
                                SONAR.max_range_m, 1487.3, SONAR.frequency_hz)


def test_round_trip_keeps_the_ping():
    image, data = record()
    assert len(data) == 256 + 120 * 500 == 60_256
    assert data[:3] == b"83B" and struct.unpack_from(">HH", data, 70) == (120, 500)
    r = deltat.decode(data)
    assert r.ping_number == 7 and r.time == WHEN
    assert np.array_equal(r.intensities, image)
    np.testing.assert_allclose(r.beam_angles_rad, SONAR.beam_angles_rad, atol=1e-4)
    assert r.range_resolution_m == pytest.approx(0.06) and r.max_range_m == 30.0
    assert r.sound_speed_m_s == pytest.approx(1487.3) and r.frequency_hz == 260e3


@pytest.mark.parametrize("corrupt, message", [
    (lambda d: b"83P" + d[3:], "magic"),
    (lambda d: d[:-10], "60246 bytes, but 120 beams × 500 samples make 60256"),
    (lambda d: d[:70] + struct.pack(">H", 0) + d[72:], "number of beams 0"),
    (lambda d: d[:70] + struct.pack(">H", 121) + d[72:], "121 beams"),
    (lambda d: d[:4] + struct.pack(">H", 1234) + d[6:], "total bytes 1234"),
    (lambda d: d[:100], "256-byte header"),
    (lambda d: d[:83] + struct.pack(">H", 0x8000 | 9000) + d[85:], "sound velocity 900.0"),
    (lambda d: d[:8] + b"xx-YYY-2026" + d[19:], "date/time"),
])
def test_bad_records_are_refused_with_the_field_named(corrupt, message):
    _, data = record()
    with pytest.raises(deltat.DeltaTError, match=message.replace("(", r"\(")):
        deltat.decode(corrupt(data))


def test_file_of_records_and_a_truncated_one(tmp_path):
    path = tmp_path / "run.83B"
    records = [record(i)[1] for i in range(3)]
    path.write_bytes(b"".join(records))
    assert [r.ping_number for r in deltat.read_file(path)] == [0, 1, 2]
    path.write_bytes(b"".join(records)[:-5])
    with pytest.raises(deltat.DeltaTError, match="record at offset 120512"):
        list(deltat.read_file(path))


def test_what_83b_cannot_hold_is_refused_when_encoding():
    image = np.zeros((30, 500), np.uint8)
    wide = np.radians(np.arange(30) * 4.0 - 60.0).astype(np.float32)  # 4 degree steps: over a byte
    with pytest.raises(deltat.DeltaTError, match="steps of"):
        deltat.encode(1, WHEN, image, wide, 0.06, 30.0, 1500.0, 260e3)
