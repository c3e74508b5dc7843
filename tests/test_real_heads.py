"""Real heads' files and streams, read as sonarnav reads them (../shared/data), and the formats'
own rules on files made here."""

import struct

import numpy as np
import pytest

from sonarnav.services.sonar import aris, files, oculus
from helpers import real


def test_a_real_oculus_stream_of_version_0_pings_is_read():
    data = real("oculus-capture", "three_pings_8bit.raw").read_bytes()
    framer = oculus.Framer()
    messages = framer.feed(data)
    assert len(messages) == 3 and framer.skipped_bytes == 0
    for i, message in enumerate(messages):
        assert oculus.read_header(message).version == 0  # what real heads send
        r = oculus.decode_ping_result(message)
        assert r.ping_id == 415323 + i and r.image.shape == (703, 256) and r.image.dtype == np.uint8
        assert np.degrees(r.bearings_rad[[0, -1]]) == pytest.approx([-30.0, 30.0])
        assert r.fire.range_m == 2.0 and r.version == 1
        assert r.fire.ping_rate not in oculus.PING_RATES.values()  # an undocumented byte, carried as sent
        assert 1490 < r.speed_of_sound_m_s < 1491 and 2.0e6 < r.frequency_hz < 2.2e6


def test_a_real_aris_file_is_read_with_its_geometry_and_beams_port_first():
    path = real("aris-sample", "sample.aris")
    frames = list(aris.read_file(path))
    assert len(frames) == 6 and [f.index for f in frames] == list(range(6))
    f = frames[0]
    assert f.intensities.shape == (48, 2000) and f.system == "ARIS 1200 telephoto"
    assert f.start_range_m == pytest.approx(3.30, abs=0.01)
    assert f.start_range_m + 2000 * f.range_resolution_m == pytest.approx(23.4, abs=0.05)
    assert np.degrees(f.beam_angles_rad[[0, -1]]) == pytest.approx([-6.742, 6.742], abs=1e-3)
    # ARIS stores beam 0 (the right-most) first in each sample row: sonarnav's last beam
    raw = path.read_bytes()[2 * aris.HEADER_BYTES:2 * aris.HEADER_BYTES + 48 * 2000]
    rows = np.frombuffer(raw, np.uint8).reshape(2000, 48)
    assert np.array_equal(f.intensities[-1], rows[:, 0]) and np.array_equal(f.intensities[0], rows[:, 47])
    assert np.diff([g.time_s for g in frames]).min() > 0


def test_every_real_recording_plays_as_pings_with_the_files_own_geometry():
    seen = {}
    for name in (("aris-sample", "sample.aris"), ("oculus-capture", "three_pings_8bit.raw")):
        pings = list(files.read_pings(real(*name)))
        seen[name[0]] = pings
        times = [t for t, _ in pings]
        assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    assert len(seen["aris-sample"]) == 6 and seen["aris-sample"][0][1].start_range_m == pytest.approx(3.3, abs=0.01)
    assert len(seen["oculus-capture"]) == 3 and seen["oculus-capture"][0][1].max_range_m == pytest.approx(2.0, abs=0.01)


def _aris_frame_header(**fields) -> bytearray:
    h = bytearray(aris.HEADER_BYTES)
    values = dict(index=0, version=aris.SIGNATURE, ping_mode=1, sample_period=10, c=1500.0, samples=4, delay=2000,
                  lens=0, system=0, reordered=1)
    values.update(fields)
    for fmt, offset, key in (("<I", 0, "index"), ("<I", 12, "version"), ("<I", 436, "ping_mode"),
                             ("<I", 452, "sample_period"), ("<f", 464, "c"), ("<I", 468, "samples"),
                             ("<I", 476, "delay"), ("<I", 480, "lens"), ("<I", 484, "system"),
                             ("<I", 516, "reordered")):
        struct.pack_into(fmt, h, offset, values[key])
    return h


@pytest.mark.parametrize("fields, says", [
    ({"version": 0x04464444}, "not DDF_05"), ({"ping_mode": 13}, "PingMode 13"), ({"c": 900.0}, "SoundSpeed"),
    ({"samples": 0}, "SamplesPerBeam 0"), ({"reordered": 0}, "ReorderedSamples is 0")])
def test_an_aris_frame_that_cannot_be_read_says_why(tmp_path, fields, says):
    path = tmp_path / "bad.aris"
    header = _aris_frame_header(**fields)
    path.write_bytes(struct.pack("<I", aris.SIGNATURE) + bytes(aris.HEADER_BYTES - 4) + header + bytes(48 * 4))
    with pytest.raises(aris.ArisError, match=says):
        list(aris.read_file(path))


@pytest.mark.parametrize("ping_mode, lens, beams, first_deg", [(1, 0, 48, -13.5735), (3, 0, 96, -13.8759),
                                                             (6, 0, 64, -14.703), (9, 0, 128, -14.705),
                                                             (1, 1, 48, -6.742), (3, 1, 96, -7.419)])
def test_each_lens_has_its_beam_table(tmp_path, ping_mode, lens, beams, first_deg):
    path = tmp_path / "lens.aris"
    path.write_bytes(struct.pack("<I", aris.SIGNATURE) + bytes(aris.HEADER_BYTES - 4)
                     + _aris_frame_header(ping_mode=ping_mode, lens=lens) + bytes(range(beams)) * 4)
    (f,) = aris.read_file(path)
    assert f.intensities.shape == (beams, 4) and f.start_range_m == pytest.approx(1.5)
    assert f.range_resolution_m == pytest.approx(0.0075)
    # the port beam is the table's last (ARIS numbers right to left, its angles negative to the right)
    assert np.degrees(f.beam_angles_rad[0]) == pytest.approx(first_deg, abs=1e-4)
    assert np.all(np.diff(f.beam_angles_rad) > 0)
    assert list(f.intensities[:, 0]) == list(range(beams - 1, -1, -1))  # the right-most stored first


def test_a_file_of_no_known_format_is_refused_clearly(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("not a sonar file\n")
    with pytest.raises(files.SonarFileError, match="not a sonar recording"):
        list(files.read_pings(path))
    with pytest.raises(files.SonarFileError, match="No such file"):
        list(files.read_pings(tmp_path / "absent.83b"))
