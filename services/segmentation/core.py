"""Segmentation of a sonar ping into obstacles (paper §5): scan conversion to the fan
image, filtering ("remove short outliers"), a threshold, connected components, and circle
or ellipse fitting; each obstacle is wrapped in its protection zone.

The threshold is the paper's fixed one, or adaptive: a pixel must stand above the mean of
its neighbourhood by a margin (and above a floor). A real sonar's image is not black around
its targets: the seabed, seen where the tilted beam meets it, fills whole range rings, and
the adaptive threshold does not report it, because it is as bright as its surroundings.
Sizes are corrected for the beam's width (an echo is smeared across by the beam's footprint
at its range) and the protection zone is grown by that footprint, the bearing's uncertainty.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..fan import FanGeometry, ScanConverter


THRESHOLDS = ("fixed", "adaptive")


@dataclass(frozen=True)
class SegmentationParams:
    threshold_mode: str = "adaptive"  # "fixed": the paper's; "adaptive": above the local background
    threshold: int = 100  # the fixed threshold on the filtered fan image (0-255)
    adaptive_block_px: int = 61  # odd; the neighbourhood whose mean is the local background (3.7 m)
    adaptive_margin: int = 60  # how far above the local background an echo must stand
    adaptive_floor: int = 80  # and the least it must be, whatever the background
    median_kernel_px: int = 5  # odd; 1 disables the filter
    open_kernel_px: int = 3  # morphological opening; 1 disables it
    min_area_px: int = 12  # smaller blobs are noise (a 0.2 m disc covers ~35 px)
    shape: str = "circle"  # "circle" or "ellipse"
    # "front": radius from the width across, centre that far behind the echo's front (a
    # sonar sees only an obstacle's near side); "enclosing": the paper's enclosing circle
    circle_fit: str = "front"
    beam_width_deg: float = 1.0  # the sonar's horizontal beam width; 0: no size correction or margin

    def __post_init__(self):
        if self.threshold_mode not in THRESHOLDS:
            raise ValueError(f"threshold_mode must be one of {', '.join(THRESHOLDS)}, not {self.threshold_mode!r}")
        if self.shape not in ("circle", "ellipse"):
            raise ValueError(f"shape must be 'circle' or 'ellipse', not {self.shape!r}")
        if self.circle_fit not in ("front", "enclosing"):
            raise ValueError(f"circle_fit must be 'front' or 'enclosing', not {self.circle_fit!r}")
        for name in ("median_kernel_px", "adaptive_block_px"):
            v = getattr(self, name)
            if v < 1 or v % 2 != 1:
                raise ValueError(f"{name} must be odd and positive, not {v}")
        if not 0 <= self.threshold <= 255:
            raise ValueError(f"threshold must be in 0-255, not {self.threshold}")
        if self.beam_width_deg < 0:
            raise ValueError(f"beam_width_deg must not be negative, not {self.beam_width_deg}")


@dataclass(frozen=True)
class Detection:
    shape: str
    center_m: tuple[float, float]
    semi_axes_m: tuple[float, float]
    orientation_rad: float
    protection_semi_axes_m: tuple[float, float]
    area_px: int
    mean_intensity: float


class Segmenter:
    def __init__(self, geometry: FanGeometry, params: SegmentationParams):
        self.geometry = geometry
        self.params = params
        self.scan_convert = ScanConverter(geometry)
        k = max(1, params.open_kernel_px)
        self._open_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
        self._fan_mask = geometry.mask.astype(np.float32)

    def fan_image(self, intensities, beam_angles_rad, start_range_m, range_resolution_m) -> np.ndarray:
        return self.scan_convert(intensities, beam_angles_rad, start_range_m, range_resolution_m)

    def segment(self, fan: np.ndarray, protection_radius_m: float) -> tuple[list[Detection], np.ndarray]:
        """Obstacles in a fan image (vehicle frame, metres), and the binary mask they came
        from; each gets its protection zone from `protection_axes`."""
        p = self.params
        filtered = cv2.medianBlur(fan, p.median_kernel_px) if p.median_kernel_px > 1 else fan
        binary = self.threshold(filtered)
        if p.open_kernel_px > 1:
            binary = cv2.morphologyEx(binary, cv2.MORPH_OPEN, self._open_kernel)
        n, labels, stats, _ = cv2.connectedComponentsWithStats(binary, connectivity=8)
        res = self.geometry.resolution_m
        detections = []
        for i in range(1, n):
            area = int(stats[i, cv2.CC_STAT_AREA])
            if area < p.min_area_px:
                continue
            x0, y0, w, h = (int(stats[i, k]) for k in (cv2.CC_STAT_LEFT, cv2.CC_STAT_TOP,
                                                        cv2.CC_STAT_WIDTH, cv2.CC_STAT_HEIGHT))
            blob = (labels[y0:y0 + h, x0:x0 + w] == i)
            ys, xs = np.nonzero(blob)
            pts = np.column_stack([xs + x0, ys + y0]).astype(np.float32)
            mean_intensity = float(filtered[y0:y0 + h, x0:x0 + w][blob].mean())
            if p.shape == "ellipse" and len(pts) >= 5:
                (cx, cy), (d1, d2), angle = cv2.fitEllipse(pts)
                # cv2 gives full axis lengths; the pixel grid adds half a pixel all round
                a, b = (max(d1, d2) / 2 + 0.5) * res, (min(d1, d2) / 2 + 0.5) * res
                # angle of the first axis (d1) from image +x, clockwise on screen; ours is
                # the major axis from +y (up on screen), clockwise
                major_angle = angle if d1 >= d2 else angle + 90.0
                orientation = math.radians(major_angle + 90.0)
                orientation = (orientation + math.pi / 2) % math.pi - math.pi / 2
                shape = "ellipse"
                centre = self.geometry.pixel_to_vehicle(np.array([cy, cx]))
                footprint = self.footprint_m(float(np.hypot(*centre)))
            elif p.circle_fit == "enclosing":
                (cx, cy), r = cv2.minEnclosingCircle(pts)
                a = b = (r + 0.5) * res
                centre = self.geometry.pixel_to_vehicle(np.array([cy, cx]))
                footprint = self.footprint_m(float(np.hypot(*centre)))
                orientation = 0.0
                shape = "circle"
            else:
                centre, a, footprint = self._circle_behind_front(pts)
                b = a
                orientation = 0.0
                shape = "circle"
            protection = protection_axes(a, b, protection_radius_m)
            protection = (protection[0] + footprint, protection[1] + footprint)
            detections.append(Detection(shape, (float(centre[0]), float(centre[1])), (float(a), float(b)),
                                        float(orientation), protection, area, mean_intensity))
        return detections, binary

    def _circle_behind_front(self, pts: np.ndarray) -> tuple[np.ndarray, float, float]:
        """A sonar sees the near side of an obstacle (the far side is in its own shadow), so
        the circle is not the one enclosing the blob: its radius is half the blob's width
        across the bearing, less the beam's smear, and its centre lies that radius behind the
        blob's front. On a filled disc (the paper's clean images) this is the disc itself.
        Returns (centre, radius, beam footprint) in metres."""
        res = self.geometry.resolution_m
        xy = self.geometry.pixel_to_vehicle(pts[:, ::-1])
        mx, my = xy.mean(axis=0)
        beta = math.atan2(mx, my)
        sb, cb = math.sin(beta), math.cos(beta)
        along = xy[:, 0] * sb + xy[:, 1] * cb
        across = xy[:, 0] * cb - xy[:, 1] * sb
        footprint = self.footprint_m(float(np.median(along)))
        radius = max((across.max() - across.min() + res) / 2, res)
        front = float(np.percentile(along, 2)) - res / 2
        u, c = front + radius, (across.max() + across.min()) / 2
        return np.array([u * sb + c * cb, u * cb - c * sb]), float(radius), footprint

    def threshold(self, filtered: np.ndarray) -> np.ndarray:
        p = self.params
        if p.threshold_mode == "fixed":
            return cv2.threshold(filtered, p.threshold, 255, cv2.THRESH_BINARY)[1]
        # above the mean of its neighbourhood inside the fan (outside it is no background)
        k = (p.adaptive_block_px, p.adaptive_block_px)
        total = cv2.boxFilter(filtered.astype(np.float32), -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
        count = cv2.boxFilter(self._fan_mask, -1, k, normalize=False, borderType=cv2.BORDER_CONSTANT)
        local = total / np.maximum(count, 1.0)
        return ((filtered > local + p.adaptive_margin) & (filtered > p.adaptive_floor)).astype(np.uint8) * 255

    def footprint_m(self, range_m: float) -> float:
        """Width across of one beam at `range_m`."""
        return range_m * math.radians(self.params.beam_width_deg)


def protection_axes(a_m: float, b_m: float, protection_radius_m: float) -> tuple[float, float]:
    """The protection zone (paper §4.3, r_pro): a circle of the mission's protection radius
    around a circular obstacle; around an ellipse, the ellipse grown so that its minor
    semi-axis is at least that radius, its major axis grown by as much."""
    grow = max(0.0, protection_radius_m - b_m)
    return (a_m + grow, b_m + grow)
