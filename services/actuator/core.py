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
