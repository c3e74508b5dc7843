"""Protection zones in the vehicle frame of a ping: their shapes, what is inside them, how
far the vehicle is from them, and how they move, narrow and let a vehicle out."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..shared.geometry import vehicle_to_world, world_to_vehicle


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
    sigma_m: float = 0.0  # the estimate's 1-sigma position uncertainty per axis (0: not estimated)

    @property
    def position(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


def zone_depth(points: np.ndarray, zone: Zone) -> np.ndarray:
    """Of points (N x 2, vehicle frame): how far out in `zone` each is, as a fraction of its
    semi-axes (1 on its edge, 0 at its centre)."""
    d = np.asarray(points, float) - np.asarray(zone.center_m, float)
    u = np.array([math.sin(zone.orientation_rad), math.cos(zone.orientation_rad)])
    along, across = d @ u, d[:, 0] * u[1] - d[:, 1] * u[0]
    return np.hypot(along / zone.semi_axes_m[0], across / zone.semi_axes_m[1])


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
