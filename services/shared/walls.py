"""Obstacles that are not discs: quays, pontoons, breakwaters.

A wall is a polyline with a thickness: every point within half the thickness of the line is
solid, so each of its segments is a capsule (a rectangle with round ends). A closed wall is
a polygon whose inside is solid too (a pontoon, a pier head). Pure geometry, shared by the
simulated world, both sonar models and the evaluation; no control service sees it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class WallSpec:
    points_m: tuple[tuple[float, float], ...]  # world (x, y) vertices, in order
    thickness_m: float = 0.5
    closed: bool = False  # a polygon, filled (the last vertex joins the first)

    def __post_init__(self):
        need = 3 if self.closed else 2
        if len(self.points_m) < need:
            raise ValueError(f"a {'closed ' if self.closed else ''}wall needs at least {need} points, "
                             f"got {len(self.points_m)}")
        for p in self.points_m:
            if len(p) != 2 or not all(math.isfinite(v) for v in p):
                raise ValueError(f"wall points must be [x, y] pairs of finite numbers, got {list(p)}")
        if not (self.thickness_m > 0 and math.isfinite(self.thickness_m)):
            raise ValueError(f"thickness_m must be positive, got {self.thickness_m}")
        seg = segments(np.asarray(self.points_m, float), self.closed)
        if (np.hypot(*(seg[:, 1] - seg[:, 0]).T) == 0).any():
            raise ValueError("a wall repeats a point: each segment needs two different ends")

    @property
    def half_width_m(self) -> float:
        return self.thickness_m / 2

    def array(self) -> np.ndarray:
        return np.asarray(self.points_m, float)


def of_message(msg) -> WallSpec:
    """The wall a `TruthWall` message describes."""
    return WallSpec(tuple((float(x), float(y)) for x, y in msg.points_m), float(msg.thickness_m), bool(msg.closed))


def segments(points: np.ndarray, closed: bool) -> np.ndarray:
    """(K, 2, 2) segments (start, end) of a polyline; a closed one's last joins its first."""
    ends = np.roll(points, -1, axis=0) if closed else points[1:]
    return np.stack([points[:len(ends)], ends], axis=1)


