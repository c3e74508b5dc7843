"""A boat records every frame: some 0.4 MB a second, over a gigabyte an hour. The recording
is therefore cut into parts (a new file past a size or an age), and the oldest parts are
deleted once the kept ones exceed a total size or age. Pure decisions on (name, size, time)
facts; the monitor does the file work."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Part:
    path: str
    size_bytes: int
    modified_s: float  # when it was last written (UNIX time)


def should_rotate(size_bytes: int, opened_s: float, now_s: float, part_max_mb: float, part_max_s: float) -> bool:
    """Whether the part being written is full: past its size or its age (0: no limit)."""
    return (part_max_mb > 0 and size_bytes >= part_max_mb * 1e6) or (part_max_s > 0 and now_s - opened_s >= part_max_s)


def to_drop(parts: list[Part], current: str, now_s: float, keep_mb: float, keep_s: float) -> list[Part]:
    """The parts to delete, oldest first: those last written more than `keep_s` ago, then the
    oldest while the rest exceed `keep_mb` (0: no limit). The part being written is kept."""
    old = sorted((p for p in parts if p.path != current), key=lambda p: (p.modified_s, p.path))
    drop = [p for p in old if keep_s > 0 and now_s - p.modified_s > keep_s]
    kept = [p for p in old if p not in drop]
    if keep_mb > 0:
        total = sum(p.size_bytes for p in kept) + sum(p.size_bytes for p in parts if p.path == current)
        for p in kept:
            if total <= keep_mb * 1e6:
                break
            drop.append(p)
            total -= p.size_bytes
    return drop


def part_number(name: str, path: str) -> int:
    """0 for the recording's own name, N for its -N part."""
    stem = Path(path).stem
    middle = Path(name).name[len(stem):-len(Path(path).suffix) or None]
    return int(middle[1:]) if middle else 0


def next_part(path: str) -> str:
    """The file to write next: `path` when none of its parts exists, else the part after the
    last (a restarted monitor, or a new part, keeps what came before; a deleted old part's
    name is not taken again)."""
    existing = parts_of(path)
    if not existing:
        return path
    last = max(part_number(f, path) for f in existing)
    p = Path(path)
    return str(p.with_name(f"{p.stem}-{last + 1}{p.suffix}"))


def parts_of(path: str) -> list[str]:
    """The files a recording at `path` is written to: path itself and path-1, path-2 ...
    (and nothing else in its folder)."""
    p = Path(path)
    pattern = re.compile(rf"{re.escape(p.stem)}(-\d+)?{re.escape(p.suffix)}")
    return sorted(str(f) for f in p.parent.glob(f"{p.stem}*{p.suffix}") if pattern.fullmatch(f.name))
