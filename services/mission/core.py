"""The mission manager: the mission in force and what a command from the shore does to
it. A command that does not fit changes nothing and says why."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ...schemas import messages as m

# ids are the base id and a revision, so a new goal is a new mission for every service
# (they restart their plans) while stop/resume keep it (they only hold or go on)


@dataclass(frozen=True)
class MissionLimits:
    max_goal_distance_m: float = 5000.0  # a goal farther from the origin than this is refused


def apply(mission: m.Mission | None, cmd: m.MissionCommand, position: tuple[float, float] | None,
          limits: MissionLimits, revision: int) -> tuple[m.Mission | None, bool, str]:
    """(mission after the command, accepted, reason when refused)."""
    if mission is None:
        return None, False, "no mission is loaded"
    if cmd.command == "stop":
        return replace(mission, active=False), True, ""
    if cmd.command == "resume":
        return replace(mission, active=True), True, ""
    # goal
    if len(cmd.goal_m) != 2:
        return mission, False, f"a goal command needs goal_m = [x, y], got {list(cmd.goal_m)}"
    if math.hypot(*cmd.goal_m) > limits.max_goal_distance_m:
        return mission, False, (f"goal ({cmd.goal_m[0]:.0f}, {cmd.goal_m[1]:.0f}) m is more than "
                                f"{limits.max_goal_distance_m:.0f} m from the origin")
    start = position if position is not None else mission.start_m
    base = mission.mission_id.split("#", 1)[0]
    return replace(mission, mission_id=f"{base}#{revision}", start_m=tuple(start), goal_m=tuple(cmd.goal_m),
                   active=True), True, ""