def inside_polygon(xy: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Whether each point (..., 2) lies inside the polygon (crossing number)."""
    x, y = xy[..., 0], xy[..., 1]
    inside = np.zeros(x.shape, bool)
    for (x0, y0), (x1, y1) in segments(polygon, True):
        crosses = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < x_at)
    return inside


def distance_to_line(xy: np.ndarray, points: np.ndarray, closed: bool) -> np.ndarray:
    """Distance from each point (..., 2) to the nearest segment of a polyline."""
    best = np.full(xy.shape[:-1], np.inf)
    for a, b in segments(points, closed):
        d = b - a
        s = np.clip(((xy - a) @ d) / float(d @ d), 0.0, 1.0)
        best = np.minimum(best, np.hypot(*np.moveaxis(xy - a - s[..., None] * d, -1, 0)))
    return best


def clearance(xy, wall: WallSpec, points: np.ndarray | None = None) -> np.ndarray | float:
    """Signed distance from points (..., 2) to the wall's surface: negative inside it.
    `points`: the wall's vertices in the frame of `xy` (default: the world's)."""
    xy = np.asarray(xy, float)
    pts = wall.array() if points is None else points
    d = distance_to_line(xy, pts, wall.closed)
    if wall.closed:
        d = np.where(inside_polygon(xy, pts), -d, d)
    d = d - wall.half_width_m
    return float(d) if d.ndim == 0 else d


def solid(xy: np.ndarray, wall: WallSpec, points: np.ndarray) -> np.ndarray:
    """Whether each point (..., 2) is inside the wall (vertices `points` in its frame)."""
    return clearance(xy, wall, points) <= 0


def ray_hits(ray_angles_rad: np.ndarray, points: np.ndarray, half_width_m: float,
             closed: bool) -> tuple[np.ndarray, np.ndarray]:
    """Range along each ray from the origin (angles from +y, clockwise) to the wall's surface
    (inf: it misses) and the cosine of the incidence there. The surface is each segment's
    two faces, offset by the half width, and a disc of that radius at every vertex."""
    ux, uy = np.sin(ray_angles_rad), np.cos(ray_angles_rad)
    hit = np.full(ray_angles_rad.shape, np.inf)
    cos_inc = np.zeros(ray_angles_rad.shape)
    r = half_width_m
    for a, b in segments(points, closed):
        d = (b - a) / math.hypot(*(b - a))
        n = np.array([-d[1], d[0]])
        for side in (1.0, -1.0):
            p0 = a + side * r * n
            e = b - a
            den = ux * e[1] - uy * e[0]  # u × e
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (p0[0] * e[1] - p0[1] * e[0]) / den
                s = (p0[0] * uy - p0[1] * ux) / den
            t = np.where((den != 0) & (s >= 0) & (s <= 1) & (t >= 0), t, np.inf)
            nearer = t < hit
            cos_inc = np.where(nearer, np.abs(ux * n[0] + uy * n[1]), cos_inc)
            hit = np.minimum(hit, t)
    for ox, oy in points:  # every vertex, the ends included
        proj = ux * ox + uy * oy
        disc = r * r - (ox * ox + oy * oy) + proj * proj
        with np.errstate(invalid="ignore"):
            t = proj - np.sqrt(disc)
        t = np.where((disc >= 0) & (t >= 0), t, np.inf)
        nearer = t < hit
        tn = np.where(nearer, t, 0.0)
        cos_inc = np.where(nearer, np.abs((tn * ux - ox) * ux + (tn * uy - oy) * uy) / r, cos_inc)
        hit = np.minimum(hit, t)
    origin = np.zeros(2)
    inside = distance_to_line(origin, points, closed) <= r or (closed and bool(inside_polygon(origin, points)))
    if inside:  # a sonar inside a wall sees nothing beyond it
        hit[:] = 0.0
        cos_inc[:] = 1.0
    return hit, cos_inc


class WallSet:
    """Walls compiled for the clearance of one point at a time (every step of a run): all
    their segments in one array."""

    def __init__(self, walls: Sequence[WallSpec]):
        self.walls = tuple(walls)
        segs = [segments(w.array(), w.closed) for w in self.walls] or [np.zeros((0, 2, 2))]
        a = np.concatenate([sg[:, 0] for sg in segs])
        d = np.concatenate([sg[:, 1] - sg[:, 0] for sg in segs])
        self.ax, self.ay, self.dx, self.dy = a[:, 0], a[:, 1], d[:, 0], d[:, 1]
        self.dd = self.dx ** 2 + self.dy ** 2
        self.half_width = np.concatenate([np.full(len(sg), w.half_width_m) for sg, w in zip(segs, self.walls)] or [d[:, 0]])
        # closed walls: (their segments' slice, half width, vertices, bounding box)
        self.polygons, k = [], 0
        for sg, w in zip(segs, self.walls):
            if w.closed:
                pts = w.array()
                self.polygons.append((slice(k, k + len(sg)), w.half_width_m, pts, pts.min(axis=0), pts.max(axis=0)))
            k += len(sg)

    def clearance(self, xy) -> float:
        """The least signed distance from a point to any wall's surface (inf: no walls)."""
        if not len(self.dd):
            return math.inf
        x, y = float(xy[0]), float(xy[1])
        px, py = x - self.ax, y - self.ay
        s = np.clip((px * self.dx + py * self.dy) / self.dd, 0.0, 1.0)
        dist = np.hypot(px - s * self.dx, py - s * self.dy)
        best = float((dist - self.half_width).min())
        for part, hw, pts, lo, hi in self.polygons:
            if lo[0] <= x <= hi[0] and lo[1] <= y <= hi[1] and inside_polygon(np.array([x, y]), pts):
                best = min(best, -float(dist[part].min()) - hw)
        return best
