"""`sonarnav record` / `sonarnav replay`: sonar pings from the bus to a file, and from a file
back onto the bus at the pace they were recorded, for field data.

Two formats are written: "83b", the DeltaT's own records (what DeltaT.exe writes; other
DeltaT tools read it), and "msgpack", sonarnav's: a magic line then, per ping, the wall time
it was received and the SonarPing exactly as it was on the wire. Replay takes these and what
other heads record (an ARIS .aris file, a captured Oculus TCP stream: services/sonar/files.py),
knowing them apart by their first bytes, and stamps each ping with the time it is replayed,
since what it feeds is a live system.
"""

from __future__ import annotations

import datetime as dt
import itertools
import time
from dataclasses import replace
from collections.abc import Callable, Iterator
from pathlib import Path

import msgpack

from ...schemas import DecodeError, decode, encode
from ...schemas import keys as K
from ...schemas import messages as m
from ...services.shell.runtime import StopFlag, ZenohConfig, zenoh_config
from ...services.sonar import deltat, files

FORMATS = ("83b", "msgpack")
MAGIC = b"sonarnav-pings-v1\n"


class RecordingError(ValueError):
    pass


def _ping_83b(ping: m.SonarPing, when: float) -> bytes:
    n_bins = ping.intensities.shape[1]
    return deltat.encode(ping.ping_number, dt.datetime.fromtimestamp(when, dt.timezone.utc).replace(tzinfo=None),
                         ping.intensities, ping.beam_angles_rad, ping.range_resolution_m,
                         ping.start_range_m + n_bins * ping.range_resolution_m, ping.sound_speed_m_s,
                         ping.frequency_hz)


def record(out: str | Path, fmt: str, vehicle: str, connect: tuple[str, ...], duration_s: float | None = None,
           stop: StopFlag | None = None, say: Callable[[str], None] = print) -> int:
    """Writes pings until `duration_s` (wall) or a stop; returns how many."""
    import zenoh

    if fmt not in FORMATS:
        raise RecordingError(f"format must be one of {', '.join(FORMATS)}, not {fmt!r}")
    stop = stop or StopFlag()
    count = rejected = 0
    with open(out, "wb") as f, zenoh.open(zenoh_config(ZenohConfig(connect=connect))) as session:
        if fmt == "msgpack":
            f.write(MAGIC)
        packer = msgpack.Packer()

        def on_ping(sample):
            nonlocal count, rejected
            now = time.time()
            payload = sample.payload.to_bytes()
            try:
                ping = decode(m.SonarPing, payload)
            except DecodeError:
                rejected += 1
                return
            f.write(_ping_83b(ping, now) if fmt == "83b" else packer.pack([now, payload]))
            count += 1

        sub = session.declare_subscriber(K.key(vehicle, "sensors/sonar/ping"), on_ping)
        t0 = next_note = time.monotonic()
        while not stop.event.is_set() and (duration_s is None or time.monotonic() - t0 < duration_s):
            stop.event.wait(0.1)
            if time.monotonic() >= next_note:
                say(f"  recording {K.key(vehicle, 'sensors/sonar/ping')} to {out}: {count} pings"
                    + (f", {rejected} malformed skipped" if rejected else ""))
                next_note = time.monotonic() + 5.0
        sub.undeclare()
    return count


def read_pings(path: str | Path) -> Iterator[tuple[float, m.SonarPing]]:
    """(recorded time in seconds, ping) of either format, in order."""
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head == MAGIC:
            for item in msgpack.Unpacker(f, raw=False):  # from just after the magic line
                try:
                    when, payload = item
                    yield float(when), decode(m.SonarPing, payload)
                except (TypeError, ValueError, DecodeError) as exc:
                    raise RecordingError(f"{path}: a bad entry: {exc}") from None
            return
    try:
        yield from files.read_pings(path)
    except files.SonarFileError as exc:
        raise RecordingError(f"{exc}; nor a sonarnav recording") from None


def replay(path: str | Path, vehicle: str, connect: tuple[str, ...], speed: float = 1.0,
           stop: StopFlag | None = None, say: Callable[[str], None] = print) -> int:
    """Publishes the file's pings at their recorded pace (times `speed`); returns how many."""
    import zenoh

    if speed <= 0:
        raise RecordingError(f"speed must be positive, not {speed}")
    stop = stop or StopFlag()
    count = 0
    pings = read_pings(path)
    head = next(pings, None)  # a file that is not pings is refused before any session opens
    if head is None:
        return 0
    with zenoh.open(zenoh_config(ZenohConfig(connect=connect))) as session:
        pub = session.declare_publisher(K.key(vehicle, "sensors/sonar/ping"))
        time.sleep(0.5)  # let the router learn the subscribers before the first ping goes
        start = first = None
        next_note = time.monotonic()
        for when, ping in itertools.chain([head], pings):
            if start is None:
                start, first = time.monotonic(), when
            delay = start + (when - first) / speed - time.monotonic()
            if delay > 0 and stop.event.wait(delay):
                break
            if stop.event.is_set():
                break
            pub.put(encode(replace(ping, stamp_s=time.time())))
            count += 1
            if time.monotonic() >= next_note:
                say(f"  replaying {path}: {count} pings, {when - first:.1f} s in")
                next_note = time.monotonic() + 5.0
        pub.undeclare()
    return count

