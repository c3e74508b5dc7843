"""Evaluation from the ground truth: the inoffensive distance of eq. (12) and collisions.
Only the launcher, the monitor and studies use this; no control service sees the truth."""

from __future__ import annotations

import math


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


def collided(distance_m: float) -> bool:
    return distance_m < 0.0
