"""The mission manager: the mission in force and what a command from the shore does to
it. A command that does not fit changes nothing and says why."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ...schemas import messages as m

# ids are the base id and a revision, so a new goal is a new mission for every service
# (they restart their plans) while stop/resume keep it (they only hold or go on)


@dataclass(frozen=True)
class MissionPlan:
    """What a mission asks of the vehicle (a scenario's [mission] table, the mission service's
    [params.plan]); `message` makes the Mission the services receive."""

    start_m: tuple[float, float] = (0.0, 0.0)
    goal_m: tuple[float, float] = (0.0, 20.0)
    surge_ref: int = 22
    protection_radius_m: float = 3.5
    waypoint_spacing_m: float = 1.3
    waypoint_radius_m: float = 0.5
    replan_period_s: float = 1.6
    origin_lat_deg: float = 7.2  # Songkhla, where the paper comes from
    origin_lon_deg: float = 100.6

    def __post_init__(self):
        # what the Mission message (and so every service) would refuse mid-run, said at once
        if not -100 <= self.surge_ref <= 100:
            raise ValueError(f"surge_ref {self.surge_ref} is outside -100..100 (SurgeRef of eq. 7)")
        for name in ("start_m", "goal_m"):
            v = getattr(self, name)
            if not all(math.isfinite(x) and abs(x) <= MissionLimits.max_goal_distance_m for x in v):
                raise ValueError(f"{name} {list(v)} must be finite and within "
                                 f"{MissionLimits.max_goal_distance_m:.0f} m of the origin")
        if math.dist(self.start_m, self.goal_m) < self.waypoint_radius_m:
            raise ValueError(f"goal_m {list(self.goal_m)} is within waypoint_radius_m of start_m: nothing to do")
        if not 0 < self.protection_radius_m <= 30:
            raise ValueError(f"protection_radius_m {self.protection_radius_m} must be in (0, 30]")
        if not 0.06 <= self.waypoint_spacing_m <= 30:
            raise ValueError(f"waypoint_spacing_m {self.waypoint_spacing_m} must be in [0.06, 30]")
        if not 0.01 <= self.waypoint_radius_m <= 30:
            raise ValueError(f"waypoint_radius_m {self.waypoint_radius_m} must be in [0.01, 30]")
        if not 0 <= self.replan_period_s <= 60:
            raise ValueError(f"replan_period_s {self.replan_period_s} must be in [0, 60]")
        if not (-90 <= self.origin_lat_deg <= 90 and -180 <= self.origin_lon_deg <= 180):
            raise ValueError("origin_lat_deg must be in [-90, 90] and origin_lon_deg in [-180, 180]")

    def message(self, mission_id: str, vehicle_radius_m: float, active: bool = True) -> m.Mission:
        return m.Mission(mission_id=mission_id, start_m=self.start_m, goal_m=self.goal_m, surge_ref=self.surge_ref,
                         protection_radius_m=self.protection_radius_m, vehicle_radius_m=vehicle_radius_m,
                         waypoint_spacing_m=self.waypoint_spacing_m, waypoint_radius_m=self.waypoint_radius_m,
                         replan_period_s=self.replan_period_s, origin_lat_deg=self.origin_lat_deg,
                         origin_lon_deg=self.origin_lon_deg, active=active)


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
