"""`sonarnav segment FOLDER`: sonarnav's segmentation on another sonar's recorded frames, as
published FLS data sets are distributed: a folder of grey-level PNG frames, either Cartesian
fans (the sonar's apex anywhere, on or below the image) or polar frames (beams x range
samples).

Writes detections.csv (one row per obstacle per frame: in metres in the sonar's frame, x to
starboard and y ahead, and in the frame's own pixels) and, with --overlays, each frame with its
detections drawn.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ...services.segmentation.core import ProtectionZone, SegmentationParams, Segmenter
from ...services.segmentation.frames import (CartesianFan, FrameGeometryError, PolarFrame, ellipse_in_image,
                                            extent_px, find_fan)

AUTO_FRAMES = 50  # frames looked at to find the fan

CSV_FIELDS = ["frame", "shape", "x_m", "y_m", "range_m", "bearing_deg", "semi_major_m", "semi_minor_m",
              "orientation_rad", "protection_major_m", "protection_minor_m", "row_px", "col_px", "height_px",
              "width_px", "area_px", "mean_intensity"]


class FramesError(ValueError):
    pass


@dataclass(frozen=True)
class FrameLayout:
    """What the user says about the frames; `geometry_for` turns it into a geometry."""

    sector_deg: float | None = None
    max_range_m: float | None = None
    min_range_m: float = 0.0
    apex_px: tuple[float, float] | None = None  # (row, col) in the image's pixels, off the image allowed
    resolution_m: float | None = None  # metres per pixel; default: the fan's height fills the image
    auto: bool = False  # find the fan in the images
    polar: str | None = None  # None: Cartesian fans; "beams" or "ranges": what a polar frame's rows hold
    beam_angles_deg: tuple[float, ...] | None = None
    range_resolution_m: float | None = None  # polar: each frame's range from its own samples


def read_beam_angles(path: str | Path) -> tuple[float, ...]:
    values = []
    for n, line in enumerate(Path(path).read_text().splitlines(), 1):
        line = line.split("#")[0].strip()
        if line:
            try:
                values.append(float(line))
            except ValueError:
                raise FramesError(f"{path}:{n}: not an angle in degrees: {line!r}") from None
    if len(values) < 2:
        raise FramesError(f"{path}: fewer than two beam angles")
    return tuple(values)


def list_frames(folder: str | Path) -> list[Path]:
    folder = Path(folder)
    frames = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".png") if folder.is_dir() else []
    if not frames:
        raise FramesError(f"{folder}: no .png frames")
    return frames


def read_frame(path: Path, layout: FrameLayout) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise FramesError(f"{path}: not a readable image")
    return image.T.copy() if layout.polar == "ranges" else image  # polar: beams x samples from here on


def geometry_for(frames: list[Path], layout: FrameLayout, first: np.ndarray | None = None) -> CartesianFan | PolarFrame:
    """The geometry of frames of one size; `first`: the first of them, read already."""
    first = read_frame(frames[0], layout) if first is None else first
    try:
        if layout.polar:
            if layout.sector_deg is None and layout.beam_angles_deg is None:
                raise FramesError("polar frames need --sector-deg or --beam-angles")
            if layout.range_resolution_m is not None:
                if layout.range_resolution_m <= 0:
                    raise FramesError(f"the range resolution must be positive, not {layout.range_resolution_m:g}")
                max_range_m = layout.min_range_m + first.shape[1] * layout.range_resolution_m
            elif layout.max_range_m is None:
                raise FramesError("polar frames need --range-m or --range-resolution-m")
            else:
                max_range_m = layout.max_range_m
            sector = layout.sector_deg
            if sector is None:
                sector = layout.beam_angles_deg[-1] - layout.beam_angles_deg[0]
            return PolarFrame.evenly(first.shape, sector, max_range_m, layout.min_range_m,
                                     layout.beam_angles_deg, layout.resolution_m)
        if layout.auto:
            if layout.max_range_m is None and layout.resolution_m is None:
                raise FramesError("--auto finds the fan's shape, not its scale: give --range-m or --resolution-m")
            return find_fan((read_frame(p, layout) for p in frames[:AUTO_FRAMES]), layout.max_range_m,
                            layout.resolution_m)
        if layout.sector_deg is None or layout.max_range_m is None:
            raise FramesError("give the fan's --sector-deg and --range-m, or --auto to find it")
        return CartesianFan.fitted(first.shape, layout.sector_deg, layout.max_range_m, layout.min_range_m,
                                   layout.apex_px, layout.resolution_m)
    except FrameGeometryError as exc:
        raise FramesError(str(exc)) from None


class FrameSegmenter:
    """Each frame of a folder segmented with the geometry of its own size: a recording's range
    setting may change, and the frames after it are taller or shorter. Polar frames are segmented
    on their own beams x samples (the polar domain, where seabed is told from what stands up from
    it), Cartesian fans on their fan. One geometry per size, found from the frames of that size."""

    def __init__(self, frames: list[Path], layout: FrameLayout, params: SegmentationParams):
        self.frames, self.layout, self.params = frames, layout, params
        self._by_shape: dict[tuple, tuple] = {}
        self._shapes: dict[Path, tuple] | None = None

    def geometry(self, path: Path, image: np.ndarray):
        shape = image.shape[:2]
        if shape not in self._by_shape:
            if self.layout.auto:
                if self._shapes is None:  # (only --auto looks at other frames of the size)
                    self._shapes = {p: read_frame(p, self.layout).shape[:2] for p in self.frames}
                same = [p for p in self.frames if self._shapes[p] == shape]
                geometry = geometry_for(same, self.layout)
            else:
                geometry = geometry_for([path], self.layout, image)
            self._by_shape[shape] = (geometry, Segmenter(geometry.fan, self.params))
        return self._by_shape[shape]

    def sizes(self) -> list:
        return [g for g, _ in self._by_shape.values()]

    def __call__(self, path: Path, image: np.ndarray, protection_radius_m: float | None, zones: "ZoneChoice"):
        """(geometry, detections, the zone's words) of one frame."""
        geometry, segmenter = self.geometry(path, image)
        radius, text = zones.for_frames(geometry) if protection_radius_m is None else (protection_radius_m, "")
        try:
            if isinstance(geometry, PolarFrame):
                detections, _ = segmenter.segment_ping(image, geometry.beam_angles_rad.astype(np.float32),
                                                       geometry.min_range_m, geometry.range_resolution_m, radius)
            else:
                detections, _ = segmenter.segment(geometry.to_fan(image), radius)
        except FrameGeometryError as exc:
            raise FramesError(f"{path}: {exc}") from None
        return geometry, detections, text


@dataclass(frozen=True)
class ZoneChoice:
    """The boat the zones are drawn for; a protection radius given outright overrides it."""

    vehicle_radius_m: float = 0.5
    speed_m_s: float = 0.5
    protection_radius_m: float | None = None

    def for_frames(self, geometry) -> tuple[float, str]:
        if self.protection_radius_m is not None:
            if self.protection_radius_m <= 0:
                raise FramesError(f"the protection radius must be positive, not {self.protection_radius_m:g}")
            return self.protection_radius_m, f"protection zone {self.protection_radius_m:.2f} m (given)"
        zone = ProtectionZone(self.vehicle_radius_m, self.speed_m_s, geometry.resolution_m)
        return zone.radius_m, zone.describe()


def segment_folder(folder: str | Path, layout: FrameLayout, out: str | Path, params: SegmentationParams,
                   zones: ZoneChoice = ZoneChoice(), overlays: bool = False,
                   say: Callable[[str], None] = print) -> dict:
    """A folder of frames, or a sonar recording (83B, ARIS, an Oculus stream, sonarnav's own),
    each frame or ping with its own geometry."""
    if Path(folder).is_file():
        return segment_recording(folder, out, params, zones, overlays, say)
    frames = list_frames(folder)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if overlays:
        (out / "overlays").mkdir(exist_ok=True)
    segment = FrameSegmenter(frames, layout, params)
    transposed = layout.polar == "ranges"  # the frame's own pixels are (sample, beam)
    rows_written = 0
    seen = set()
    zone_texts = []
    with open(out / "detections.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(CSV_FIELDS)
        for i, path in enumerate(frames):
            image = read_frame(path, layout)
            geometry, detections, zone_text = segment(path, image, None, zones)
            if image.shape not in seen:
                seen.add(image.shape)
                say(f"  frames of {image.shape[1]}x{image.shape[0]} px: {geometry.describe()}; {zone_text}")
                zone_texts.append(zone_text)
            for d in detections:
                w.writerow(detection_row(path.name, d, geometry, transposed))
                rows_written += 1
            if overlays:
                cv2.imwrite(str(out / "overlays" / path.name), draw(image, geometry, detections, transposed))
            if (i + 1) % 100 == 0:
                say(f"  {i + 1}/{len(frames)} frames, {rows_written} detections")
    return {"frames": len(frames), "detections": rows_written, "csv": str(out / "detections.csv"),
            "geometry": "; ".join(g.describe() for g in segment.sizes()), "zone": "; ".join(zone_texts)}


def segment_recording(path: str | Path, out: str | Path, params: SegmentationParams, zones: ZoneChoice = ZoneChoice(),
                      overlays: bool = False, say: Callable[[str], None] = print) -> dict:
    """A sonar recording's pings, each with the geometry it carries (beams' bearings, start
    range, range resolution), as the segmentation service sees them; overlays are the pings as
    beams x samples (rows the beams, port first)."""
    from ..field.recorder import RecordingError, read_pings

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if overlays:
        (out / "overlays").mkdir(exist_ok=True)
    by_geometry: dict[tuple, tuple] = {}
    rows_written = pings = 0
    zone_texts = []
    try:
        with open(out / "detections.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(CSV_FIELDS)
            for _, ping in read_pings(path):
                image = ping.intensities
                key = (image.shape, ping.beam_angles_rad.tobytes(), ping.start_range_m, ping.range_resolution_m)
                if key not in by_geometry:
                    geometry = PolarFrame(image.shape, ping.beam_angles_rad.astype(np.float64), ping.max_range_m,
                                          ping.start_range_m, ping.range_resolution_m)
                    radius, text = zones.for_frames(geometry)
                    by_geometry[key] = (geometry, Segmenter(geometry.fan, params), radius)
                    say(f"  pings of {image.shape[0]} beams x {image.shape[1]} samples: {geometry.describe()}; {text}")
                    zone_texts.append(text)
                geometry, segmenter, radius = by_geometry[key]
                detections, _ = segmenter.segment_ping(image, ping.beam_angles_rad, ping.start_range_m,
                                                       ping.range_resolution_m, radius)
                name = f"ping_{pings:06d}"
                for d in detections:
                    w.writerow(detection_row(name, d, geometry))
                    rows_written += 1
                if overlays:
                    cv2.imwrite(str(out / "overlays" / f"{name}.png"), draw(image, geometry, detections))
                pings += 1
                if pings % 100 == 0:
                    say(f"  {pings} pings, {rows_written} detections")
    except RecordingError as exc:
        raise FramesError(str(exc)) from None
    return {"frames": pings, "detections": rows_written, "csv": str(out / "detections.csv"),
            "geometry": "; ".join(g.describe() for g, _, _ in by_geometry.values()), "zone": "; ".join(zone_texts)}


def detection_row(name: str, d, geometry, transposed: bool = False) -> list:
    row, col = geometry.to_image(np.asarray(d.center_m))
    height, width = extent_px(geometry, d.center_m, d.semi_axes_m, d.orientation_rad)
    if transposed:
        row, col, height, width = col, row, width, height
    x, y = d.center_m
    return [name, d.shape, f"{x:.3f}", f"{y:.3f}", f"{math.hypot(x, y):.3f}", f"{math.degrees(math.atan2(x, y)):.2f}",
            f"{d.semi_axes_m[0]:.3f}", f"{d.semi_axes_m[1]:.3f}", f"{d.orientation_rad:.4f}",
            f"{d.protection_semi_axes_m[0]:.3f}", f"{d.protection_semi_axes_m[1]:.3f}", f"{row:.1f}", f"{col:.1f}",
            f"{height:.1f}", f"{width:.1f}", d.area_px, f"{d.mean_intensity:.1f}"]


def draw(image: np.ndarray, geometry, detections, transposed: bool = False) -> np.ndarray:
    """The frame as it came, each obstacle (red) and its protection zone (green) on it."""
    img = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for d in detections:
        for axes, colour in ((d.semi_axes_m, (0, 0, 255)), (d.protection_semi_axes_m, (0, 200, 0))):
            rc = ellipse_in_image(geometry, d.center_m, axes, d.orientation_rad)
            cv2.polylines(img, [np.round(rc[:, ::-1]).astype(np.int32)], True, colour, 1)
    return np.ascontiguousarray(img.transpose(1, 0, 2)) if transposed else img
