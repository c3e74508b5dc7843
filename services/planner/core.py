"""The re-planner of paper §3 (steps 7-12) as a pure function of its inputs plus the
previous waypoints it must fall back to.

Inputs: the segmented obstacles of one ping (vehicle frame of that ping), the pose the
vehicle had at that ping, the world goal. Output: the A* path in the sonar view and its
waypoints every C metres carried to the world frame (eq. 5-6), or, when no path exists,
the previous waypoints again (steps 12.4.1-12.4.2).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numba import njit

# Path.reason, the why of each plan, is defined with the message
from ...schemas.messages import (APPROACH_BLOCKED, APPROACH_UNREACHABLE, CLEARING_WAY, GIVING_WAY, GOAL_BLOCKED,
                                 LEAVING_ZONE, NARROW_PASSAGE, START_BLOCKED, UNREACHABLE)
from ..fan import FanGeometry
from ..geometry import vehicle_to_world, world_to_vehicle
from .astar import astar, smooth_path

APPROACH_TOLERANCE_M = 0.3  # approaching a goal out of reach: as near as this to the nearest is near enough
REACHED_SEARCH_BUDGET = 40_000  # expansions (3-5 ms of search): see `plan`


@dataclass(frozen=True)
class Zone:
    """A protection zone in the vehicle frame: an ellipse (a circle when a == b)."""

    center_m: tuple[float, float]
    semi_axes_m: tuple[float, float]
    orientation_rad: float = 0.0  # major axis from +y, clockwise
    # the obstacle itself grown by the vehicle's radius: what a path out of the zone may
    # never enter; None: unknown, and the zone is not shrunk
    core_semi_axes_m: tuple[float, float] | None = None


@dataclass(frozen=True)
class Pose:
    x_m: float
    y_m: float
    heading_rad: float

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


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


@dataclass
class PlannerState:
    previous_waypoints: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))
    previous_plan_id: int = 0
    plans: int = 0
    no_path: int = 0
    blocked_in_a_row: int = 0  # plans in a row that found the vehicle inside a protection zone
    squeezing: bool = False  # the latest plan went through a narrow passage (NARROW_PASSAGE)
    goal_reached: bool = False  # the latest plan's search reached the goal within REACHED_SEARCH_BUDGET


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


def _zone_depth(points: np.ndarray, zone: Zone) -> np.ndarray:
    """Of points (N x 2, vehicle frame): how far out in `zone` each is, as a fraction of its
    semi-axes (1 on its edge, 0 at its centre)."""
    d = np.asarray(points, float) - np.asarray(zone.center_m, float)
    u = np.array([math.sin(zone.orientation_rad), math.cos(zone.orientation_rad)])
    along, across = d @ u, d[:, 0] * u[1] - d[:, 1] * u[0]
    return np.hypot(along / zone.semi_axes_m[0], across / zone.semi_axes_m[1])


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
        now = float(_zone_depth(np.zeros((1, 2)), z)[0])
        if float(_zone_depth(pts, z).min()) < now - margin_m / min(z.semi_axes_m):
            return True
    return False


def zones_to_leave(zones: list[Zone], start_m: np.ndarray, resolution_m: float,
                   margin_m: float = 0.15) -> list[Zone] | None:
    """The zones with each one the vehicle (the start cell's centre, `start_m`, vehicle
    frame) is inside shrunk about its centre to `margin_m` short of it, but never smaller
    than its core; None when that cannot free the vehicle (it is inside a core, or inside a
    zone whose core is unknown). The margin is how much deeper a path out may go."""
    start_m = np.asarray(start_m, float)
    out = []
    for z in zones:
        a, b = z.semi_axes_m
        pad = 0.5 * resolution_m  # free_space blocks every cell whose centre is within half a cell
        grown = replace(z, semi_axes_m=(a + pad, b + pad))
        if not inside_zone(start_m, grown):
            out.append(z)
            continue
        if z.core_semi_axes_m is None:
            return None
        d = start_m - np.asarray(z.center_m, float)
        u = np.array([math.sin(z.orientation_rad), math.cos(z.orientation_rad)])
        along, across = float(d @ u), float(d[0] * u[1] - d[1] * u[0])
        k = math.hypot(along / (a + pad), across / (b + pad)) - (margin_m + pad) / min(a, b)
        ca, cb = z.core_semi_axes_m
        shrunk = replace(z, semi_axes_m=(max(k * a, ca), max(k * b, cb)))
        sa, sb = shrunk.semi_axes_m
        if inside_zone(start_m, replace(shrunk, semi_axes_m=(sa + pad, sb + pad))):
            return None  # the vehicle is in the obstacle's core: no safe way out to plan
        out.append(shrunk)
    return out


def _no_deeper(geometry: FanGeometry, zones: list[Zone], barriers=()) -> np.ndarray:
    """The cells no deeper in any zone than the vehicle is (free space of the zones it is
    in shrunk to just reach it)."""
    start_m = geometry.pixel_to_vehicle(np.array([geometry.origin_px]))[0]
    shrunk = zones_to_leave(zones, start_m, geometry.resolution_m, margin_m=0.0)
    return free_space(geometry, shrunk if shrunk is not None else zones, barriers)


def turned(zones: list[Zone], heading_rad: float, to_heading_rad: float) -> list[Zone]:
    """Zones in the vehicle frame of `heading_rad`, as seen from the same place facing
    `to_heading_rad` (compass angles)."""
    if not zones:
        return []
    turn = to_heading_rad - heading_rad
    centres = world_to_vehicle(vehicle_to_world(np.array([z.center_m for z in zones], float), np.zeros(2),
                                                heading_rad), np.zeros(2), to_heading_rad)
    return [replace(z, center_m=(float(x), float(y)), orientation_rad=z.orientation_rad - turn)
            for z, (x, y) in zip(zones, centres)]


def narrowed(zone: Zone, clearance_m: float) -> Zone:
    """A zone at its least: its core grown by `clearance_m`, never wider than the zone (one
    without a known core stays as it is)."""
    if zone.core_semi_axes_m is None:
        return zone
    a, b = zone.semi_axes_m
    ca, cb = zone.core_semi_axes_m
    return replace(zone, semi_axes_m=(min(a, ca + clearance_m), min(b, cb + clearance_m)))


def plan(geometry: FanGeometry, state: PlannerState, zones: list[Zone], pose: Pose,
         goal_world: np.ndarray, spacing_m: float, smooth: bool = True, approach: bool = False,
         neighbours: int = 8, barriers=(), leave_zones: bool = False, leave_after: int = 5,
         narrow_zones: list[Zone] | None = None) -> Plan:
    """Steps 9-12. Updates `state` (previous waypoints, counters). With `smooth`, the A*
    path is shortened by line of sight before the waypoints are placed on it (beyond the
    paper: its 45-degree steps otherwise put the first waypoints off the true course). With
    `approach`, a blocked or walled-off goal is approached as near as the zones allow. With
    `leave_zones`, a vehicle inside protection zones plans its way out (`zones_to_leave`)
    when it has no previous waypoints to follow (a start at a berth, a restart) or after
    `leave_after` plans in a row inside them, or at once when the previous waypoints lead
    deeper into the zone (`leads_deeper`: as at a berth, waypoints carried to the world with
    a GPS filter's first, still moving, estimate); a brief cut-in keeps the paper's answer,
    the previous waypoints, which were planned clear of the zone. `narrow_zones`: the zones
    at their least (NARROW_PASSAGE), planned with when the goal is out of reach with `zones`."""
    state.plans += 1
    free = free_space(geometry, zones, barriers)
    start = geometry.origin_px
    leaving = False
    state.blocked_in_a_row = state.blocked_in_a_row + 1 if not free[start] else 0
    goal = goal_pixel(geometry, goal_world, pose)
    squeezing = False  # in a narrow passage, inside the full zones of its sides: on through it
    if narrow_zones is not None and state.squeezing and not free[start]:
        narrow = free_space(geometry, narrow_zones, barriers)
        if narrow[start] and narrow[goal]:
            _, narrow_labels = cv2.connectedComponents(narrow, connectivity=8)
            # only while it still leads to the goal: a passage seen to close is left as a
            # zone is (held in it at its narrowed clearance, a vehicle was carried onto the
            # fairway's pile by its estimate's noise)
            if narrow_labels[start] == narrow_labels[goal]:
                free, squeezing = narrow, True
    margin_m = None  # whether to plan the way out of the zones the vehicle is in, and how
    if leave_zones and not free[start]:
        # a start at a berth or after a restart, or long inside: the way out as before; kept
        # waypoints that lead deeper in: a way out that goes no deeper than 5 cm (the plan
        # after it may be in the same case again; at 15 cm, a run over Zenoh came 0.42 m
        # inside a pile's zone, min ID 0.98 m, where three runs at 5 cm kept 1.40-1.90 m)
        if len(state.previous_waypoints) == 0 or state.blocked_in_a_row > leave_after:
            margin_m = 0.15
        elif leads_deeper(state.previous_waypoints, zones, pose):
            margin_m = 0.05
    full_free = free
    if margin_m is not None:
        shrunk = zones_to_leave(zones, geometry.pixel_to_vehicle(np.array([start]))[0], geometry.resolution_m,
                                margin_m)
        if shrunk is not None:
            free = free_space(geometry, shrunk, barriers)
            leaving = bool(free[start])

    reason = ""
    result = None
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
    state.squeezing = reason == NARROW_PASSAGE
    state.goal_reached = (result is not None and result.found and reason == ""
                          and result.expanded <= REACHED_SEARCH_BUDGET)

    if result is None or not result.found:
        state.no_path += 1
        return Plan(False, reason, np.empty((0, 2), np.int32), state.previous_waypoints.copy(), goal, 0.0,
                    result.expanded if result else searched, state.previous_plan_id)

    return _found(geometry, state, free, result, pose, spacing_m, smooth, reason or (LEAVING_ZONE if leaving else ""),
                  goal)


def _found(geometry: FanGeometry, state: PlannerState, free: np.ndarray, result, pose: Pose, spacing_m: float,
           smooth: bool, reason: str, goal: tuple[int, int]) -> Plan:
    """A found A* path made a plan: shortened by line of sight, waypoints every `spacing_m`
    carried to the world (eq. 5-6), kept as the previous waypoints."""
    corners = smooth_path(free, result.path_rc) if smooth else result.path_rc
    path_v = geometry.pixel_to_vehicle(corners)
    path_v[0] = 0.0  # the path starts at the sonar itself, not at its pixel's centre
    waypoints_w = vehicle_to_world(resample_path(path_v, spacing_m), pose.position, pose.heading_rad)
    state.previous_waypoints = waypoints_w
    state.previous_plan_id = state.plans
    seg = np.diff(path_v, axis=0)
    return Plan(True, reason, result.path_rc, waypoints_w, goal, float(np.hypot(seg[:, 0], seg[:, 1]).sum()),
                result.expanded, state.plans)


def stop_plan(geometry: FanGeometry, state: PlannerState, pose: Pose) -> Plan:
    """The plan of GIVING_WAY: no path, the vehicle's position its one waypoint."""
    state.plans += 1
    here = pose.position.reshape(1, 2)
    return Plan(True, GIVING_WAY, np.array([geometry.origin_px], np.int32), here, geometry.origin_px, 0.0, 0,
                state.plans)


def plan_clear_of(geometry: FanGeometry, state: PlannerState, zones: list[Zone], way_zones: list[Zone],
                  pose: Pose, spacing_m: float, sides: list[tuple[np.ndarray, np.ndarray]] = (),
                  neighbours: int = 8, smooth: bool = True,
                  stay_sides: list[tuple[np.ndarray, np.ndarray]] = ()) -> Plan | None:
    """A path out of the way of moving vessels: from the vehicle to the reachable cell
    nearest to it that is clear of `way_zones` (their zones swept over the whole horizon,
    which cover the vehicle) as well as of `zones` (what is planned with: those sweeps cut
    short of the vehicle). `sides`: (a vessel's centre, its velocity), vehicle frame, for
    the vessels the rules have us keep on its port side of its course (head-on, giving way):
    the way out is on that side. `stay_sides`: the same for the other vessels whose way the
    vehicle is in: the way out stays on the side of their course the vehicle is on where one
    in view does (crossing ahead of a vessel to get out of its way put a vehicle held by
    its goal 1 m in front of the overtaken vessel's bow). None when there is no such way (the
    vehicle inside a zone's core, or no clear cell in view); `state` is updated only when there is."""
    free = free_space(geometry, zones)
    start = geometry.origin_px
    path_zones = list(zones)
    if not free[start]:
        # inside a zone (the vessel's own, closing from astern on a vehicle slowing for its
        # goal on the vessel's track): out of the way from there, as out of a zone
        shrunk = zones_to_leave(zones, geometry.pixel_to_vehicle(np.array([start]))[0], geometry.resolution_m)
        if shrunk is None:
            return None
        free, path_zones = free_space(geometry, shrunk), shrunk
        if not free[start]:
            return None
    step = abeam_step(path_zones, list(zones) + list(way_zones), sides, stay_sides, geometry.resolution_m)
    if step is not None:
        state.plans += 1
        waypoints_w = vehicle_to_world(resample_path(step, spacing_m), pose.position, pose.heading_rad)
        state.previous_waypoints, state.previous_plan_id = waypoints_w, state.plans
        path_px = np.clip(geometry.vehicle_to_pixel(step).round(), 0, None).astype(np.int32)
        return Plan(True, CLEARING_WAY, path_px, waypoints_w, tuple(int(v) for v in path_px[-1]),
                    float(np.hypot(*step[-1])), 0, state.plans)
    clear = free_space(geometry, list(zones) + list(way_zones))
    _, labels = cv2.connectedComponents(free, connectivity=8)
    candidates = (clear > 0) & (labels == labels[start])
    if sides or stay_sides:
        rc = np.indices(free.shape).reshape(2, -1).T
        pts = geometry.pixel_to_vehicle(rc).reshape(free.shape + (2,))
        for centre, velocity in sides:
            candidates &= _port_of(pts, centre, velocity) > 0
        same = candidates.copy()
        for centre, velocity in stay_sides:
            same &= (_port_of(pts, centre, velocity) > 0) == (_port_of(np.zeros(2), centre, velocity) > 0)
        if same.any():
            candidates = same
    rows, cols = np.nonzero(candidates)
    if len(rows) == 0:
        return None
    i = int(np.argmin((rows - start[0]) ** 2 + (cols - start[1]) ** 2))
    target = (int(rows[i]), int(cols[i]))
    result = astar(free, start, target, neighbours)
    if not result.found or len(result.path_rc) < 2:
        return None
    state.plans += 1
    return _found(geometry, state, free, result, pose, spacing_m, smooth, CLEARING_WAY, target)


COURSE_SIGMA_RAD = 0.1  # how well a vessel's course is known, for which side of it the vehicle is on


def abeam_step(path_zones: list[Zone], clear_of: list[Zone], sides, stay_sides, resolution_m: float,
               longest_m: float = 4.0, margin_m: float = 0.2, on_course_m: float = 0.5) -> np.ndarray | None:
    """A straight step off the course of a vessel coming on (the vehicle ahead of it), square
    to it and away from it, never across it: for `sides` (the rules' vessels) only where the
    vehicle is already on the side the rules ask for, its port side; for `stay_sides` on the
    side it is on ((centre, velocity), vehicle frame). As (N, 2) vehicle-frame points from
    the vehicle to the nearest place `margin_m` clear of every zone in `clear_of`, no further
    than `longest_m`, the way there outside every zone of `path_zones`; None when there is
    none, and the search in view chooses.

    The sonar sees ±60° of the bow, and a vessel coming on from astern or from ahead leaves
    room off its course only abeam: the nearest clear cell in view lay ahead of its bow
    (three runs of the Monte Carlo study came within 0.1 m of an overtaking vessel, one was
    run down). What lies abeam is known from the zones kept of what was seen. Within
    `on_course_m` of a vessel's course there is no side to keep (it flipped from plan to
    plan with the estimates' noise, and the vehicle weaved towards the vessel), nor within
    COURSE_SIGMA_RAD of it seen from the vessel (a vessel met head-on 14 m off, its course
    estimated 4° off, seemed to pass 1.1 m to one side of the vehicle and passed on the other:
    the step took the vehicle across its bow)."""
    pad = margin_m + 0.5 * resolution_m
    grown = [replace(z, semi_axes_m=(z.semi_axes_m[0] + pad, z.semi_axes_m[1] + pad)) for z in clear_of]
    best = None
    for rule_side, vessels in ((True, sides), (False, stay_sides)):
        for centre, velocity in vessels:
            centre, velocity = np.asarray(centre, float), np.asarray(velocity, float)
            speed = float(np.hypot(*velocity))
            along = float(-centre @ velocity) / speed if speed >= 1e-6 else 0.0  # how far ahead of it
            if along <= 0.0:
                continue  # not coming on: the vehicle is not ahead of it
            offset = float(_port_of(np.zeros(2), centre, velocity)) / speed  # > 0: on its port side
            if abs(offset) < on_course_m + COURSE_SIGMA_RAD * along or (rule_side and offset < 0):
                # on its course, either side will do; or on the side the rules would have
                # us leave, a step to the other crosses its bow: the search in view chooses
                continue
            port = np.sign(offset) * np.array([-velocity[1], velocity[0]]) / speed  # away from its course
            for s in np.arange(resolution_m, longest_m + 1e-9, resolution_m):
                end = port * s
                if all(_zone_depth(end[None], z)[0] > 1.0 for z in grown):
                    break
            else:
                continue
            line = port[None] * np.linspace(0.0, s, max(2, int(s / resolution_m) + 1))[:, None]
            if all((_zone_depth(line[1:], z) > 1.0).all() for z in path_zones) and (best is None or s < best[0]):
                best = (s, line[[0, -1]])
    return None if best is None else best[1]


def _port_of(pts: np.ndarray, centre, velocity) -> np.ndarray:
    """Positive where a point lies on the port side of a vessel's course (left of its velocity)."""
    off = pts - np.asarray(centre, float)
    return velocity[0] * off[..., 1] - velocity[1] * off[..., 0]


@dataclass
class RememberedZone:
    center_w: np.ndarray  # world frame
    semi_axes_m: tuple[float, float]
    orientation_w_rad: float  # major axis from north, clockwise
    seen_s: float
    core_semi_axes_m: tuple[float, float] | None = None  # see Zone (not kept across a restart)


class ObstacleMemory:
    """Protection zones kept in the world frame once they leave the sonar's sector.

    The paper draws its obstacles into the sonar view from their known world positions,
    so a zone stays in the plan after the vehicle has turned away from it. Obstacles that
    come from the sonar image vanish as soon as they leave the 120 degree sector — usually
    while the vehicle is rounding them — and the next plan would cut straight through.
    Where the sonar looks, its current frame is the truth; outside its view, zones seen
    within the last `keep_s` seconds are kept."""

    def __init__(self, geometry: FanGeometry, keep_s: float, view_margin_m: float = 0.5):
        self.geometry = geometry
        self.keep_s = keep_s
        self.view_margin_m = view_margin_m
        self.zones: list[RememberedZone] = []

    def in_view(self, center_v: np.ndarray) -> bool:
        """Whether the sonar's current frame covers a vehicle-frame point (with the margin)."""
        g = self.geometry
        rng = math.hypot(center_v[0], center_v[1])
        return rng <= g.max_range_m - self.view_margin_m and abs(math.atan2(center_v[0], center_v[1])) \
            <= g.half_angle_rad - self.view_margin_m / max(rng, 1.0)

    def update(self, detected: list[Zone], pose: Pose, now: float) -> list[Zone]:
        """Merge one frame's zones (vehicle frame of `pose`); returns every zone to plan with,
        in that same frame."""
        if self.keep_s <= 0:
            return list(detected)
        kept = []
        for z in self.zones:
            cv = world_to_vehicle(z.center_w, pose.position, pose.heading_rad)
            if now - z.seen_s <= self.keep_s and not self.in_view(cv):
                kept.append(z)
        for d in detected:
            kept.append(RememberedZone(vehicle_to_world(np.asarray(d.center_m), pose.position, pose.heading_rad),
                                       d.semi_axes_m, d.orientation_rad + pose.heading_rad, now, d.core_semi_axes_m))
        self.zones = kept
        out = list(detected)
        for z in kept[:len(kept) - len(detected)]:
            cv = world_to_vehicle(z.center_w, pose.position, pose.heading_rad)
            out.append(Zone((float(cv[0]), float(cv[1])), z.semi_axes_m, z.orientation_w_rad - pose.heading_rad,
                            z.core_semi_axes_m))
        return out


def state_record(state: PlannerState, memory: ObstacleMemory) -> dict:
    """What a restarted planner needs to carry on, as plain types: the zones it remembers
    (a vehicle rounding an obstacle has it outside the sonar's sector, so a planner that
    forgot it would plan straight through) and the waypoints it falls back to."""
    return {"plans": state.plans, "no_path": state.no_path, "previous_plan_id": state.previous_plan_id,
            "previous_waypoints": np.asarray(state.previous_waypoints, float).reshape(-1, 2).tolist(),
            "zones": [[float(z.center_w[0]), float(z.center_w[1]), float(z.semi_axes_m[0]), float(z.semi_axes_m[1]),
                       float(z.orientation_w_rad), float(z.seen_s)] for z in memory.zones]}


def restore_record(record: dict, state: PlannerState, memory: ObstacleMemory) -> None:
    """The inverse of state_record; raises ValueError (naming the field) on a bad record
    and leaves `state` and `memory` untouched then."""
    try:
        waypoints = np.asarray(record["previous_waypoints"], dtype=float).reshape(-1, 2)
        zones = [RememberedZone(np.array(z[:2], float), (float(z[2]), float(z[3])), float(z[4]), float(z[5]))
                 for z in record["zones"]]
        counters = {k: int(record[k]) for k in ("plans", "no_path", "previous_plan_id")}
    except KeyError as exc:
        raise ValueError(f"missing field {exc.args[0]!r}") from None
    except (TypeError, ValueError, IndexError) as exc:
        raise ValueError(f"malformed field: {exc}") from None
    if not all(np.isfinite(z.center_w).all() and min(z.semi_axes_m) > 0 for z in zones) \
            or not np.isfinite(waypoints).all():
        raise ValueError("non-finite or empty zone or waypoint")
    state.previous_waypoints = waypoints
    state.plans, state.no_path, state.previous_plan_id = (counters["plans"], counters["no_path"],
                                                          counters["previous_plan_id"])
    memory.zones = zones


# --- moving obstacles and commitment (beyond the paper) --------------------------------------


GOAL_OUT_OF_REACH = (GOAL_BLOCKED, UNREACHABLE, APPROACH_BLOCKED, APPROACH_UNREACHABLE)


SQUEEZE_SPENT = 3  # see Reachability.squeeze_spent


@dataclass
class Reachability:
    """Whether the goal is out of reach: every plan for `after_s` found it blocked or walled
    off while the goal itself was in the sonar's view (the evidence is about the goal, not
    about the edge of the view it is projected onto when farther away), and the vehicle,
    approaching as near as is safe, has come no nearer for half that time (so it holds near
    the goal, not where the wall was first seen). Plans that reach the goal clear the
    verdict; plans made with the goal out of view leave it as it is."""

    since_s: float | None = None
    unreachable: bool = False
    reached_in_a_row: int = 0
    clear_after: int = 3  # plans reaching the goal in a row that clear the verdict (one is a missed echo)
    nearest_m: float = math.inf
    nearer_at_s: float = -math.inf
    progress_m: float = 0.5  # coming this much nearer is progress
    blocked_from_s: float | None = None  # since when every plan has started inside a zone
    # the zones have kept the goal out of reach for `squeeze_after_s` of `update`, and the
    # vehicle, as near as is safe, has come no nearer for as long: narrow passages may be
    # tried, for the rest of the mission (latched: a passage found is no reason to stop
    # looking for one). Tried while still approaching, a ring seen from 15 m had gaps its
    # unseen piles left, and the vehicle went round it, its goal out of view, to the time limit
    squeeze: bool = False
    # squeezing, the vehicle has come no nearer for `SQUEEZE_SPENT` x squeeze_after_s: the
    # passages were not ways to the goal (a ring's gaps that its unseen piles left open and
    # that closed as they were seen, round and round the ring to the time limit), and narrow
    # passages are not tried again this mission
    squeeze_spent: bool = False
    evidence: str = ""  # the latest reason a plan found the goal out of reach (for the log)

    def _evidence_s(self, now: float) -> float:
        """How long the goal has been judged out of reach, less the time spent inside zones."""
        inside = now - self.blocked_from_s if self.blocked_from_s is not None else 0.0
        return now - self.since_s - inside

    def update(self, reason: str, goal_in_view: bool, now: float, after_s: float, distance_m: float = 0.0,
               squeeze_after_s: float = math.inf) -> bool:
        """Returns whether the verdict changed. `distance_m`: from the vehicle to the goal."""
        if distance_m < self.nearest_m - self.progress_m or now < self.nearer_at_s:
            self.nearest_m, self.nearer_at_s = distance_m, now
        if after_s <= 0:
            return False
        # Inside a zone nothing is learnt of the goal, and that time does not count as evidence:
        # it had let one old "walled off" ripen over half a minute of such plans into a verdict,
        # and a boat held 17 m short of a goal it could reach (harbour-shallow over Zenoh).
        if reason == START_BLOCKED and not self.unreachable:
            if self.blocked_from_s is None:
                self.blocked_from_s = now
        elif self.blocked_from_s is not None:
            if self.since_s is not None:
                self.since_s += now - self.blocked_from_s
            self.blocked_from_s = None
        if goal_in_view and reason != START_BLOCKED:  # otherwise no evidence either way
            if reason not in GOAL_OUT_OF_REACH:
                self.reached_in_a_row += 1
                if self.reached_in_a_row >= self.clear_after:
                    self.since_s = None
            else:
                self.reached_in_a_row = 0
                self.evidence = reason
                if self.since_s is None or now < self.since_s:
                    self.since_s = now
        evidence_s = self._evidence_s(now) if self.since_s is not None else -math.inf
        held_s = now - self.nearer_at_s  # since the vehicle last came nearer
        if self.squeeze and held_s >= SQUEEZE_SPENT * squeeze_after_s:
            self.squeeze, self.squeeze_spent = False, True
        self.squeeze |= not self.squeeze_spent and evidence_s >= squeeze_after_s and held_s >= squeeze_after_s
        # once given, the verdict stands until plans reach the goal again: coming half a metre
        # nearer (the GPS's noise, holding) is no evidence (it undid a ring's verdict at once)
        verdict = evidence_s >= after_s and (held_s >= after_s / 2 or self.unreachable)
        changed, self.unreachable = verdict != self.unreachable, verdict
        return changed


def goal_reason(geometry: FanGeometry, zones: list[Zone], pose: Pose, goal_world: np.ndarray,
                narrow_zones: list[Zone] | None = None) -> str:
    """Whether the goal could be planned to now, without planning: "" (it could),
    START_BLOCKED, GOAL_BLOCKED or UNREACHABLE. A vehicle holding while its goal is out of
    reach plans to the hold point; this keeps judging the goal itself (a millisecond). With
    `narrow_zones`, a goal out of reach with `zones`, or a vehicle inside them, is judged
    again with them (see `plan`)."""
    reason = _goal_reason(geometry, zones, pose, goal_world)
    if reason in (GOAL_BLOCKED, UNREACHABLE, START_BLOCKED) and narrow_zones is not None:
        narrow = _goal_reason(geometry, narrow_zones, pose, goal_world)
        # inside the full zones, what the narrowed ones say is the evidence (a vehicle that
        # squeezed up to a ring of piles learnt nothing of its goal, and held to the time limit)
        if narrow == "" or reason == START_BLOCKED:
            return narrow
    return reason


def _goal_reason(geometry: FanGeometry, zones: list[Zone], pose: Pose, goal_world: np.ndarray) -> str:
    free = free_space(geometry, zones)
    start = geometry.origin_px
    if not free[start]:
        return START_BLOCKED
    goal = goal_pixel(geometry, goal_world, pose)
    if not free[goal]:
        return GOAL_BLOCKED
    _, labels = cv2.connectedComponents(free, connectivity=8)
    return "" if labels[start] == labels[goal] else UNREACHABLE


_OUTLINE = np.linspace(0.0, 2 * math.pi, 72, endpoint=False)
_OUTLINE_COS, _OUTLINE_SIN = np.cos(_OUTLINE), np.sin(_OUTLINE)


def clearance(zones: list[Zone], point_m=(0.0, 0.0)) -> float:
    """Distance from `point_m` (vehicle frame; the vehicle by default) to the nearest zone's
    core, i.e. the inoffensive distance the zones foresee (0 inside one; inf with none known).
    An ellipse's distance is taken on 72 points of its outline: within a few centimetres.
    (All zones at once: the arithmetic of `inside_zone` and of each outline, vectorised.)"""
    cores = [z for z in zones if z.core_semi_axes_m is not None]
    if not cores:
        return math.inf
    p = np.asarray(point_m, float)
    c = np.array([z.center_m for z in cores], float)  # (Z, 2)
    ab = np.array([z.core_semi_axes_m for z in cores], float)
    theta = np.array([z.orientation_rad for z in cores], float)
    u = np.stack([np.sin(theta), np.cos(theta)], axis=1)  # the major axis
    v = np.stack([u[:, 1], -u[:, 0]], axis=1)
    d = p - c
    along = d[:, 0] * u[:, 0] + d[:, 1] * u[:, 1]
    across = d[:, 0] * u[:, 1] - d[:, 1] * u[:, 0]
    if np.any((along / ab[:, 0]) ** 2 + (across / ab[:, 1]) ** 2 <= 1.0):
        return 0.0
    outline = (c[:, None, :] + (ab[:, 0, None] * _OUTLINE_COS[None, :])[..., None] * u[:, None, :]
               + (ab[:, 1, None] * _OUTLINE_SIN[None, :])[..., None] * v[:, None, :])
    off = outline - p
    return float(np.min(np.hypot(off[..., 0], off[..., 1])))


def inside_zone(point: np.ndarray, zone: Zone) -> bool:
    d = np.asarray(point, float) - np.asarray(zone.center_m)
    u = np.array([math.sin(zone.orientation_rad), math.cos(zone.orientation_rad)])  # the major axis
    along, across = float(d @ u), float(d[0] * u[1] - d[1] * u[0])
    a, b = zone.semi_axes_m
    return (along / a) ** 2 + (across / b) ** 2 <= 1.0


def swept_zones(zone: Zone, velocity_v: np.ndarray, horizon_s: float) -> list[Zone]:
    """The protection zone of a moving obstacle over the next `horizon_s`: its circle at
    every half-radius along the way from where it is to where it will be (vehicle frame;
    an ellipse's larger semi-axis stands for its circle). Their union is the stadium the
    circle sweeps, less scallops of 3 % of the radius between neighbours."""
    radius = max(zone.semi_axes_m)
    travel = np.asarray(velocity_v, float) * horizon_s
    n = min(int(math.ceil(float(np.hypot(*travel)) / (radius / 2))), 60)
    c = np.asarray(zone.center_m, float)
    core = max(zone.core_semi_axes_m) if zone.core_semi_axes_m else None
    return [zone] + [Zone(tuple(c + travel * k / n), (radius, radius),
                          core_semi_axes_m=(core, core) if core else None) for k in range(1, n + 1)]


def swept_zones_clear_of(zone: Zone, velocity_v: np.ndarray, horizon_s: float,
                         point: np.ndarray = np.zeros(2), margin_m: float = 0.1) -> list[Zone]:
    """`swept_zones` over the longest of horizon, horizon/2, /4, /8 that leaves `point` (the
    vehicle) outside by `margin_m`: zones swept over the vehicle would leave no path to start
    from. (The margin covers the start cell: the view blocks every cell whose centre is within
    half a cell of a zone, and the vehicle is anywhere in its cell.)"""
    for k in range(4):
        zs = swept_zones(zone, velocity_v, horizon_s / 2 ** k)
        if not any(inside_zone(point, replace(z, semi_axes_m=(z.semi_axes_m[0] + margin_m,
                                                              z.semi_axes_m[1] + margin_m))) for z in zs):
            return zs
    return [zone]


def passing_side(path_v: np.ndarray, centre: np.ndarray, near_m: float) -> int:
    """Which side of a path (vehicle frame, metres) a point lies on where the path passes
    it: +1 to starboard, -1 to port, 0 when the path does not pass within `near_m` of it
    (or only at its ends, which neither passes nor rounds it)."""
    if len(path_v) < 2:
        return 0
    c = np.asarray(centre, float)
    a, b = path_v[:-1], path_v[1:]
    seg = b - a
    length2 = np.maximum((seg ** 2).sum(axis=1), 1e-12)
    t = np.clip(((c - a) * seg).sum(axis=1) / length2, 0.0, 1.0)
    closest = a + seg * t[:, None]
    dist = np.hypot(*(c - closest).T)
    i = int(np.argmin(dist))
    if dist[i] > near_m or (i == len(seg) - 1 and t[i] >= 1.0) or (i == 0 and t[i] <= 0.0):
        return 0
    cross = seg[i, 0] * (c[1] - closest[i, 1]) - seg[i, 1] * (c[0] - closest[i, 0])
    return 1 if cross < 0 else -1


def side_barrier(zone: Zone, keep_side: int, length_m: float = 60.0):
    """A segment from the zone's centre, square to the line of sight, out through the side
    of it that a path keeping the obstacle on `keep_side` must not use."""
    c = np.asarray(zone.center_m, float)
    t = c / max(float(np.hypot(*c)), 1e-6)
    starboard = np.array([t[1], -t[0]])
    # obstacle to starboard of the path (+1): the path goes by its port side; block starboard
    d = starboard if keep_side > 0 else -starboard
    return (tuple(c), tuple(c + d * length_m))


def path_points_m(geometry: FanGeometry, plan_: Plan) -> np.ndarray:
    return geometry.pixel_to_vehicle(plan_.path_px) if len(plan_.path_px) else np.empty((0, 2))


def passing_sides(geometry: FanGeometry, plan_: Plan, zones: list[Zone], ids: list[int | None],
                  near_m: float) -> dict[int, int]:
    """Track id -> the side (`passing_side`) a found plan passes each tracked zone on."""
    pts = path_points_m(geometry, plan_)
    tracked = [(zone, tid) for zone, tid in zip(zones, ids) if tid is not None]
    if not tracked:
        return {}
    sides = passing_sides_of(pts, np.array([z.center_m for z, _ in tracked], float),
                             np.array([max(z.semi_axes_m) + near_m for z, _ in tracked], float))
    return {tid: int(side) for (_, tid), side in zip(tracked, sides)}


def passing_sides_of(path_v: np.ndarray, centres: np.ndarray, near_m: np.ndarray) -> np.ndarray:
    """`passing_side` of each of several points (with its own `near_m`) at once: the same
    arithmetic, compiled (as numpy's, it was a third of a millisecond of each plan)."""
    if len(path_v) < 2:
        return np.zeros(len(centres), int)
    return _passing_sides(np.ascontiguousarray(path_v, float), np.ascontiguousarray(centres, float),
                          np.ascontiguousarray(near_m, float))


@njit(cache=True)
def _passing_sides(path_v, centres, near_m):
    n_seg = path_v.shape[0] - 1
    out = np.zeros(centres.shape[0], np.int64)
    for p in range(centres.shape[0]):
        cx, cy = centres[p, 0], centres[p, 1]
        best, i, ti, ox, oy = np.inf, -1, 0.0, 0.0, 0.0
        for s in range(n_seg):
            ax, ay = path_v[s, 0], path_v[s, 1]
            sx, sy = path_v[s + 1, 0] - ax, path_v[s + 1, 1] - ay
            t = min(max(((cx - ax) * sx + (cy - ay) * sy) / max(sx * sx + sy * sy, 1e-12), 0.0), 1.0)
            dx, dy = cx - (ax + sx * t), cy - (ay + sy * t)
            d = np.hypot(dx, dy)
            if d < best:  # the first of equals, as argmin
                best, i, ti, ox, oy = d, s, t, dx, dy
        if best > near_m[p] or (i == n_seg - 1 and ti >= 1.0) or (i == 0 and ti <= 0.0):
            continue
        sx, sy = path_v[i + 1, 0] - path_v[i, 0], path_v[i + 1, 1] - path_v[i, 1]
        out[p] = 1 if sx * oy - sy * ox < 0 else -1
    return out


def plan_with_commitment(geometry: FanGeometry, state: PlannerState, zones: list[Zone], ids: list[int | None],
                         commitments: dict[int, int], pose: Pose, goal_world: np.ndarray, spacing_m: float,
                         hysteresis: float, near_m: float = 1.0, barriers=(), **options) -> tuple[Plan, str]:
    """`plan`, then hold to the side each tracked obstacle was being passed on: a plan that
    would pass one on the other side is re-made with that side barred, and taken unless it
    is more than `hysteresis` (a fraction) longer or not found. `commitments` (track id ->
    side) is updated from the plan taken. Returns the plan and what happened: "" (no
    conflict), "kept" (the side held) or "switched" (held no longer: the old side got too
    long or closed). With `hysteresis` 0 this is `plan` itself. `barriers` (the rules of the
    road's, see colregs.rule_barrier) bar every plan made here."""
    if hysteresis <= 0:
        return plan(geometry, state, zones, pose, goal_world, spacing_m, barriers=barriers, **options), ""
    trial = dataclasses.replace(state)
    result = plan(geometry, trial, zones, pose, goal_world, spacing_m, barriers=barriers, **options)
    chosen, outcome = trial, ""
    sides = passing_sides(geometry, result, zones, ids, near_m) if result.found else {}
    conflicts = [(zone, commitments[tid]) for zone, tid in zip(zones, ids)
                 if tid in commitments and sides.get(tid) and sides[tid] != commitments[tid]]
    if conflicts:
        held = dataclasses.replace(state)
        held_barriers = [*barriers, *(side_barrier(z, keep) for z, keep in conflicts)]
        held_plan = plan(geometry, held, zones, pose, goal_world, spacing_m, barriers=held_barriers, **options)
        if held_plan.found and held_plan.reason == result.reason \
                and held_plan.path_length_m <= (1.0 + hysteresis) * result.path_length_m:
            result, chosen, outcome = held_plan, held, "kept"
            sides = passing_sides(geometry, result, zones, ids, near_m)
        else:
            outcome = "switched"
    state.__dict__.update(chosen.__dict__)
    if result.found:
        for tid in list(commitments):
            if tid not in sides:
                del commitments[tid]  # out of the view or gone: nothing to hold to
        commitments.update({tid: side for tid, side in sides.items() if side})
    return result, outcome
