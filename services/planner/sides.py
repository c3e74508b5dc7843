"""Which side a path passes each tracked obstacle on, and holding to it from plan to plan
(beyond the paper: a plan that flips sides weaves the vehicle towards the obstacle)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..shared.fan import FanGeometry
from .search import Plan, PlannerState, path_points_m, plan
from .zones import Pose, Zone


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
                         hysteresis: float, near_m: float = 1.0, barriers=(),
                         **options) -> tuple[Plan, dict[int, int], str]:
    """`plan`, then hold to the side each tracked obstacle was being passed on: a plan that
    would pass one on the other side is re-made with that side barred, and taken unless it
    is more than `hysteresis` (a fraction) longer or not found. `commitments`: track id ->
    the side the last plan passed it on. Returns the plan, the commitments after it, and what
    happened: "" (no conflict), "kept" (the side held) or "switched" (held no longer: the old
    side got too long or closed). With `hysteresis` 0 this is `plan` itself. `barriers` (the
    rules of the road's, see colregs.rule_barriers) bar every plan made here."""
    if hysteresis <= 0:
        return plan(geometry, state, zones, pose, goal_world, spacing_m, barriers=barriers, **options), \
            commitments, ""
    result = plan(geometry, state, zones, pose, goal_world, spacing_m, barriers=barriers, **options)
    outcome = ""
    sides = passing_sides(geometry, result, zones, ids, near_m) if result.found else {}
    conflicts = [(zone, commitments[tid]) for zone, tid in zip(zones, ids)
                 if tid in commitments and sides.get(tid) and sides[tid] != commitments[tid]]
    if conflicts:
        held_barriers = [*barriers, *(side_barrier(z, keep) for z, keep in conflicts)]
        held_plan = plan(geometry, state, zones, pose, goal_world, spacing_m, barriers=held_barriers, **options)
        if held_plan.found and held_plan.reason == result.reason \
                and held_plan.path_length_m <= (1.0 + hysteresis) * result.path_length_m:
            result, outcome = held_plan, "kept"
            sides = passing_sides(geometry, result, zones, ids, near_m)
        else:
            outcome = "switched"
    if not result.found:
        return result, commitments, outcome
    # out of the view or gone: nothing to hold to
    held = {tid: side for tid, side in commitments.items() if tid in sides}
    held.update({tid: side for tid, side in sides.items() if side})
    return result, held, outcome
