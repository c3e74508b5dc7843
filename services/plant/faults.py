"""What the simulated instruments can be told to do wrong, and when: `sonarnav instruments
simulate --fault KIND@T0-T1` and a scenario run's `--instrument-fault`. Light on imports:
the command line lists the kinds."""

from __future__ import annotations

import math
from dataclasses import dataclass

FAULTS = {
    "unplug": "every device gone: pseudo-terminals closed and their paths removed, sockets closed, no heartbeats",
    "gps-no-fix": "the GPS reports no fix (quality 0)",
    "gps-silent": "the GPS sends nothing",
    "heading-silent": "the heading sensor sends nothing",
    "garbage": "bytes that are not sentences, and truncated sentences, between the sentences",
    "bad-checksum": "every sentence's checksum is wrong",
    "scrambled": "nothing but noise on the NMEA lines (a baud-rate mismatch)",
    "autopilot-silent": "the flight controller stops sending (no heartbeat)",
    "disarm": "the flight controller is disarmed",
    "mode-manual": "the flight controller is in MANUAL",
}


@dataclass(frozen=True)
class Fault:
    kind: str
    start_s: float
    end_s: float

    @staticmethod
    def parse(text: str) -> "Fault":
        kind, _, span = text.partition("@")
        if kind not in FAULTS:
            raise ValueError(f"--fault {text!r}: no fault {kind!r}; the faults are {', '.join(FAULTS)}")
        a, _, b = span.partition("-")
        try:
            start, end = float(a), (float(b) if b else math.inf)
        except ValueError:
            raise ValueError(f"--fault {text!r}: expected KIND@START-END in seconds, e.g. unplug@5-8") from None
        if end <= start:
            raise ValueError(f"--fault {text!r}: it must end after it starts")
        return Fault(kind, start, end)


def active(faults: tuple[Fault, ...] | list[Fault], t: float) -> set[str]:
    """The kinds of fault in force at time t."""
    return {f.kind for f in faults if f.start_s <= t < f.end_s}
