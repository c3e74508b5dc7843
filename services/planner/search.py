"""The re-planner of paper §3 (steps 7-12): the sonar view as a grid with the zones
blocked, the A* path to the goal, its waypoints every C metres carried to the world frame
(eq. 5-6), and, when no path exists, the previous waypoints again (steps 12.4.1-12.4.2);
beyond the paper, the ways out of a zone and the approach to a goal out of reach.

A plan is a function of the zones, the pose, the goal and the state the last plan left:
`plan` returns the plan and the new state (`Plan.state`) and changes nothing it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np

# Path.reason, the why of each plan, is defined with the message
from ...schemas.messages import (APPROACH_BLOCKED, APPROACH_UNREACHABLE, GIVING_WAY, GOAL_BLOCKED, LEAVING_ZONE,
                                 NARROW_PASSAGE, START_BLOCKED, UNREACHABLE)
from ..shared.fan import FanGeometry
from ..shared.geometry import vehicle_to_world, world_to_vehicle
from .astar import astar, smooth_path
from .reach import GoalVerdict
from .zones import Pose, Zone, inside_zone, zone_depth, zones_to_leave


APPROACH_TOLERANCE_M = 0.3  # approaching a goal out of reach: as near as this to the nearest is near enough


REACHED_SEARCH_BUDGET = 40_000  # expansions (3-5 ms of search): see `plan`


@dataclass(frozen=True, eq=False)
class PlannerState:
    previous_waypoints: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    previous_plan_id: int = 0
    plans: int = 0
    no_path: int = 0
    blocked_in_a_row: int = 0  # plans in a row that found the vehicle inside a protection zone
    squeezing: bool = False  # the latest plan went through a narrow passage (NARROW_PASSAGE)
    goal_reached: bool = False  # the latest plan's search reached the goal within REACHED_SEARCH_BUDGET


@dataclass(frozen=True, eq=False)
class Plan:
    found: bool
    reason: str
    path_px: np.ndarray  # (N, 2) int32 (row, col); empty when not found
    waypoints_world_m: np.ndarray  # (M, 2); the previous waypoints when not found
    goal_px: tuple[int, int]
    path_length_m: float
    expanded: int
    plan_id: int  # id of the plan the waypoints belong to
    state: PlannerState  # the state after this plan, for the next


def free_space(geometry: FanGeometry, zones: list[Zone], barriers=()) -> np.ndarray:
    """Step 7-8: the fan as the search region, protection zones blocked (uint8, 1 = free).
    `barriers`: vehicle-frame segments ((x0, y0), (x1, y1)) also blocked (see `side_barrier`)."""
    free = geometry.mask.copy()
    for a, b in barriers:
        (r0, c0), (r1, c1) = geometry.vehicle_to_pixel(np.array([a, b]))
        cv2.line(free, (int(round(c0)), int(round(r0))), (int(round(c1)), int(round(r1))), 0, thickness=3)
    shift = 4  # sub-pixel drawing: coordinates in 1/16 px
    scale = 1 << shift
    centres_px = geometry.vehicle_to_pixel(np.array([z.center_m for z in zones], float).reshape(-1, 2)).tolist()
    for z, (row, col) in zip(zones, centres_px):
        # cv2 draws around integer pixel centres; +0.5 px keeps every cell whose centre
        # is inside the zone blocked.
        a = z.semi_axes_m[0] / geometry.resolution_m + 0.5
        b = z.semi_axes_m[1] / geometry.resolution_m + 0.5
        if not (math.isfinite(row) and math.isfinite(col)) or max(abs(row), abs(col)) > 1e5:
            continue
        cv2.ellipse(free, (int(round(col * scale)), int(round(row * scale))),
                    (int(round(a * scale)), int(round(b * scale))),
                    math.degrees(z.orientation_rad) - 90.0, 0, 360, 0, thickness=-1, lineType=cv2.LINE_8,
                    shift=shift)
    return free


def resample_path(points_m: np.ndarray, spacing_m: float) -> np.ndarray:
    """Waypoints every `spacing_m` of arc length along a polyline (C of Fig. 3), the
    polyline's end always included; the start is not a waypoint."""
    if len(points_m) < 2:
        return points_m[-1:].copy()
    seg = np.diff(points_m, axis=0)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    total = arc[-1]
    marks = np.arange(spacing_m, total, spacing_m)
    if len(marks) and total - marks[-1] < 0.5 * spacing_m:
        marks = marks[:-1]  # the end follows closely: let it stand in for the last mark
    xs = np.interp(marks, arc, points_m[:, 0])
    ys = np.interp(marks, arc, points_m[:, 1])
    return np.vstack([np.column_stack([xs, ys]), points_m[-1:]])


