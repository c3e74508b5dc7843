"""Frames and angles: the paper's equations (2)-(6) in the compass convention.

The paper measures psi counter-clockwise from the world Y axis; instruments (AHRS, NMEA
HDT) and this code use compass headings, clockwise from +Y. With psi = -heading the
paper's matrices read:

    R(psi)   = [[cos psi, -sin psi], [sin psi, cos psi]]    (eq. 6, vehicle -> world)
    R(psi)^T = [[cos psi,  sin psi], [-sin psi, cos psi]]   (eq. 4, world -> vehicle)

with the vehicle frame x to starboard, y forward. Eq. (2), psi = psi_b - psi_r in the
paper's angles, is bearing - heading in compass angles: positive when the waypoint lies
to starboard, which eq. (13)-(14) turn into a starboard turn (HeadRef > 0).
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi


def wrap_angle(a: float) -> float:
    """Wrap to [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def rotation_paper(psi: float) -> np.ndarray:
    """R of eq. (6), psi counter-clockwise (the paper's convention)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


def vehicle_to_world_matrix(heading: float) -> np.ndarray:
    """R of eq. (6) for a compass heading."""
    return rotation_paper(-heading)


def world_to_vehicle(points_world: np.ndarray, position: np.ndarray, heading: float) -> np.ndarray:
    """Eq. (3): GV = R^T (GW - X). Points are rows (N, 2) or a single (2,)."""
    d = np.asarray(points_world, dtype=float) - np.asarray(position, dtype=float)
    return d @ vehicle_to_world_matrix(heading)  # row form of R^T d


def vehicle_to_world(points_vehicle: np.ndarray, position: np.ndarray, heading: float) -> np.ndarray:
    """Eq. (5): PW = X + R PV. Points are rows (N, 2) or a single (2,)."""
    p = np.asarray(points_vehicle, dtype=float)
    return np.asarray(position, dtype=float) + p @ vehicle_to_world_matrix(heading).T


def bearing(from_xy, to_xy) -> float:
    """Compass bearing (psi_r of Fig. 2b) from one world point to another."""
    return math.atan2(to_xy[0] - from_xy[0], to_xy[1] - from_xy[1])


def heading_deviation(heading: float, bearing_to_waypoint: float) -> float:
    """Eq. (2) in compass angles: psi = bearing - heading, wrapped."""
    return wrap_angle(bearing_to_waypoint - heading)
