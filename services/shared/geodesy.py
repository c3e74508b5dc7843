"""Latitude and longitude to the mission's local frame (X east, Y north, metres from its
origin) and back: an equirectangular projection about the origin, within a centimetre over
the few kilometres of a harbour mission. Used by the estimator, the planner (AIS reports),
the plant and the monitor's chart."""

from __future__ import annotations

import math

EARTH_RADIUS_M = 6_371_008.8  # mean radius (IUGG)


def latlon_to_local(lat_deg: float, lon_deg: float, origin_lat_deg: float, origin_lon_deg: float) -> tuple[float, float]:
    """(X east, Y north) in metres of a fix relative to the origin."""
    lat0 = math.radians(origin_lat_deg)
    x = math.radians(lon_deg - origin_lon_deg) * EARTH_RADIUS_M * math.cos(lat0)
    y = math.radians(lat_deg - origin_lat_deg) * EARTH_RADIUS_M
    return x, y


DEG_PER_RAD = 180.0 / math.pi  # what math.degrees multiplies by


def local_to_latlon(x_m, y_m, origin_lat_deg: float, origin_lon_deg: float):
    """(lat, lon) of a point, or of numpy arrays of points at once (plain arithmetic: the
    monitor's chart turns 48 points a track's zone)."""
    lat0 = math.radians(origin_lat_deg)
    lat = origin_lat_deg + y_m / EARTH_RADIUS_M * DEG_PER_RAD
    lon = origin_lon_deg + x_m / (EARTH_RADIUS_M * math.cos(lat0)) * DEG_PER_RAD
    return lat, lon
