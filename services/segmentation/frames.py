"""Another sonar's recorded frames, carried into sonarnav's fan (the segmentation's view).

Two layouts, as sonars and the published FLS data sets record them:

- `CartesianFan`: a fan image. A real sonar's window starts at a minimum range, so its apex
  (the sonar) often lies below the image, and the fan's edges and arcs sit wherever the
  exporter put them. The fan is described by its sector, its minimum and maximum range, the
  apex's position in the image's own pixels (off the image included) and the pixel's size.
  `find_fan` finds it from the images themselves: their straight edges and their arcs.
- `PolarFrame`: beams x range samples with the beams' bearings.

Both resample a frame into a `FanGeometry` of the same range and sector (the sonar at the middle
of its bottom edge), where `Segmenter` works as on sonarnav's own pings, and carry what it finds
back to the frame's own pixels. Image coordinates: (row, col), pixel centres on integers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np

from ..shared.fan import FanGeometry, ScanConverter


class FrameGeometryError(ValueError):
    pass


def _check_sector_and_ranges(sector_deg: float, min_range_m: float, max_range_m: float) -> None:
    if not 0 < sector_deg <= 180:
        raise FrameGeometryError(f"sector must be in (0, 180] degrees, not {sector_deg:g}")
    if max_range_m <= 0:
        raise FrameGeometryError(f"range must be positive, not {max_range_m:g}")
    if not 0 <= min_range_m < max_range_m:
        raise FrameGeometryError(f"minimum range must be in [0, {max_range_m:g}) m, not {min_range_m:g}")


@dataclass(frozen=True)
class CartesianFan:
    """Where a fan lies in an image of `shape` (rows, cols): the apex at (apex_row, apex_col)
    image pixels, looking up the image, `resolution_m` metres per pixel."""

    shape: tuple[int, int]
    sector_deg: float
    max_range_m: float
    min_range_m: float
    apex_row: float
    apex_col: float
    resolution_m: float

    def __post_init__(self):
        _check_sector_and_ranges(self.sector_deg, self.min_range_m, self.max_range_m)
        if self.resolution_m <= 0:
            raise FrameGeometryError(f"pixel size must be positive, not {self.resolution_m:g}")

    @classmethod
    def fitted(cls, shape: tuple[int, int], sector_deg: float, max_range_m: float, min_range_m: float = 0.0,
               apex: tuple[float, float] | None = None, resolution_m: float | None = None) -> "CartesianFan":
        """The fan as exporters draw it unless told otherwise: centred across the image, its far
        arc touching the top edge, its height (the far arc's top down to its lowest corner)
        filling the image's height."""
        _check_sector_and_ranges(sector_deg, min_range_m, max_range_m)
        half = math.radians(sector_deg / 2)
        lowest_m = min(min_range_m * math.cos(half), max_range_m * math.cos(half))
        if resolution_m is None:
            resolution_m = (max_range_m - lowest_m) / shape[0]
        if apex is None:
            apex = (max_range_m / resolution_m - 0.5, shape[1] / 2 - 0.5)
        return cls(tuple(shape), sector_deg, max_range_m, min_range_m, float(apex[0]), float(apex[1]), resolution_m)

    @property
    def half_angle_rad(self) -> float:
        return math.radians(self.sector_deg / 2)

    @cached_property
    def fan(self) -> FanGeometry:
        """sonarnav's fan of the same range and sector at the same pixel size."""
        return FanGeometry(max_range_m=self.max_range_m, half_angle_rad=self.half_angle_rad,
                           resolution_m=self.resolution_m)

    def to_vehicle(self, rc) -> np.ndarray:
        rc = np.asarray(rc, dtype=float)
        return np.stack([(rc[..., 1] - self.apex_col) * self.resolution_m,
                         (self.apex_row - rc[..., 0]) * self.resolution_m], axis=-1)

    def to_image(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        return np.stack([self.apex_row - xy[..., 1] / self.resolution_m,
                         self.apex_col + xy[..., 0] / self.resolution_m], axis=-1)

    @cached_property
    def _maps(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        g = self.fan
        rows, cols = np.mgrid[0:g.rows, 0:g.cols]
        xy = g.pixel_to_vehicle(np.stack([rows, cols], axis=-1))
        rc = self.to_image(xy)
        rng = np.hypot(xy[..., 0], xy[..., 1])
        inside = (g.mask > 0) & (rng >= self.min_range_m)
        return rc[..., 1].astype(np.float32), rc[..., 0].astype(np.float32), inside.astype(np.uint8)

    def to_fan(self, image: np.ndarray) -> np.ndarray:
        """The image resampled into `fan`; nothing outside the sector or the window."""
        if image.shape[:2] != self.shape:
            raise FrameGeometryError(f"a {image.shape[1]}x{image.shape[0]} px frame, the fan was described "
                                     f"for {self.shape[1]}x{self.shape[0]} px")
        map_x, map_y, inside = self._maps
        return cv2.remap(image, map_x, map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=0) * inside

    def describe(self) -> str:
        on = -1.5 <= self.apex_row <= self.shape[0] + 0.5 and -1.5 <= self.apex_col <= self.shape[1] + 0.5
        where = "on the image" if on else "off the image"  # on its border counts as on
        return (f"{self.sector_deg:.1f} deg sector, {self.min_range_m:.2f}-{self.max_range_m:.2f} m, apex at row "
                f"{self.apex_row:.1f} col {self.apex_col:.1f} ({where}), {self.resolution_m * 100:.2f} cm per pixel")


@dataclass(frozen=True)
class PolarFrame:
    """Beams x range samples (rows are beams, port first; columns are ranges, near first), the
    window from `min_range_m` to `max_range_m`, resampled into a fan of `resolution_m` pixels."""

    shape: tuple[int, int]
    beam_angles_rad: np.ndarray
    max_range_m: float
    min_range_m: float
    resolution_m: float

    @classmethod
    def evenly(cls, shape: tuple[int, int], sector_deg: float, max_range_m: float, min_range_m: float = 0.0,
               beam_angles_deg=None, resolution_m: float | None = None) -> "PolarFrame":
        """Beams evenly across the sector (each at its beam's centre) unless their bearings are given."""
        _check_sector_and_ranges(sector_deg, min_range_m, max_range_m)
        n_beams, n_bins = shape
        if beam_angles_deg is None:
            step = sector_deg / n_beams
            beam_angles_deg = -sector_deg / 2 + step * (np.arange(n_beams) + 0.5)
        angles = np.radians(np.asarray(beam_angles_deg, dtype=float))
        if angles.shape != (n_beams,):
            raise FrameGeometryError(f"{angles.size} beam angles for {n_beams} beams")
        if np.any(np.diff(angles) <= 0):
            raise FrameGeometryError("beam angles must increase from port to starboard")
        if resolution_m is None:
            resolution_m = (max_range_m - min_range_m) / n_bins
        return cls(tuple(shape), angles, max_range_m, min_range_m, resolution_m)

    @property
    def range_resolution_m(self) -> float:
        return (self.max_range_m - self.min_range_m) / self.shape[1]

    @cached_property
    def fan(self) -> FanGeometry:
        half = float(max(abs(self.beam_angles_rad[0]), abs(self.beam_angles_rad[-1])))
        return FanGeometry(max_range_m=self.max_range_m, half_angle_rad=half, resolution_m=self.resolution_m)

    def to_vehicle(self, rc) -> np.ndarray:
        rc = np.asarray(rc, dtype=float)
        bearing = np.interp(rc[..., 0], np.arange(self.shape[0]), self.beam_angles_rad)
        rng = self.min_range_m + (rc[..., 1] + 0.5) * self.range_resolution_m
        return np.stack([rng * np.sin(bearing), rng * np.cos(bearing)], axis=-1)

    def to_image(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        bearing = np.arctan2(xy[..., 0], xy[..., 1])
        beam = np.interp(bearing, self.beam_angles_rad, np.arange(self.shape[0], dtype=float))
        bin_ = (np.hypot(xy[..., 0], xy[..., 1]) - self.min_range_m) / self.range_resolution_m - 0.5
        return np.stack([beam, bin_], axis=-1)

    @cached_property
    def _scan_convert(self) -> ScanConverter:
        return ScanConverter(self.fan)

    def to_fan(self, image: np.ndarray) -> np.ndarray:
        """The frame scan-converted as sonarnav's own pings are."""
        if image.shape[:2] != self.shape:
            raise FrameGeometryError(f"a frame of {image.shape[0]} beams x {image.shape[1]} samples, the first "
                                     f"had {self.shape[0]} x {self.shape[1]}")
        return self._scan_convert(image, self.beam_angles_rad, self.min_range_m, self.range_resolution_m)

    def describe(self) -> str:
        return (f"polar, {self.shape[0]} beams over {math.degrees(self.beam_angles_rad[-1] - self.beam_angles_rad[0]):.1f}"
                f" deg, {self.shape[1]} samples over {self.min_range_m:.2f}-{self.max_range_m:.2f} m, resampled at "
                f"{self.resolution_m * 100:.2f} cm per pixel")


def ellipse_in_image(frame, center_m, semi_axes_m, orientation_rad: float, points: int = 48) -> np.ndarray:
    """An ellipse given in metres (major axis `orientation_rad` clockwise from ahead) as its
    outline in the frame's own pixels: (row, col) per point."""
    t = np.linspace(0.0, 2 * math.pi, points, endpoint=False)
    s, c = math.sin(orientation_rad), math.cos(orientation_rad)
    u, v = semi_axes_m[0] * np.cos(t), semi_axes_m[1] * np.sin(t)  # along and across the major axis
    return frame.to_image(np.column_stack([center_m[0] + u * s + v * c, center_m[1] + u * c - v * s]))


def extent_px(frame, center_m, semi_axes_m, orientation_rad: float) -> tuple[float, float]:
    """The height and width of an ellipse given in metres, in the frame's own pixels."""
    rc = ellipse_in_image(frame, center_m, semi_axes_m, orientation_rad)
    return float(np.ptp(rc[:, 0])), float(np.ptp(rc[:, 1]))


# --- finding the fan in the images -------------------------------------------------------------

def fan_support(images) -> tuple[np.ndarray, np.ndarray]:
    """The pixels the fan covers: lit in any of the frames, gaps closed, the largest region
    with its holes filled (dark water inside the fan is still the fan); and those of its pixels
    lit in some frame (the closing also rounds the window's concave near arc)."""
    lit = None
    for image in images:
        frame_lit = image > 0
        lit = frame_lit if lit is None else (lit | frame_lit)
    if lit is None:
        raise FrameGeometryError("no frames to find the fan in")
    closed = cv2.morphologyEx(lit.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(closed, connectivity=8)
    if n < 2:
        raise FrameGeometryError("the frames are black: no fan to find")
    region = (labels == 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))).astype(np.uint8)
    contours, _ = cv2.findContours(region, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(region)
    cv2.drawContours(filled, contours, -1, 1, thickness=cv2.FILLED)
    return filled, lit & (filled > 0)


def _ransac_line(points: np.ndarray, rng: np.random.Generator, tolerance_px: float = 1.5,
                 trials: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """The straight line through most of `points` (N x 2): (point on it, unit direction) and
    the mask of its inliers, refined by least squares on them."""
    best = None
    for _ in range(trials):
        i, j = rng.choice(len(points), 2, replace=False)
        d = points[j] - points[i]
        norm = math.hypot(*d)
        if norm < 10:
            continue
        normal = np.array([-d[1], d[0]]) / norm
        inliers = np.abs((points - points[i]) @ normal) <= tolerance_px
        if best is None or inliers.sum() > best.sum():
            best = inliers
    if best is None or best.sum() < 10:
        raise FrameGeometryError("no straight edge found: is this a fan?")
    vx, vy, x0, y0 = cv2.fitLine(points[best].astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01).ravel()
    return np.array([x0, y0]), np.array([vx, vy]), best


def _meet(p1, d1, p2, d2) -> np.ndarray:
    a = np.column_stack([d1, -d2])
    if abs(np.linalg.det(a)) < 1e-6:
        raise FrameGeometryError("the fan's two edges are parallel: is this a fan?")
    t = np.linalg.solve(a, p2 - p1)
    return p1 + t[0] * d1


def find_fan(images, max_range_m: float | None = None, resolution_m: float | None = None,
             seed: int = 0) -> CartesianFan:
    """The fan in a sequence of frames (the first 50 are enough): its two straight edges (the
    outline off the image border, two lines found in turn) meet at the apex; the far arc is the
    support's farthest pixel from it, the window's start its nearest. One scale is needed to give
    metres: the maximum range or the pixel size; without either the pixel is 1 m."""
    images = list(images)
    support, lit = fan_support(images)
    shape = support.shape
    contours, _ = cv2.findContours(support, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    outline = np.vstack([c.reshape(-1, 2) for c in contours]).astype(float)  # (x = col, y = row)
    off_border = ((outline[:, 0] > 0) & (outline[:, 0] < shape[1] - 1) &
                  (outline[:, 1] > 0) & (outline[:, 1] < shape[0] - 1))
    outline = outline[off_border]
    if len(outline) < 40:
        raise FrameGeometryError("the fan's outline lies on the image border: cannot find its edges")
    rng = np.random.default_rng(seed)
    p1, d1, in1 = _ransac_line(outline, rng)
    rest = outline[~in1]
    p2, d2, in2 = _ransac_line(rest, rng)
    apex = _meet(p1, d1, p2, d2)
    # each edge's direction from the apex out along it
    dirs = [e - apex for e in (outline[in1].mean(axis=0), rest[in2].mean(axis=0))]
    dirs = [d / np.linalg.norm(d) for d in dirs]
    # the outline runs through the fan's outermost pixel centres, half a pixel inside its edges
    axis = dirs[0] + dirs[1]
    shifted = []
    for p, d in ((p1, dirs[0]), (p2, dirs[1])):
        normal = np.array([-d[1], d[0]])
        shifted.append(p + 0.5 * (normal if np.dot(normal, axis) < 0 else -normal))
    apex = _meet(shifted[0], dirs[0], shifted[1], dirs[1])
    apex_x, apex_y = float(apex[0]), float(apex[1])
    sector = math.degrees(math.acos(float(np.clip(np.dot(dirs[0], dirs[1]), -1.0, 1.0))))
    if axis[1] > -abs(axis[0]):  # image y grows downwards: up the image is -y
        raise FrameGeometryError("the fan does not open up the image (the sonar looking up): rotate the frames")
    ys, xs = np.nonzero(lit)
    dist = np.hypot(xs - apex_x, ys - apex_y)
    r_max_px, r_min_px = float(dist.max()) + 0.5, float(dist.min()) - 0.5
    if r_min_px < 1.5:
        r_min_px = 0.0  # the apex is on the fan: the window starts at the sonar
    if resolution_m is None:
        resolution_m = max_range_m / r_max_px if max_range_m else 1.0
    return CartesianFan(shape, sector, r_max_px * resolution_m, r_min_px * resolution_m,
                        float(apex_y), float(apex_x), resolution_m)
