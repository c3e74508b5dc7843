"""The Imagenex DeltaT's 83B record: what DeltaT.exe sends over UDP, one ping per datagram,
and what its recorded .83B files hold, record after record.

A 256-byte header, big-endian, then `samples per beam` uint8 bins for each beam, beam by
beam. The fields sonarnav reads (the layout summarised in DESIGN.md; where that summary
is silent, MB-System's reader of the related 83P format gives the convention):

  0-2   "83B"                    70-71 number of beams         83-84 sound velocity (*)
  3     version                  72-73 samples per beam        85-86 range resolution, mm
  4-5   total bytes              74-75 sector, degrees         93-96 ping number
  8-19  date "DD-MMM-YYYY"       76-77 start angle, 0.01 deg + 180 deg
  20-28 time "HH:MM:SS"          78    angle step, 0.01 deg
  29-32 hundredths ".hh"         79-80 range, m                81-82 frequency, kHz

(*) bit 15 set: bits 0-14 are the sound velocity in 0.1 m/s; clear: 1500 m/s.
"""

from __future__ import annotations

import datetime as dt
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MAGIC = b"83B"
HEADER_BYTES = 256
VERSION = 0x10
MAX_BEAMS = 480  # the most a DeltaT forms
MONTHS = ("JAN", "FEB", "MAR", "APR", "MAY", "JUN", "JUL", "AUG", "SEP", "OCT", "NOV", "DEC")


class DeltaTError(ValueError):
    """A record that is not a valid 83B ping; the message says which field is wrong."""


@dataclass(frozen=True)
class Record:
    ping_number: int
    time: dt.datetime  # the sonar computer's clock, to 0.01 s
    intensities: np.ndarray  # beams × bins, uint8
    beam_angles_rad: np.ndarray  # float32, ascending
    range_resolution_m: float
    max_range_m: float
    sound_speed_m_s: float
    frequency_hz: float


def encode(ping_number: int, time: dt.datetime, intensities: np.ndarray, beam_angles_rad: np.ndarray,
           range_resolution_m: float, max_range_m: float, sound_speed_m_s: float, frequency_hz: float) -> bytes:
    intensities = np.ascontiguousarray(intensities, dtype=np.uint8)
    n_beams, n_bins = intensities.shape
    step = float(np.degrees(beam_angles_rad[1] - beam_angles_rad[0])) if n_beams > 1 else 1.0
    start = float(np.degrees(beam_angles_rad[0]))
    if not 2 <= n_beams <= MAX_BEAMS or n_bins < 2:
        raise DeltaTError(f"{n_beams} beams × {n_bins} bins: 83B holds 2-{MAX_BEAMS} beams of 2 or more bins")
    if not 1 <= round(step * 100) <= 255 or start < -90.0:
        raise DeltaTError(f"beams from {start:.2f} deg in steps of {step:.3f} deg: 83B takes steps of "
                          "0.01-2.55 deg from -90 deg")
    h = bytearray(HEADER_BYTES)
    h[0:3] = MAGIC
    h[3] = VERSION
    total = HEADER_BYTES + intensities.size
    struct.pack_into(">H", h, 4, total & 0xFFFF)
    for offset, text in ((8, f"{time.day:02d}-{MONTHS[time.month - 1]}-{time.year:04d}"),
                         (20, time.strftime("%H:%M:%S")), (29, f".{time.microsecond // 10000:02d}")):
        h[offset:offset + len(text)] = text.encode("ascii")  # same length: the header stays 256 bytes
    struct.pack_into(">HHH", h, 70, n_beams, n_bins, int(round(n_beams * step)))
    struct.pack_into(">H", h, 76, int(round((start + 180.0) * 100)))
    h[78] = int(round(step * 100))
    struct.pack_into(">HH", h, 79, int(round(max_range_m)), int(round(frequency_hz / 1e3)))
    struct.pack_into(">HH", h, 83, 0x8000 | int(round(sound_speed_m_s * 10)), int(round(range_resolution_m * 1e3)))
    struct.pack_into(">I", h, 93, ping_number & 0xFFFFFFFF)
    return bytes(h) + intensities.tobytes()


