"""Recorded sonar files of every head sonarnav reads, as pings: each format known by its first
bytes, its geometry read from the file itself.

- 83B: the Imagenex DeltaT's records (deltat.py), as DeltaT.exe writes them;
- .aris: a Sound Metrics ARIS recording (aris.py);
- an Oculus stream: the bytes a Blueprint Oculus head sent over TCP, message after message
  (oculus.py); its SimplePingResults are the pings, anything else is skipped;
- sonarnav's own recording (`sonarnav record --format msgpack`) is read by tools/field/recorder.py.

`read_pings(path)` yields (seconds since the file's first ping, SonarPing), in order.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ...schemas import messages as m
from . import aris, deltat, oculus

FORMATS = ("83b", "aris", "oculus")
OCULUS_CHUNK = 1 << 20
OCULUS_NOMINAL_HZ = 10.0  # the pace of pings whose head sent no time in seconds


class SonarFileError(ValueError):
    pass


def sniff(head: bytes) -> str | None:
    """The format of a file that starts with `head` (its first 16 bytes or more), or None."""
    if head[:3] == deltat.MAGIC:
        return "83b"
    if aris.is_aris(head):
        return "aris"
    if len(head) >= oculus.HEADER.size:
        try:
            oculus.read_header(head)
            return "oculus"
        except oculus.OculusError:
            return None
    return None


def read_pings(path: str | Path) -> Iterator[tuple[float, m.SonarPing]]:
    """The pings of an 83B, ARIS or Oculus file; SonarFileError says what is wrong with it."""
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise SonarFileError(f"{path}: {exc.strerror or exc}") from None
    fmt = sniff(head)
    if fmt is None:
        raise SonarFileError(f"{path}: not a sonar recording sonarnav reads (83B, ARIS or an Oculus stream; it "
                             f"starts {head[:8]!r})")
    readers = {"83b": _deltat, "aris": _aris, "oculus": _oculus}
    try:
        yield from readers[fmt](path)
    except (deltat.DeltaTError, aris.ArisError, oculus.OculusError) as exc:
        raise SonarFileError(str(exc)) from None
    except ValueError as exc:  # what SonarPing itself refuses
        raise SonarFileError(f"{path}: {exc}") from None


def _deltat(path) -> Iterator[tuple[float, m.SonarPing]]:
    epoch = None
    for r in deltat.read_file(path):
        epoch = epoch or r.time
        yield (r.time - epoch).total_seconds(), m.SonarPing(
            stamp_s=0.0, ping_number=r.ping_number, intensities=r.intensities, beam_angles_rad=r.beam_angles_rad,
            range_resolution_m=r.range_resolution_m, sound_speed_m_s=r.sound_speed_m_s, frequency_hz=r.frequency_hz)


def _aris(path) -> Iterator[tuple[float, m.SonarPing]]:
    epoch = None
    for fr in aris.read_file(path):
        epoch = fr.time_s if epoch is None else epoch
        yield fr.time_s - epoch, m.SonarPing(
            stamp_s=0.0, ping_number=fr.index, intensities=fr.intensities, beam_angles_rad=fr.beam_angles_rad,
            range_resolution_m=fr.range_resolution_m, sound_speed_m_s=fr.sound_speed_m_s,
            start_range_m=fr.start_range_m, frequency_hz=fr.frequency_hz)


def _oculus(path) -> Iterator[tuple[float, m.SonarPing]]:
    """A head's TCP stream as captured: the framer cuts it into messages, the SimplePingResults
    are the pings. Version 2 carries pingStartTime in seconds, which gives the pace; version 1's
    (and 0's) is a 32-bit count of no documented unit, so those pings are paced at
    OCULUS_NOMINAL_HZ."""
    framer = oculus.Framer()
    epoch = None
    count = 0
    with open(path, "rb") as f:
        while chunk := f.read(OCULUS_CHUNK):
            for message in framer.feed(chunk):
                if oculus.read_header(message).msg_id != oculus.MSG_SIMPLE_PING_RESULT:
                    continue
                r = oculus.decode_ping_result(message)
                epoch = r.ping_start_time_s if epoch is None else epoch
                when = max(0.0, r.ping_start_time_s - epoch) if r.version == 2 else count / OCULUS_NOMINAL_HZ
                count += 1
                yield when, m.SonarPing(
                    stamp_s=0.0, ping_number=r.ping_id, intensities=oculus.sonar_image(r),
                    beam_angles_rad=r.bearings_rad.astype(np.float32), range_resolution_m=r.range_resolution_m,
                    sound_speed_m_s=r.speed_of_sound_m_s, frequency_hz=r.frequency_hz)
    if framer.buffer:
        raise oculus.OculusError(f"{path}: {len(framer.buffer)} bytes at its end are not a whole message")