def goal_in_view(geometry: FanGeometry, goal_world: np.ndarray, pose: Pose) -> tuple[np.ndarray, bool]:
    """Eq. (3)-(4): the goal in the vehicle frame; brought to the fan's edge along its
    bearing when outside the view. Returns (point, was_clamped)."""
    gv = world_to_vehicle(goal_world, pose.position, pose.heading_rad)
    inside = geometry.contains(gv) and math.hypot(*gv) <= geometry.max_range_m - 0.1
    return (gv, False) if inside else (geometry.clamp_into_view(gv), True)


def goal_pixel(geometry: FanGeometry, goal_world: np.ndarray, pose: Pose) -> tuple[int, int]:
    """The goal's cell (row, col) in the view, on the fan's edge when outside it."""
    goal_v, _ = goal_in_view(geometry, np.asarray(goal_world, dtype=float), pose)
    g_row, g_col = np.floor(geometry.vehicle_to_pixel(goal_v) + 0.5).astype(int)
    return int(min(max(g_row, 0), geometry.rows - 1)), int(min(max(g_col, 0), geometry.cols - 1))


def _approach_point(geometry: FanGeometry, goal_world: np.ndarray, pose: Pose, goal_px: tuple[int, int]):
    """What an approach goes as near as it can to: the goal's cell; for a goal out of view,
    the goal itself, off the view (near it, its cell on the fan's edge may lie in a zone, and
    the cell nearest to that one led away: a goal astern, past a vessel, was left 10 m behind)."""
    _, clamped = goal_in_view(geometry, np.asarray(goal_world, dtype=float), pose)
    if not clamped:
        return goal_px
    off = world_to_vehicle(np.asarray(goal_world, dtype=float), pose.position, pose.heading_rad)
    return tuple(float(x) for x in geometry.vehicle_to_pixel(off))


def nearest_reachable(free: np.ndarray, labels: np.ndarray, start: tuple[int, int],
                      goal: tuple[float, float], tolerance_px: float = 0.0,
                      prefer: tuple[np.ndarray, ...] = ()) -> tuple[int, int] | None:
    """The free cell connected to `start` that is nearest to `goal`; of the cells within
    `tolerance_px` of that nearest distance, the one nearest to `start`. Round a goal walled
    in on every side, the nearest cells form a ring: without the tolerance, each plan picks
    another point of it and the vehicle orbits the goal instead of holding. `prefer`: masks
    of cells to choose from, the first that has any connected to `start`."""
    reachable = labels == labels[start]
    if np.count_nonzero(reachable) <= 1:
        return None
    for mask in prefer:
        if (reachable & (mask > 0)).any():
            reachable &= mask > 0
            break
    rows, cols = np.nonzero(reachable)
    d = np.sqrt((rows - goal[0]) ** 2 + (cols - goal[1]) ** 2)
    near = np.nonzero(d <= d.min() + tolerance_px)[0]
    i = near[int(np.argmin((rows[near] - start[0]) ** 2 + (cols[near] - start[1]) ** 2))]
    return int(rows[i]), int(cols[i])


