"""The planner's decision at a ping: from the picture, the pose, the mission and what the
last decision left, the plan to publish and the state for the next (`decide`).

In order: out of a moving vessel's way first; else the plan to the goal (or, while the goal
is out of reach, to the hold point) under the rules of the road, holding to the sides the
tracks were passed on; where no way in view keeps the rules, taking the way off if that
keeps the vehicle clear, else a plan without the rules (not hitting anything comes first);
then what the plan says of the goal, which ripens over time into the verdict that it is
out of reach, and the hold point that goes with it.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace

import numpy as np

from ...schemas import messages as m
from ..shared.fan import FanGeometry
from ..shared.geometry import bearing
from . import colregs
from .params import PlannerServiceParams
from .reach import GoalVerdict, Reachability
from .scene import Picture
from .search import Plan, PlannerState, goal_in_view, judge_goal, stop_plan
from .sides import plan_with_commitment
from .way import plan_clear_of
from .zones import Pose, Zone, clearance, inside_zone, narrowed, turned

FACING_MARGIN_M = 1.0  # a goal out of the sector this much inside the view's range is judged facing it
# what guidance is to do with a found plan, by its reason (a reason not here is a path to the goal)
MODE_OF_REASON = {m.NARROW_PASSAGE: m.NARROW, m.CLEARING_WAY: m.CLEAR_WAY, m.GIVING_WAY: m.STOP,
                  m.LEAVING_ZONE: m.ELSEWHERE, m.APPROACH_BLOCKED: m.ELSEWHERE, m.APPROACH_UNREACHABLE: m.ELSEWHERE}


def mode_of(found: bool, reason: str) -> str:
    """Path.mode: what guidance is to do with a plan that is `found` for `reason`."""
    return MODE_OF_REASON.get(reason, m.TO_GOAL) if found else m.KEEP


@dataclass(frozen=True)
class Goal:
    """What a decision needs of the mission."""

    goal_w: np.ndarray  # world frame
    waypoint_spacing_m: float


@dataclass(frozen=True)
class Mind:
    """What one decision leaves for the next."""

    search: PlannerState = field(default_factory=PlannerState)
    commitments: dict = field(default_factory=dict)  # track id -> the side the last plan passed it on
    reach: Reachability = field(default_factory=Reachability)
    hold_w: np.ndarray | None = None  # where to hold, set exactly while the goal is declared unreachable


@dataclass(frozen=True)
class Decision:
    plan: Plan
    reason: str  # Path.reason: why the plan is what it is
    mode: str  # Path.mode: what guidance is to do with it
    clearance_m: float  # from the vehicle to the nearest zone's core, where obstacles are now (inf: none)
    side: str  # "", "kept" or "switched": see sides.plan_with_commitment
    rules: str  # "" (no rules to keep), "kept" or "yielded" (made without them)
    cleared_way: bool  # out of a vessel's way
    gave_way: bool  # the way taken off for a vessel (GIVING_WAY)
    verdict_changed: bool  # the goal declared unreachable (Mind.reach.unreachable), or reachable again


def decide(geometry: FanGeometry, picture: Picture, pose: Pose, goal: Goal, mind: Mind, stamp_s: float,
           own_speed_m_s: float, params: PlannerServiceParams) -> tuple[Decision, Mind]:
    """The decision at a ping taken at `stamp_s` with the vehicle at `pose` going at
    `own_speed_m_s`, and the mind after it (`mind` itself is left as it was)."""
    zones, ids = picture.zones, picture.ids
    reach = mind.reach
    # what stands still at its least, for a passage its full zones close (NARROW_PASSAGE); not
    # once the goal is found out of reach: only the full zones undo that (from the hold point,
    # the passages of a ring seen only in part would undo the verdict, round and round it)
    narrow = ([narrowed(z, params.narrow_clearance_m) if not moving else z for z, moving in zip(zones, picture.moving)]
              if params.narrow_passages and reach.squeeze and not reach.unreachable else None)
    options = dict(smooth=params.smooth_path, approach=params.approach_blocked_goal, neighbours=params.neighbours,
                   leave_zones=params.leave_zones, narrow_zones=narrow)
    holding = mind.hold_w is not None
    target_w = mind.hold_w if holding else goal.goal_w  # a goal out of reach: plan to the hold point

    def to_target(state: PlannerState, commitments: dict, **barriers) -> tuple[Plan, dict, str]:
        return plan_with_commitment(geometry, state, zones, ids, commitments, pose, target_w,
                                    goal.waypoint_spacing_m, params.side_hysteresis, **barriers, **options)

    standing = picture.standing
    narrow_standing = [z for z, m in zip(narrow, picture.moving) if not m] if narrow is not None else None
    verdicts: dict[str, GoalVerdict] = {}  # each judged once a ping: a view drawn and labelled each time

    def judged(what: str) -> GoalVerdict:
        """The goal judged on every zone ("all") or on what stands still ("standing")."""
        if what not in verdicts:
            zones_, narrow_ = (zones, narrow) if what == "all" else (standing, narrow_standing)
            verdicts[what] = judge_goal(geometry, zones_, pose, goal.goal_w, narrow_)
        return verdicts[what]
    commitments, side, rules, cleared_way, gave_way = mind.commitments, "", "", False, False
    result = plan_clear_of(geometry, mind.search, zones, picture.way_zones, pose, goal.waypoint_spacing_m,
                           picture.way_sides, params.neighbours, params.smooth_path,
                           picture.way_stay_sides) if picture.way_zones else None
    if result is not None:  # in a vessel's way: out of it first
        cleared_way, barriers = True, []
        evidence = judged("all")
    else:
        barriers = picture.barriers
        result, commitments, side = to_target(mind.search, mind.commitments, barriers=barriers)
        evidence = GoalVerdict.of(result.reason)
    # a vessel on or before the goal is passing: whether the goal is out of reach is a matter
    # for what stands still (a slow vessel over the goal would have it declared unreachable)
    if any(picture.moving) and evidence.out_of_reach:
        evidence = judged("standing")
    if barriers:
        kept = result.found
        # the rules, not the zones, keep the plan from the goal (it stops short, by the
        # vessel's course ahead of it, where the vessel will be)
        barred = not kept or (GoalVerdict.of(result.reason).out_of_reach and not judged("all").out_of_reach)
        if barred and _stop_keeps_clear(picture, zones, own_speed_m_s, params.stop_coast_s):
            # no way in view keeps the rules (astern of a vessel from abeam is outside the
            # sonar's sector): take the way off and let it cross (rule 8(e)), rather than
            # turn away ahead of it, where it is then the one overtaking us
            result, side, kept, gave_way = stop_plan(geometry, result.state, pose), "", True, True
        elif not kept:  # no way that keeps the rules: not hitting anything comes first
            result, commitments, side = to_target(result.state, commitments)
        elif GoalVerdict.of(result.reason).out_of_reach:
            # the rules bar the way for now, not the zones: that is no evidence that the goal
            # is out of reach (nor are the vessels, as above)
            evidence = judged("standing")
        rules = "kept" if kept else "yielded"
    verdict, judged_in_view, distance_m = _seen_facing_the_goal(
        geometry, standing, narrow_standing, pose, goal.goal_w, judged("all") if holding else evidence)
    reach = copy.copy(reach)
    changed = reach.update(verdict, judged_in_view, stamp_s, params.unreachable_after_s, distance_m,
                           params.narrow_after_s)
    hold_w = mind.hold_w
    if changed:
        # where the vehicle is, or if that is inside a zone, the end of the approach
        inside = any(inside_zone(np.zeros(2), z) for z in zones)
        hold_w = (None if not reach.unreachable else
                  result.waypoints_world_m[-1] if inside and result.found else pose.position)
    reason = result.reason
    if holding and result.found and verdict.out_of_reach:
        reason = verdict.approach_reason  # the path goes to the hold point: it stops short of the goal
    # where obstacles are now, not where a moving one's swept zone says it will be
    gap = clearance(zones if not params.velocity_aware else [z for z, i in zip(zones, ids) if i is not None])
    decision = Decision(result, reason, mode_of(result.found, reason), gap, side, rules, cleared_way, gave_way, changed)
    return decision, replace(mind, search=result.state, commitments=commitments, reach=reach, hold_w=hold_w)


def _seen_facing_the_goal(geometry: FanGeometry, standing: list[Zone], narrow_standing: list[Zone] | None,
                          pose: Pose, goal_w: np.ndarray, verdict: GoalVerdict) -> tuple[GoalVerdict, bool, float]:
    """The verdict on the goal for `Reachability`, whether it was judged in view, and the
    distance to the goal. A goal in range but abeam or astern is judged on what stands still,
    held round the vehicle and seen facing the goal, which may wall it off (beside a ring
    whose goal is mostly out of the sector, no evidence would ever be gathered). It cannot
    open a way: what was never seen looks free."""
    in_view = not goal_in_view(geometry, goal_w, pose)[1]
    distance_m = float(np.hypot(*(pose.position - goal_w)))
    if not in_view and distance_m < geometry.max_range_m - FACING_MARGIN_M:
        facing = bearing(pose.position, goal_w)
        facing_verdict = judge_goal(
            geometry, turned(standing, pose.heading_rad, facing), Pose(pose.x_m, pose.y_m, facing), goal_w,
            None if narrow_standing is None else turned(narrow_standing, pose.heading_rad, facing))
        if facing_verdict.out_of_reach:
            return facing_verdict, True, distance_m
    return verdict, in_view, distance_m


def _stop_keeps_clear(picture: Picture, zones: list[Zone], own_speed_m_s: float, coast_s: float) -> bool:
    """Whether the vehicle, its way taken off, stays clear: outside every zone, and every
    vessel it gives way to passing where it comes to rest by more than that vessel's zone."""
    if not picture.give_way or any(inside_zone(np.zeros(2), z) for z in zones):
        return False
    rest = np.array([0.0, own_speed_m_s * coast_s])
    return all(colregs.closest_approach(centre - rest, velocity)[0] > radius
               for centre, velocity, radius in picture.give_way)
