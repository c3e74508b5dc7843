"""Evaluation from the ground truth: the inoffensive distance of eq. (12) and collisions.
Only the launcher, the monitor and studies use this; no control service sees the truth."""

from __future__ import annotations

import math

from . import walls
from ..planner import colregs


def inoffensive_distance(vehicle_xy, vehicle_radius_m: float, obstacle_xy, obstacle_radius_m: float) -> float:
    """Clearance between the vehicle's disc and an obstacle's: the exact quantity that
    eq. (12) approximates (x - r_obs - r_ASV, x the centre distance). Negative: overlap."""
    x = math.hypot(vehicle_xy[0] - obstacle_xy[0], vehicle_xy[1] - obstacle_xy[1])
    return x - obstacle_radius_m - vehicle_radius_m


def inoffensive_distance_eq12(r_pro_m: float, spacing_m: float, r_obs_m: float, r_asv_m: float,
                              x_m: float | None = None) -> float:
    """Eq. (12) as printed, with theta from eq. (10), theta = C / (2 r_pro): the clearance
    predicted when the centre of the vehicle cuts inside the protection circle along a
    chord between waypoints C apart (x <= r_pro), or the plain clearance at distance x."""
    theta = spacing_m / (2.0 * r_pro_m)
    if x_m is None or x_m <= r_pro_m:
        return r_pro_m * math.cos(theta) - r_obs_m - r_asv_m
    return x_m - r_obs_m - r_asv_m


class WallClearance:
    """The vehicle's clearance to the walls of a Truth message (negative: it is in one).
    A run's walls do not change, so they are compiled on the first message that has them."""

    def __init__(self):
        self._key: tuple = ()
        self._set = walls.WallSet(())

    def __call__(self, truth) -> float:
        if not truth.walls:
            return math.inf
        key = tuple(len(w.points_m) for w in truth.walls)
        if key != self._key:
            self._key, self._set = key, walls.WallSet([walls.of_message(w) for w in truth.walls])
        return self._set.clearance((truth.x_m, truth.y_m)) - truth.vehicle_radius_m


def collided(distance_m: float) -> bool:
    return distance_m < 0.0


class EncounterLog:
    """Each moving obstacle's encounter with the vehicle, from the truth: the rules'
    situation when it first arose (colregs.classify on the true motions), when it first came
    into the sonar's sector and range and how near it was then, the closest point of
    approach reached, when, and the side of the vehicle the other passed on there. Standing on
    (a vessel crossing from our port, rule 17), also how far the vehicle turned to port of
    its course while that vessel was near on its port side (rule 17(c): not at all)."""

    NEAR_M = 15.0  # a stand-on vehicle's turns count while the vessel is this near

    def __init__(self, vehicle_radius_m: float, view_half_angle_rad: float = math.radians(60.0),
                 view_range_m: float = 30.0):
        self.vehicle_radius_m = vehicle_radius_m
        self.view_half_angle_rad = view_half_angle_rad
        self.view_range_m = view_range_m
        self.rows: dict[int, dict] = {}

    def update(self, t: float, x: float, y: float, heading_rad: float, surge_m_s: float, obstacles) -> None:
        own_v = (surge_m_s * math.sin(heading_rad), surge_m_s * math.cos(heading_rad))
        for i, o in enumerate(obstacles):
            if not (o.vx_m_s or o.vy_m_s):
                continue
            row = self.rows.setdefault(i, {"obstacle": i, "situation": "", "situation_at_s": None,
                                           "first_in_view_s": None, "id_first_in_view_m": None, "cpa_m": math.inf})
            if not row["situation"]:
                e = colregs.classify((x, y), heading_rad, own_v, (o.x_m, o.y_m), (o.vx_m_s, o.vy_m_s))
                if e.situation:
                    row["situation"], row["situation_at_s"] = e.situation, round(t, 2)
                    if e.situation == colregs.STAND_ON:
                        row.update(course_deg=math.degrees(heading_rad), turned_to_port_deg=0.0)
            d = math.hypot(o.x_m - x, o.y_m - y)
            bearing = math.atan2(o.x_m - x, o.y_m - y) - heading_rad
            bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
            if "course_deg" in row and bearing < 0 and d < self.NEAR_M:
                to_port = (row["course_deg"] - math.degrees(heading_rad) + 180.0) % 360.0 - 180.0
                row["turned_to_port_deg"] = max(row["turned_to_port_deg"], to_port)
            if row["first_in_view_s"] is None and d <= self.view_range_m and abs(bearing) <= self.view_half_angle_rad:
                row.update(first_in_view_s=round(t, 2), id_first_in_view_m=d - o.radius_m - self.vehicle_radius_m)
            if d < row["cpa_m"]:
                row.update(cpa_m=d, cpa_time_s=round(t, 2), cpa_id_m=d - o.radius_m - self.vehicle_radius_m,
                           passed_on="starboard" if bearing > 0 else "port",
                           cpa_bearing_deg=round(math.degrees(bearing), 1))

    def summary(self) -> list[dict]:
        return [{k: (round(v, 3) if isinstance(v, float) else v) for k, v in row.items() if k != "course_deg"}
                for _, row in sorted(self.rows.items()) if math.isfinite(row["cpa_m"])]