def leads_deeper(waypoints_world: np.ndarray, zones: list[Zone], pose: Pose, margin_m: float = 0.15,
                 ahead_m: float = 3.0, step_m: float = 0.1) -> bool:
    """Whether following `waypoints_world` from the vehicle (straight legs, the first from
    where it is; the first `ahead_m` of them) takes it more than `margin_m` deeper into a
    zone it is inside. Waypoints planned clear of a zone that the vehicle has cut into lead
    out of it again, or round it no deeper than a chord's cut (eq. 12: 8 cm for the paper's
    C = 1.3 m on r_pro = 2.5 m); waypoints planned before the obstacle was seen, or with a
    pose estimate that has since moved, can lead straight at it."""
    inside = [z for z in zones if inside_zone(np.zeros(2), z)]
    if not inside or len(waypoints_world) == 0:
        return False
    legs = np.vstack([np.zeros((1, 2)), world_to_vehicle(np.asarray(waypoints_world, float).reshape(-1, 2),
                                                          pose.position, pose.heading_rad)])
    pts, travelled = [], 0.0
    for a, b in zip(legs[:-1], legs[1:]):
        n = max(1, int(math.ceil(float(np.hypot(*(b - a))) / step_m)))
        pts.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
        travelled += float(np.hypot(*(b - a)))
        if travelled >= ahead_m:
            break
    pts = np.vstack(pts)
    for z in inside:
        now = float(zone_depth(np.zeros((1, 2)), z)[0])
        if float(zone_depth(pts, z).min()) < now - margin_m / min(z.semi_axes_m):
            return True
    return False


def _no_deeper(geometry: FanGeometry, zones: list[Zone], barriers=()) -> np.ndarray:
    """The cells no deeper in any zone than the vehicle is (free space of the zones it is
    in shrunk to just reach it)."""
    start_m = geometry.pixel_to_vehicle(np.array([geometry.origin_px]))[0]
    shrunk = zones_to_leave(zones, start_m, geometry.resolution_m, margin_m=0.0)
    return free_space(geometry, shrunk if shrunk is not None else zones, barriers)