def decode(data: bytes) -> Record:
    """One 83B record (a whole datagram); DeltaTError names what is wrong."""
    if len(data) < HEADER_BYTES:
        raise DeltaTError(f"{len(data)} bytes: an 83B record has a {HEADER_BYTES}-byte header")
    if data[0:3] != MAGIC:
        raise DeltaTError(f"magic {bytes(data[0:3])!r} is not {MAGIC!r}: not an 83B record")
    n_beams, n_bins, _sector = struct.unpack_from(">HHH", data, 70)
    if not 2 <= n_beams <= MAX_BEAMS:
        raise DeltaTError(f"number of beams {n_beams} (bytes 70-71) is not in 2-{MAX_BEAMS}")
    if n_bins < 2:
        raise DeltaTError(f"samples per beam {n_bins} (bytes 72-73) is below 2")
    expected = HEADER_BYTES + n_beams * n_bins
    if len(data) != expected:
        raise DeltaTError(f"{len(data)} bytes, but {n_beams} beams × {n_bins} samples make {expected}")
    total = struct.unpack_from(">H", data, 4)[0]
    if total != expected & 0xFFFF:
        raise DeltaTError(f"total bytes {total} (bytes 4-5) disagrees with the {expected} the header implies")
    start_raw = struct.unpack_from(">H", data, 76)[0]
    step = data[78] / 100.0
    if step <= 0:
        raise DeltaTError("angle step (byte 78) is 0")
    start = start_raw / 100.0 - 180.0
    if start < -90.0 or start + step * (n_beams - 1) > 90.0:
        raise DeltaTError(f"beams from {start:.2f} deg in steps of {step:.2f} deg leave the forward half-plane")
    max_range, freq_khz, sv_raw, res_mm = struct.unpack_from(">HHHH", data, 79)
    sound_speed = (sv_raw & 0x7FFF) / 10.0 if sv_raw & 0x8000 else 1500.0
    if not 1300.0 <= sound_speed <= 1700.0:
        raise DeltaTError(f"sound velocity {sound_speed} m/s (bytes 83-84) is not in 1300-1700")
    if res_mm == 0:
        raise DeltaTError("range resolution (bytes 85-86) is 0")
    ping_number = struct.unpack_from(">I", data, 93)[0]
    angles = np.radians(start + step * np.arange(n_beams)).astype(np.float32)
    image = np.frombuffer(data, dtype=np.uint8, offset=HEADER_BYTES).reshape(n_beams, n_bins).copy()
    return Record(ping_number, _time(data), image, angles, res_mm / 1e3, float(max_range), sound_speed,
                  freq_khz * 1e3)


def _time(data: bytes) -> dt.datetime:
    try:
        text = data[8:19].decode("ascii")
        day, mon, year = text.split("-")
        hms = data[20:28].decode("ascii")
        hundredths = int(data[30:32].decode("ascii"))
        h, mi, s = (int(x) for x in hms.split(":"))
        return dt.datetime(int(year), MONTHS.index(mon.upper()) + 1, int(day), h, mi, s, hundredths * 10000)
    except (ValueError, UnicodeDecodeError) as exc:
        raise DeltaTError(f"date/time text (bytes 8-32) {bytes(data[8:33])!r} unreadable: {exc}") from None


def read_file(path: str | Path) -> Iterator[Record]:
    """The records of a .83B file, in order, read as they are asked for; DeltaTError (with
    the record's offset) on the first bad one."""
    with open(path, "rb") as f:
        offset = 0
        while header := f.read(HEADER_BYTES):
            if len(header) < HEADER_BYTES:
                raise DeltaTError(f"{path}: {len(header)} trailing bytes at offset {offset}, not a record")
            n_beams, n_bins = struct.unpack_from(">HH", header, 70)
            data = header + f.read(n_beams * n_bins) if header[0:3] == MAGIC else header
            try:
                yield decode(data)
            except DeltaTError as exc:
                raise DeltaTError(f"{path}: record at offset {offset}: {exc}") from None
            offset += len(data)
