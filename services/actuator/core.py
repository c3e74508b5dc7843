"""The thrust mapping of paper §6.3, eq. (13)-(14), and the actuator's failsafe.

    f(Th_L) = 12.8 * sqrt((SurgeRef + HeadRef) / 2) + 128
    f(Th_R) = 12.8 * sqrt((SurgeRef - HeadRef) / 2) + 128

with -12.8 * sqrt(-(.)) + 128 where the argument is negative, truncated to an integer
(the paper's example: 156.62 -> 156, 37.49 -> 37) and limited to 0-255. 127 and 128 stop
the propeller; neutral is sent as 128 on both sides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

NEUTRAL = 128
GAIN = 12.8


def thrust_command(drive: float) -> int:
    """One side of eq. (13)/(14); `drive` is (SurgeRef +/- HeadRef) / 2."""
    value = GAIN * math.sqrt(drive) + NEUTRAL if drive >= 0 else -GAIN * math.sqrt(-drive) + NEUTRAL
    return int(min(255, max(0, math.trunc(value))))


def thrust_mapping(surge_ref: int, head_ref: int) -> tuple[int, int]:
    """(left, right) thrust commands for the references; HeadRef > 0 turns to starboard."""
    return thrust_command((surge_ref + head_ref) / 2.0), thrust_command((surge_ref - head_ref) / 2.0)


def thrust_to_drive(command: int) -> float:
    """Inverse of `thrust_command` (up to truncation): the drive a command asks for;
    127 and 128 give exactly 0 (the propeller stops)."""
    if command in (127, 128):
        return 0.0
    d = (command - NEUTRAL) / GAIN
    return math.copysign(d * d, d)


@dataclass(frozen=True)
class ActuatorParams:
    command_timeout_s: float = 0.5  # no fresh guidance command for this long: neutral


def actuate(now: float, last_command_at_s: float | None, surge_ref: int, head_ref: int,
            params: ActuatorParams) -> tuple[int, int, str]:
    """(left, right, neutral_reason); never holds a stale command."""
    if last_command_at_s is None:
        return NEUTRAL, NEUTRAL, "no_command"
    if now - last_command_at_s > params.command_timeout_s:
        return NEUTRAL, NEUTRAL, "stale"
    if surge_ref == 0 and head_ref == 0:
        return NEUTRAL, NEUTRAL, "stopped"
    left, right = thrust_mapping(surge_ref, head_ref)
    return left, right, ""


# --- pulse widths for ESCs (a servo controller such as the Pololu Maestro) -------------------


@dataclass(frozen=True)
class PwmParams:
    """How a thrust command 0-255 becomes an ESC pulse: 127/128 (and `dead_band` around
    them) give `neutral_us`; 255 gives `max_us` (full ahead), 0 gives `min_us` (full
    astern), linear in between on each side."""

    neutral_us: float = 1500.0
    min_us: float = 1100.0
    max_us: float = 1900.0
    dead_band: int = 0  # commands within this many steps of 127/128 are neutral too (an ESC's own dead band)

    def __post_init__(self):
        if not (500.0 <= self.min_us < self.neutral_us < self.max_us <= 2500.0):
            raise ValueError("pulse widths must satisfy 500 <= min_us < neutral_us < max_us <= 2500")
        if not (0 <= self.dead_band <= 60):
            raise ValueError("dead_band must be in 0..60 steps")


def command_to_pulse_us(command: int, p: PwmParams, reverse: bool = False) -> float:
    """The pulse for one thruster's command; `reverse` for a propeller mounted or wired
    the other way round."""
    if command >= 128:
        f = (command - 128) / 127.0
    elif command <= 127:
        f = (command - 127) / 127.0
    if abs(f) * 127.0 <= p.dead_band:
        f = 0.0
    f = max(-1.0, min(1.0, -f if reverse else f))
    return p.neutral_us + f * ((p.max_us - p.neutral_us) if f > 0 else (p.neutral_us - p.min_us))


def pulse_to_command(pulse_us: float, p: PwmParams, reverse: bool = False) -> int:
    """The inverse (an ESC's reading of the pulse, in the simulator)."""
    if pulse_us >= p.neutral_us:
        f = (pulse_us - p.neutral_us) / (p.max_us - p.neutral_us)
    else:
        f = (pulse_us - p.neutral_us) / (p.neutral_us - p.min_us)
    f = max(-1.0, min(1.0, -f if reverse else f))
    if abs(f) < 0.5 / 127.0:
        return NEUTRAL
    return int(round(128 + f * 127)) if f > 0 else int(round(127 + f * 127))