def plan(geometry: FanGeometry, state: PlannerState, zones: list[Zone], pose: Pose,
         goal_world: np.ndarray, spacing_m: float, smooth: bool = True, approach: bool = False,
         neighbours: int = 8, barriers=(), leave_zones: bool = False, leave_after: int = 5,
         narrow_zones: list[Zone] | None = None) -> Plan:
    """Steps 9-12, from the state the last plan left (`Plan.state` is the next). With `smooth`,
    the A* path is shortened by line of sight before the waypoints are placed on it (beyond
    the paper: its 45-degree steps put the first waypoints off the true course). With
    `approach`, a blocked or walled-off goal is approached as near as the zones allow. With
    `leave_zones`, a vehicle inside protection zones plans its way out (`_leaving_margin`).
    `narrow_zones`: the zones at their least (NARROW_PASSAGE), planned with when the goal is
    out of reach with `zones`."""
    free = free_space(geometry, zones, barriers)
    start = geometry.origin_px
    leaving = False
    state = replace(state, plans=state.plans + 1, blocked_in_a_row=state.blocked_in_a_row + 1 if not free[start] else 0)
    goal = goal_pixel(geometry, goal_world, pose)
    # in a narrow passage, inside the full zones of its sides: on through it
    passage = (_passage_on(geometry, narrow_zones, barriers, start, goal)
               if narrow_zones is not None and state.squeezing and not free[start] else None)
    squeezing = passage is not None
    if squeezing:
        free = passage
    margin_m = _leaving_margin(state, zones, pose, leave_after) if leave_zones and not free[start] else None
    full_free = free
    if margin_m is not None:
        shrunk = zones_to_leave(zones, geometry.pixel_to_vehicle(np.array([start]))[0], geometry.resolution_m,
                                margin_m)
        if shrunk is not None:
            free = free_space(geometry, shrunk, barriers)
            leaving = bool(free[start])

    reason, result = "", None
    # While the goal is being reached, A* alone shows it still reachable, and the labelling
    # below (a third of a millisecond) is not needed; within a budget, as a goal no longer
    # reachable would have A* search the whole reachable view before it said so.
    tried = (astar(free, start, goal, neighbours, max_expanded=REACHED_SEARCH_BUDGET)
             if state.goal_reached and not squeezing and free[start] and free[goal] else None)
    searched = tried.expanded if tried is not None and not tried.found else 0
    if not free[start]:
        reason = START_BLOCKED
    elif tried is not None and tried.found:
        result = tried
    else:
        # A reachability check answers "no path" in about a millisecond, where a failing
        # A* would first exhaust the whole reachable view.
        _, labels = cv2.connectedComponents(free, connectivity=8)
        if squeezing:
            reason = NARROW_PASSAGE
        elif (not free[goal] or labels[start] != labels[goal]) and narrow_zones is not None and not leaving:
            narrow = free_space(geometry, narrow_zones, barriers)
            _, narrow_labels = cv2.connectedComponents(narrow, connectivity=8)
            if narrow[start] and narrow[goal] and narrow_labels[start] == narrow_labels[goal]:
                free, labels, reason = narrow, narrow_labels, NARROW_PASSAGE
        if not free[goal] or labels[start] != labels[goal]:
            reason = GOAL_BLOCKED if not free[goal] else UNREACHABLE
            # inside zones, shrunk to let the vehicle out: the goal is approached from outside
            # them, or where none is in reach, no deeper in than the vehicle is (with a metre of
            # GPS noise, each plan's shrink followed the estimate 0.15 m further in, towards a
            # ring's pile round the goal or onto a channel's fairway pile, and it touched)
            prefer = (full_free, _no_deeper(geometry, zones, barriers)) if leaving else ()
            target = nearest_reachable(free, labels, start, _approach_point(geometry, goal_world, pose, goal),
                                       APPROACH_TOLERANCE_M / geometry.resolution_m, prefer) if approach else None
            if target is not None:
                result = astar(free, start, target, neighbours)
                reason = APPROACH_BLOCKED if reason == GOAL_BLOCKED else APPROACH_UNREACHABLE
        else:
            result = astar(free, start, goal, neighbours)
        if result is not None and not result.found:  # cannot happen after the check; kept honest
            reason = UNREACHABLE
        if searched and result is not None:  # the search that found the goal no longer reached, counted
            result = replace(result, expanded=result.expanded + searched)
    found = result is not None and result.found
    state = replace(state, squeezing=reason == NARROW_PASSAGE, no_path=state.no_path + (not found),
                    goal_reached=found and reason == "" and result.expanded <= REACHED_SEARCH_BUDGET)
    if not found:
        return Plan(False, reason, np.empty((0, 2), np.int32), state.previous_waypoints.copy(), goal, 0.0,
                    result.expanded if result else searched, state.previous_plan_id, state)

    return found_plan(geometry, state, free, result, pose, spacing_m, smooth, reason or (LEAVING_ZONE if leaving else ""),
                  goal)


def _passage_on(geometry: FanGeometry, narrow_zones: list[Zone], barriers, start, goal) -> np.ndarray | None:
    """The view with the zones narrowed, while it still leads from the vehicle to the goal: a
    passage seen to close is left as a zone is (held in it at its narrowed clearance, the
    estimate's noise can carry a vehicle onto the passage's pile)."""
    narrow = free_space(geometry, narrow_zones, barriers)
    if not (narrow[start] and narrow[goal]):
        return None
    _, labels = cv2.connectedComponents(narrow, connectivity=8)
    return narrow if labels[start] == labels[goal] else None


