"""Sound Metrics ARIS recordings (.aris), as the ARIS file SDK documents them (its FileHeader
and FrameHeader type definitions, "Understanding ARIS Data", and the beam-width tables).

A 1024-byte file header, then frames: each a 1024-byte frame header followed by SamplesPerBeam
rows of BeamCount uint8 samples (sample-major; beam 0 is the right-most, beams numbered right
to left). Everything little-endian and packed. The fields read:

  frame header  0 FrameIndex   4 FrameTime (us since 1970)   12 Version (DDF_05)
              436 PingMode (-> beam count)   440 FrequencyHiLow   452 SamplePeriod (us)
              464 SoundSpeed (m/s, float)    468 SamplesPerBeam   476 SampleStartDelay (us)
              480 LargeLens    484 TheSystemType (0: 1800, 1: 3000, 2: 1200)   516 ReorderedSamples

Ranges: window start = SampleStartDelay * c / 2, each sample SamplePeriod * c / 2 further.

Pure: bytes in, pings out. ArisError says what is wrong.
"""

from __future__ import annotations

import functools
import json
import math
import struct
from importlib import resources
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

SIGNATURE = 0x05464444  # "DDF" and format 5
HEADER_BYTES = 1024
SYSTEMS = {0: "ARIS 1800", 1: "ARIS 3000", 2: "ARIS 1200"}
# (high, low) frequency of each system, Hz
FREQUENCIES_HZ = {0: (1.8e6, 1.1e6), 1: (3.0e6, 1.8e6), 2: (1.2e6, 0.7e6)}


class ArisError(ValueError):
    pass


def beams_of_ping_mode(ping_mode: int) -> int:
    """The SDK's get_beams_from_pingmode."""
    for modes, beams in (((1, 2), 48), ((3, 4, 5), 96), ((6, 7, 8), 64), ((9, 10, 11, 12), 128)):
        if ping_mode in modes:
            return beams
    raise ArisError(f"PingMode {ping_mode}: not one of 1-12, the beam count is unknown")


# Beam centres in degrees, beam 0 first, as the ARIS file SDK's beam-width tables give them
# (beam-width-metrics/BeamWidths_*.h, MIT, Sound Metrics): one table per lens and beam count.
BEAM_TABLES = {(False, 48): "ARIS1800_1200_48", (False, 96): "ARIS1800_96", (False, 64): "ARIS3000_64",
               (False, 128): "ARIS3000_128", (True, 48): "ARIS_Telephoto_48", (True, 96): "ARIS_Telephoto_96"}


@functools.cache
def _tables() -> dict[str, tuple[float, ...]]:
    text = resources.files(__package__).joinpath("aris_beams.json").read_text()
    return {name: tuple(v) for name, v in json.loads(text).items()}


def beam_centres_deg(beams: int, large_lens: bool) -> np.ndarray:
    """The beams' centres in ARIS's own order and sign (beam 0 first, at the table's first angle)."""
    name = BEAM_TABLES.get((large_lens, beams))
    if name is None:
        raise ArisError(f"{beams} beams{' with the telephoto lens' if large_lens else ''}: no ARIS lens has them")
    return np.array(_tables()[name])


@dataclass(frozen=True)
class Frame:
    index: int
    time_s: float  # the recording PC's clock, seconds since 1970
    intensities: np.ndarray  # beams x samples, uint8, port first (sonarnav's order)
    beam_angles_rad: np.ndarray  # ascending, positive to starboard
    start_range_m: float
    range_resolution_m: float
    sound_speed_m_s: float
    frequency_hz: float
    system: str


def read_frame_header(header: bytes) -> dict:
    if len(header) < HEADER_BYTES:
        raise ArisError(f"a frame header of {len(header)} bytes: it is {HEADER_BYTES}")
    u32 = lambda offset: struct.unpack_from("<I", header, offset)[0]  # noqa: E731
    version = u32(12)
    if version != SIGNATURE:
        raise ArisError(f"frame Version 0x{version:08x}, not DDF_05 (0x{SIGNATURE:08x})")
    out = {"index": u32(0), "time_us": struct.unpack_from("<Q", header, 4)[0], "ping_mode": u32(436),
           "high_frequency": bool(u32(440)), "sample_period_us": u32(452),
           "sound_speed_m_s": struct.unpack_from("<f", header, 464)[0], "samples": u32(468),
           "start_delay_us": u32(476), "large_lens": bool(u32(480)), "system": u32(484), "reordered": u32(516)}
    c = out["sound_speed_m_s"]
    if not (math.isfinite(c) and 1300.0 <= c <= 1700.0):
        raise ArisError(f"SoundSpeed {c} m/s: not in 1300-1700")
    if not 1 <= out["samples"] <= 16384:
        raise ArisError(f"SamplesPerBeam {out['samples']}: not in 1-16384")
    if not 1 <= out["sample_period_us"] <= 1000:
        raise ArisError(f"SamplePeriod {out['sample_period_us']} us: not in 1-1000")
    out["beams"] = beams_of_ping_mode(out["ping_mode"])
    return out


def frame_from(header: dict, samples: bytes) -> Frame:
    n_beams, n_samples = header["beams"], header["samples"]
    if len(samples) != n_beams * n_samples:
        raise ArisError(f"frame {header['index']}: {len(samples)} bytes of samples, not {n_samples} x {n_beams}")
    if not header["reordered"]:
        raise ArisError(f"frame {header['index']}: ReorderedSamples is 0 (the sonar's raw order, which files "
                        "do not hold)")
    c = header["sound_speed_m_s"]
    image = np.frombuffer(samples, np.uint8).reshape(n_samples, n_beams)
    # ARIS beam 0 is the right-most, and its table's angle negative: beam i lies -table[i] to
    # starboard. Reversed, the beams run port to starboard.
    angles = np.radians(-beam_centres_deg(n_beams, header["large_lens"])[::-1]).astype(np.float32)
    high, low = FREQUENCIES_HZ.get(header["system"], (0.0, 0.0))
    return Frame(index=header["index"], time_s=header["time_us"] * 1e-6,
                 intensities=np.ascontiguousarray(image.T[::-1]), beam_angles_rad=angles,
                 start_range_m=header["start_delay_us"] * 1e-6 * c / 2,
                 range_resolution_m=header["sample_period_us"] * 1e-6 * c / 2, sound_speed_m_s=c,
                 frequency_hz=high if header["high_frequency"] else low,
                 system=SYSTEMS.get(header["system"], f"system type {header['system']}")
                 + (" telephoto" if header["large_lens"] else ""))


def is_aris(head: bytes) -> bool:
    return len(head) >= 4 and struct.unpack_from("<I", head)[0] == SIGNATURE


def read_file(path: str | Path) -> Iterator[Frame]:
    """The frames of an .aris file, in order, read as they are asked for; ArisError (naming
    the frame's offset) on the first bad one."""
    with open(path, "rb") as f:
        head = f.read(HEADER_BYTES)
        if len(head) < HEADER_BYTES or not is_aris(head):
            raise ArisError(f"{path}: not an ARIS file (its first 4 bytes are not the DDF_05 signature)")
        offset = HEADER_BYTES
        while raw := f.read(HEADER_BYTES):
            try:
                header = read_frame_header(raw)
                yield frame_from(header, f.read(header["beams"] * header["samples"]))
            except ArisError as exc:
                raise ArisError(f"{path}: frame at offset {offset}: {exc}") from None
            offset = f.tell()
