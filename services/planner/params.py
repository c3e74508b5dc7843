"""What the planner is configured with (the `[planner]` table of a service's config)."""

from __future__ import annotations

from dataclasses import dataclass

from ..tracking.core import TrackerParams
from . import astar, colregs


@dataclass(frozen=True)
class AisUse:
    """How other vessels' AIS reports (`sensors/ais/report`) feed the tracker."""

    enabled: bool = True
    # a report's position is the vessel's own GNSS, at its antenna, not its centre: a metre
    # or two off. Its zone, r_pro from that position, is not grown for it: grown by two sigma,
    # it would take in a vehicle that has just overtaken the vessel, leaving no way out
    position_sigma_m: float = 1.5
    # speed over ground to 0.1 knot, from the vessel's GNSS; a track is moving when its speed
    # is three of these (at 0.15, a vessel at 0.3 m/s would not count as moving)
    velocity_sigma_m_s: float = 0.05
    default_length_m: float = 5.0  # a vessel that has not sent its size is taken for this long
    range_m: float = 150.0  # reports from farther off are ignored

    def __post_init__(self):
        for name in ("position_sigma_m", "velocity_sigma_m_s", "default_length_m", "range_m"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, not {getattr(self, name)}")


@dataclass(frozen=True)
class PlannerServiceParams:
    pose_history_s: float = 5.0  # poses kept to find the one each ping was taken at
    max_pose_gap_s: float = 1.0  # no pose within this of a ping: do not plan on it
    neighbours: int = 8  # 8: the paper's 4-geometry; 16 or 24: its 8-geometry (the 5x5 neighbourhood)
    smooth_path: bool = True  # line-of-sight shortening of the A* path before placing waypoints
    approach_blocked_goal: bool = True  # a blocked or walled-off goal: go as near as is safe, then hold
    # inside a protection zone (a start at a berth, a cut-in while rounding): plan the way out,
    # never into the obstacle grown by the vehicle's radius; false: the paper's "no path"
    leave_zones: bool = True
    obstacle_memory_s: float = 60.0  # zones outside the sonar's sector are kept this long; 0: the current frame only
    # beyond the paper's snapshots: a tracked moving obstacle's zone covers where it will be
    # over `horizon_s`; `min_speed_m_s` (and three times its uncertainty, and against the
    # rest of the scene) is what counts as moving
    velocity_aware: bool = True
    horizon_s: float = 10.0
    min_speed_m_s: float = 0.05
    # a plan may pass a tracked obstacle on the other side than the last plan did only if
    # holding to the old side makes the path this much longer (a fraction); 0: no commitment
    side_hysteresis: float = 0.15
    beam_width_deg: float = 1.0  # a detection's bearing is known to a beam: for heads that do not say theirs
    # fault drills only: sleep this long before each plan, as a computer too slow for the
    # pipeline would take (0 in any real use)
    drill_delay_s: float = 0.0
    # the goal is declared unreachable (Path.goal_unreachable; the mission service tells the
    # shore) after this long of plans finding it blocked or walled off in view; 0: never
    unreachable_after_s: float = 30.0
    tracking: TrackerParams = TrackerParams()
    # the rules of the road for tracked vessels (head-on: port to port; crossing from
    # starboard: give way astern); a plan that cannot keep them is made without
    colregs: colregs.ColregsParams = colregs.ColregsParams()
    # with persistence on (tracking.persist_hits > 1), an obstacle this close is avoided from
    # its first ping: there is no time to wait for a second
    one_ping_within_m: float = 5.0
    # a zone reaches at least this far beyond the obstacle grown by the vehicle's radius: the
    # paper's r_pro is counted from an obstacle's centre, so round a big one (a pontoon's face
    # fitted with one circle) it would end at the obstacle's own surface
    min_clearance_m: float = 0.5
    # a goal the protection zones put out of reach is planned to through a passage the
    # standing obstacles leave room in, their zones narrowed to their core plus
    # narrow_clearance_m (search.NARROW_PASSAGE), once the full zones have kept it out of reach,
    # and the vehicle held as near as they allow, for narrow_after_s (reach.Reachability.squeeze:
    # tried at once, the gaps a ring's unseen piles leave would pass for passages). Not once
    # the goal is found out of reach, and given up when squeezing brings the vehicle no nearer.
    # The clearance covers a metre of GPS noise: at 0.5 m a passage's piles can be touched
    # (docs/harbour.md)
    narrow_passages: bool = True
    narrow_clearance_m: float = 0.8
    narrow_after_s: float = 10.0
    # giving way by taking the way off (see Path's GIVING_WAY): the vehicle, its thrust off,
    # comes to rest within about this many seconds of its speed (the hull's surge time constant)
    stop_coast_s: float = 3.0
    ais: AisUse = AisUse()

    def __post_init__(self):
        if self.neighbours not in astar.NEIGHBOURHOODS:
            raise ValueError(f"neighbours must be one of {sorted(astar.NEIGHBOURHOODS)}, not {self.neighbours}")
        for name in ("horizon_s", "min_speed_m_s", "side_hysteresis", "drill_delay_s", "unreachable_after_s",
                     "min_clearance_m", "stop_coast_s", "narrow_after_s", "narrow_clearance_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must not be negative, not {getattr(self, name)}")