def _leaving_margin(state: PlannerState, zones: list[Zone], pose: Pose, leave_after: int) -> float | None:
    """For a vehicle inside zones: how much deeper the way out of them (`zones_to_leave`) may
    go, or None to keep the paper's answer, the previous waypoints, planned clear of the zone
    (a brief cut-in). With no previous waypoints (a start at a berth, a restart), or after
    `leave_after` plans in a row inside: 15 cm. When the previous waypoints lead deeper in
    (`leads_deeper`: waypoints carried to the world with a GPS filter's first, still moving,
    estimate): no deeper than 5 cm, as the plan after it may be in the same case again."""
    if len(state.previous_waypoints) == 0 or state.blocked_in_a_row > leave_after:
        return 0.15
    return 0.05 if leads_deeper(state.previous_waypoints, zones, pose) else None


def found_plan(geometry: FanGeometry, state: PlannerState, free: np.ndarray, result, pose: Pose, spacing_m: float,
               smooth: bool, reason: str, goal: tuple[int, int]) -> Plan:
    """A found A* path made a plan: shortened by line of sight, waypoints every `spacing_m`
    carried to the world (eq. 5-6), kept as the previous waypoints (`state`: this plan's own,
    its count already taken)."""
    corners = smooth_path(free, result.path_rc) if smooth else result.path_rc
    path_v = geometry.pixel_to_vehicle(corners)
    path_v[0] = 0.0  # the path starts at the sonar itself, not at its pixel's centre
    waypoints_w = vehicle_to_world(resample_path(path_v, spacing_m), pose.position, pose.heading_rad)
    state = replace(state, previous_waypoints=waypoints_w, previous_plan_id=state.plans)
    seg = np.diff(path_v, axis=0)
    return Plan(True, reason, result.path_rc, waypoints_w, goal, float(np.hypot(seg[:, 0], seg[:, 1]).sum()),
                result.expanded, state.plans, state)


def stop_plan(geometry: FanGeometry, state: PlannerState, pose: Pose) -> Plan:
    """The plan of GIVING_WAY: no path, the vehicle's position its one waypoint."""
    state = replace(state, plans=state.plans + 1)
    here = pose.position.reshape(1, 2)
    return Plan(True, GIVING_WAY, np.array([geometry.origin_px], np.int32), here, geometry.origin_px, 0.0, 0,
                state.plans, state)


def judge_goal(geometry: FanGeometry, zones: list[Zone], pose: Pose, goal_world: np.ndarray,
               narrow_zones: list[Zone] | None = None) -> GoalVerdict:
    """Whether the goal could be planned to now, without planning. A vehicle holding while
    its goal is out of reach plans to the hold point; this keeps judging the goal itself (a
    millisecond). With `narrow_zones`, a goal out of reach with `zones`, or a vehicle inside
    them, is judged again with them (see `plan`)."""
    verdict = _judge_goal(geometry, zones, pose, goal_world)
    if verdict is not GoalVerdict.REACHABLE and narrow_zones is not None:
        narrow = _judge_goal(geometry, narrow_zones, pose, goal_world)
        # inside the full zones, what the narrowed ones say is the evidence (inside them the
        # full zones say nothing of the goal, and the vehicle would hold to the time limit)
        if narrow is GoalVerdict.REACHABLE or verdict is GoalVerdict.START_BLOCKED:
            return narrow
    return verdict


def _judge_goal(geometry: FanGeometry, zones: list[Zone], pose: Pose, goal_world: np.ndarray) -> GoalVerdict:
    free = free_space(geometry, zones)
    start = geometry.origin_px
    if not free[start]:
        return GoalVerdict.START_BLOCKED
    goal = goal_pixel(geometry, goal_world, pose)
    if not free[goal]:
        return GoalVerdict.BLOCKED
    _, labels = cv2.connectedComponents(free, connectivity=8)
    return GoalVerdict.REACHABLE if labels[start] == labels[goal] else GoalVerdict.WALLED_OFF


def path_points_m(geometry: FanGeometry, plan_: Plan) -> np.ndarray:
    return geometry.pixel_to_vehicle(plan_.path_px) if len(plan_.path_px) else np.empty((0, 2))
