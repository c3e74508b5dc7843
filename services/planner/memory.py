"""What the planner remembers: zones out of the sonar's sector, and the record of its state
that a restarted planner takes back."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..shared.fan import FanGeometry
from ..shared.geometry import vehicle_to_world, world_to_vehicle
from .search import PlannerState
from .zones import Pose, Zone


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


def restore_record(record: dict, state: PlannerState) -> tuple[PlannerState, list[RememberedZone]]:
    """The inverse of state_record: `state` with the record's waypoints and counters, and
    the remembered zones; raises ValueError (naming the field) on a bad record."""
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
    return replace(state, previous_waypoints=waypoints, **counters), zones
