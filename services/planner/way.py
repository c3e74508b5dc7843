"""Getting out of a moving vessel's way (beyond the paper): a step abeam, off its course,
or the nearest cell in view clear of where it will sail."""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from ...schemas.messages import CLEARING_WAY
from ..shared.fan import FanGeometry
from ..shared.geometry import vehicle_to_world
from .astar import astar
from .search import Plan, PlannerState, found_plan, free_space, resample_path
from .zones import Pose, Zone, zone_depth, zones_to_leave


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
    vehicle inside a zone's core, or no clear cell in view); the plan's `state` is the next."""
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
        waypoints_w = vehicle_to_world(resample_path(step, spacing_m), pose.position, pose.heading_rad)
        state = replace(state, plans=state.plans + 1, previous_waypoints=waypoints_w,
                        previous_plan_id=state.plans + 1)
        path_px = np.clip(geometry.vehicle_to_pixel(step).round(), 0, None).astype(np.int32)
        return Plan(True, CLEARING_WAY, path_px, waypoints_w, tuple(int(v) for v in path_px[-1]),
                    float(np.hypot(*step[-1])), 0, state.plans, state)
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
    return found_plan(geometry, replace(state, plans=state.plans + 1), free, result, pose, spacing_m, smooth, CLEARING_WAY, target)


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
            left = np.array([-velocity[1], velocity[0]]) / speed  # square to its course, to its port
            on_course = abs(offset) < on_course_m + COURSE_SIGMA_RAD * along
            if rule_side and (on_course or offset < 0):
                # on its course, either side will do; or on the side the rules would have
                # us leave, a step to the other crosses its bow: the search in view chooses
                continue
            if abs(offset) < on_course_m:
                # no side to keep: to our starboard, the same side from ping to ping (the search in
                # view, ahead of a vessel coming up from astern, led along its course: run down)
                port = left if left[0] > 0 else -left
            else:
                port = np.sign(offset) * left  # away from its course
            for s in np.arange(resolution_m, longest_m + 1e-9, resolution_m):
                end = port * s
                if all(zone_depth(end[None], z)[0] > 1.0 for z in grown):
                    break
            else:
                continue
            line = port[None] * np.linspace(0.0, s, max(2, int(s / resolution_m) + 1))[:, None]
            if all((zone_depth(line[1:], z) > 1.0).all() for z in path_zones) and (best is None or s < best[0]):
                best = (s, line[[0, -1]])
    return None if best is None else best[1]


def _port_of(pts: np.ndarray, centre, velocity) -> np.ndarray:
    """Positive where a point lies on the port side of a vessel's course (left of its velocity)."""
    off = pts - np.asarray(centre, float)
    return velocity[0] * off[..., 1] - velocity[1] * off[..., 0]
