"""The sonar view: a fan-shaped image in the vehicle frame (paper §3 steps 7-8).

500 rows (30 m at 6 cm) by 866 columns (2 * 500 * sin 60 deg); the sonar sits at the
middle of the bottom edge, looking up the image. Pixel (row, col) has its centre at
x = (col + 0.5 - cols/2) * res (starboard), y = (rows - row - 0.5) * res (forward).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import cv2
import numpy as np


@dataclass(frozen=True)
class FanGeometry:
    max_range_m: float = 30.0
    half_angle_rad: float = math.radians(60.0)
    resolution_m: float = 0.06

    # (cached: every blob's pixels are carried into metres with them, and each took a
    # rounding and a sine)
    @cached_property
    def rows(self) -> int:
        return int(round(self.max_range_m / self.resolution_m))

    @cached_property
    def cols(self) -> int:
        return int(2 * self.rows * math.sin(self.half_angle_rad))

    @cached_property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @property
    def origin_px(self) -> tuple[int, int]:
        """The pixel holding the sonar (start of every plan)."""
        return (self.rows - 1, self.cols // 2)

    def pixel_to_vehicle(self, rc: np.ndarray) -> np.ndarray:
        rc = np.asarray(rc, dtype=float)
        x = (rc[..., 1] + 0.5 - self.cols / 2) * self.resolution_m
        y = (self.rows - rc[..., 0] - 0.5) * self.resolution_m
        return np.stack([x, y], axis=-1)

    def points_to_vehicle(self, pts: np.ndarray) -> np.ndarray:
        """`pixel_to_vehicle` of points given as OpenCV gives them, (x = col, y = row): one
        multiply-add, for a blob's hundreds of pixels."""
        res = self.resolution_m
        return pts * np.array([res, -res]) + np.array([(0.5 - self.cols / 2) * res, (self.rows - 0.5) * res])

    def points_box_m(self, pts: np.ndarray) -> tuple[float, float, float, float]:
        """The vehicle-frame box (x0, x1, y0, y1) of whole pixels given as (x = col, y = row):
        from OpenCV's bounding rectangle, a microsecond where numpy's four reductions take ten."""
        c, r, w, h = cv2.boundingRect(pts)
        res, half = self.resolution_m, self.cols / 2 - 0.5
        return ((c - half) * res, (c + w - 1 - half) * res, (self.rows - r - h + 0.5) * res, (self.rows - r - 0.5) * res)

    def vehicle_to_pixel(self, xy: np.ndarray) -> np.ndarray:
        """Continuous (row, col) image coordinates of vehicle-frame points."""
        xy = np.asarray(xy, dtype=float)
        col = xy[..., 0] / self.resolution_m + self.cols / 2 - 0.5
        row = self.rows - 0.5 - xy[..., 1] / self.resolution_m
        return np.stack([row, col], axis=-1)

    def contains(self, xy) -> bool:
        x, y = float(xy[0]), float(xy[1])
        return math.hypot(x, y) <= self.max_range_m and abs(math.atan2(x, y)) <= self.half_angle_rad

    def clamp_into_view(self, xy, margin_m: float = 0.1) -> np.ndarray:
        """A point outside the fan is brought to its edge along its bearing (the bearing
        itself limited to the sector), `margin_m` inside the border."""
        x, y = float(xy[0]), float(xy[1])
        rng = math.hypot(x, y)
        brg = math.atan2(x, y)
        if rng <= self.max_range_m - margin_m and abs(brg) <= self.half_angle_rad:
            return np.array([x, y])
        inner = self.half_angle_rad - margin_m / max(min(rng, self.max_range_m), 1.0)
        brg = max(-inner, min(inner, brg))
        rng = min(rng, self.max_range_m - margin_m)
        return np.array([rng * math.sin(brg), rng * math.cos(brg)])

    @cached_property
    def _centres(self) -> tuple[np.ndarray, np.ndarray]:
        rows, cols = np.mgrid[0:self.rows, 0:self.cols]
        xy = self.pixel_to_vehicle(np.stack([rows, cols], axis=-1))
        return np.hypot(xy[..., 0], xy[..., 1]), np.arctan2(xy[..., 0], xy[..., 1])

    @cached_property
    def mask(self) -> np.ndarray:
        """uint8 1 inside the fan (range and sector), 0 outside."""
        rng, brg = self._centres
        m = ((rng <= self.max_range_m) & (np.abs(brg) <= self.half_angle_rad)).astype(np.uint8)
        m[self.origin_px] = 1
        return m

    def remap_tables(self, beam_angles_rad: np.ndarray, start_range_m: float, range_resolution_m: float,
                     n_bins: int) -> tuple[np.ndarray, np.ndarray]:
        """cv2.remap maps from fan pixels to (bin, beam) coordinates of a ping."""
        rng, brg = self._centres
        beam = np.interp(brg, beam_angles_rad, np.arange(len(beam_angles_rad)), left=-10.0, right=-10.0)
        bin_ = (rng - start_range_m) / range_resolution_m - 0.5
        bin_[bin_ > n_bins - 0.5] = -10.0
        return bin_.astype(np.float32), beam.astype(np.float32)


def even_beams(sector_rad: float, n_beams: int) -> np.ndarray:
    """The bearings of `n_beams` beams spread evenly over a sector, each at the middle of its
    share (float32, as on the wire): the simulated head's, and the DeltaT's."""
    half, step = sector_rad / 2, sector_rad / n_beams
    return np.linspace(-half + step / 2, half - step / 2, n_beams).astype(np.float32)


def view_of_ping(beam_angles_rad: np.ndarray, start_range_m: float, range_resolution_m: float, n_bins: int,
                 resolution_m: float = FanGeometry.resolution_m, max_range_m: float = math.inf) -> FanGeometry:
    """The view a ping's head sees: out to its last bin (to the millimetre), but no farther
    than `max_range_m`, across its outer beams' edges (half a beam spacing beyond their
    centres, to a tenth of a degree), at `resolution_m` a pixel. The simulated head and the
    DeltaT (120 beams over 120 degrees, 500 bins of 6 cm) see `FanGeometry()`; a 130-degree
    Oculus sees wider."""
    angles = np.asarray(beam_angles_rad, float)
    spacing = (angles[-1] - angles[0]) / (len(angles) - 1) if len(angles) > 1 else 0.0
    half = max(abs(angles[0]), abs(angles[-1])) + abs(spacing) / 2
    return FanGeometry(max_range_m=round(min(start_range_m + n_bins * range_resolution_m, max_range_m), 3),
                       half_angle_rad=math.radians(round(math.degrees(half), 1)), resolution_m=resolution_m)


class ScanConverter:
    """Polar ping (beams × bins) to the Cartesian fan image, with cached remap tables."""

    def __init__(self, geometry: FanGeometry):
        self.geometry = geometry
        self._key = None
        self._maps = None

    def __call__(self, intensities: np.ndarray, beam_angles_rad: np.ndarray, start_range_m: float,
                 range_resolution_m: float) -> np.ndarray:
        key = (beam_angles_rad.tobytes(), start_range_m, range_resolution_m, intensities.shape)
        if key != self._key:
            self._maps = self.geometry.remap_tables(beam_angles_rad, start_range_m, range_resolution_m,
                                                    intensities.shape[1])
            self._key = key
        map_x, map_y = self._maps
        return cv2.remap(intensities, map_x, map_y, interpolation=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0)
