"""`sonarnav segment FOLDER`: sonarnav's segmentation on recorded Cartesian fan images from
any forward-looking sonar, as published FLS data sets are distributed: a folder of
grey-level PNG frames, each a fan with the sonar at the middle of the bottom edge, plus the
sector angle and the range that the image height spans.

Writes detections.csv (one row per obstacle per frame, in metres in the sonar's frame: x
to starboard, y ahead) and, with --overlays, each frame with its detections drawn.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np

from ..services.fan import FanGeometry
from ..services.segmentation.core import SegmentationParams, Segmenter


class FramesError(ValueError):
    pass


def geometry_for(shape: tuple[int, int], sector_deg: float, range_m: float) -> FanGeometry:
    if not 0 < sector_deg <= 180:
        raise FramesError(f"sector must be in (0, 180] degrees, not {sector_deg}")
    if range_m <= 0:
        raise FramesError(f"range must be positive, not {range_m}")
    rows = shape[0]
    return FanGeometry(max_range_m=range_m, half_angle_rad=math.radians(sector_deg / 2), resolution_m=range_m / rows)


def fit_width(image: np.ndarray, cols: int) -> np.ndarray:
    """Pads or crops the image about its centre column to the fan's width."""
    w = image.shape[1]
    if w == cols:
        return image
    if w > cols:
        left = (w - cols) // 2
        return image[:, left:left + cols]
    left = (cols - w) // 2
    return cv2.copyMakeBorder(image, 0, 0, left, cols - w - left, cv2.BORDER_CONSTANT, value=0)


def segment_folder(folder: str | Path, sector_deg: float, range_m: float, out: str | Path,
                   params: SegmentationParams, protection_radius_m: float = 3.5, overlays: bool = False,
                   say: Callable[[str], None] = print) -> dict:
    folder, out = Path(folder), Path(out)
    frames = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".png") if folder.is_dir() else []
    if not frames:
        raise FramesError(f"{folder}: no .png frames")
    out.mkdir(parents=True, exist_ok=True)
    if overlays:
        (out / "overlays").mkdir(exist_ok=True)
    segmenter = geometry = None
    rows_written = 0
    with open(out / "detections.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["frame", "shape", "x_m", "y_m", "semi_major_m", "semi_minor_m", "orientation_rad",
                    "protection_major_m", "protection_minor_m", "area_px", "mean_intensity"])
        for i, path in enumerate(frames):
            image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
            if image is None:
                raise FramesError(f"{path}: not a readable image")
            if geometry is None:
                geometry = geometry_for(image.shape, sector_deg, range_m)
                segmenter = Segmenter(geometry, params)
                say(f"  {len(frames)} frames of {image.shape[1]}x{image.shape[0]} px: {geometry.resolution_m * 100:.1f} "
                    f"cm per pixel, {sector_deg:g} deg, {range_m:g} m")
            if image.shape[0] != geometry.rows:
                raise FramesError(f"{path}: {image.shape[0]} rows, the first frame had {geometry.rows}")
            fan = fit_width(image, geometry.cols) * geometry.mask  # nothing outside the sector
            detections, _ = segmenter.segment(fan, protection_radius_m)
            for d in detections:
                w.writerow([path.name, d.shape, f"{d.center_m[0]:.3f}", f"{d.center_m[1]:.3f}",
                            f"{d.semi_axes_m[0]:.3f}", f"{d.semi_axes_m[1]:.3f}", f"{d.orientation_rad:.4f}",
                            f"{d.protection_semi_axes_m[0]:.3f}", f"{d.protection_semi_axes_m[1]:.3f}", d.area_px,
                            f"{d.mean_intensity:.1f}"])
                rows_written += 1
            if overlays:
                cv2.imwrite(str(out / "overlays" / path.name), draw(fan, geometry, detections))
            if (i + 1) % 100 == 0:
                say(f"  {i + 1}/{len(frames)} frames, {rows_written} detections")
    return {"frames": len(frames), "detections": rows_written, "csv": str(out / "detections.csv")}


def draw(fan: np.ndarray, geometry: FanGeometry, detections) -> np.ndarray:
    img = cv2.cvtColor(fan, cv2.COLOR_GRAY2BGR)
    for d in detections:
        row, col = geometry.vehicle_to_pixel(np.asarray(d.center_m))
        centre = (int(round(col)), int(round(row)))
        axes = tuple(max(1, int(round(a / geometry.resolution_m))) for a in d.semi_axes_m)
        angle = math.degrees(d.orientation_rad) - 90.0
        cv2.ellipse(img, centre, axes, angle, 0, 360, (0, 0, 255), 1)
        paxes = tuple(max(1, int(round(a / geometry.resolution_m))) for a in d.protection_semi_axes_m)
        cv2.ellipse(img, centre, paxes, angle, 0, 360, (0, 200, 0), 1)
    return img
