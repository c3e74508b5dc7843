"""Segmentation of a sonar ping into obstacles (paper §5): scan conversion to the fan
image, filtering ("remove short outliers"), a fixed threshold, connected components, and
circle or ellipse fitting; each obstacle is wrapped in its protection zone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from ..fan import FanGeometry, ScanConverter


@dataclass(frozen=True)
class SegmentationParams:
    threshold: int = 100  # fixed threshold on the filtered fan image (0-255)
    median_kernel_px: int = 5  # odd; 1 disables the filter
    open_kernel_px: int = 3  # morphological opening; 1 disables it
    min_area_px: int = 12  # smaller blobs are noise (a 0.2 m disc covers ~35 px)
    shape: str = "circle"  # "circle" or "ellipse"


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
        if params.shape not in ("circle", "ellipse"):
            raise ValueError(f"shape must be 'circle' or 'ellipse', not {params.shape!r}")
        if params.median_kernel_px % 2 != 1:
            raise ValueError(f"median_kernel_px must be odd, not {params.median_kernel_px}")
        self.geometry = geometry
        self.params = params
        self.scan_convert = ScanConverter(geometry)
        k = max(1, params.open_kernel_px)
        self._open_kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))

    def fan_image(self, intensities, beam_angles_rad, start_range_m, range_resolution_m) -> np.ndarray:
        return self.scan_convert(intensities, beam_angles_rad, start_range_m, range_resolution_m)

    def segment(self, fan: np.ndarray, protection_radius_m: float) -> tuple[list[Detection], np.ndarray]:
        """Obstacles in a fan image (vehicle frame, metres), and the binary mask they came
        from; each gets its protection zone from `protection_axes`."""
        p = self.params
        filtered = cv2.medianBlur(fan, p.median_kernel_px) if p.median_kernel_px > 1 else fan
        _, binary = cv2.threshold(filtered, p.threshold, 255, cv2.THRESH_BINARY)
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
            else:
                (cx, cy), r = cv2.minEnclosingCircle(pts)
                a = b = (r + 0.5) * res
                orientation = 0.0
                shape = "circle"
            centre = self.geometry.pixel_to_vehicle(np.array([cy, cx]))
            detections.append(Detection(shape, (float(centre[0]), float(centre[1])), (float(a), float(b)),
                                        float(orientation), protection_axes(a, b, protection_radius_m), area,
                                        mean_intensity))
        return detections, binary


def protection_axes(a_m: float, b_m: float, protection_radius_m: float) -> tuple[float, float]:
    """The protection zone (paper §4.3, r_pro): a circle of the mission's protection radius
    around a circular obstacle; around an ellipse, the ellipse grown so that its minor
    semi-axis is at least that radius, its major axis grown by as much."""
    grow = max(0.0, protection_radius_m - b_m)
    return (a_m + grow, b_m + grow)
