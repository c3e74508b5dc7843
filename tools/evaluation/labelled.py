"""Labelled sets of sonar frames, in the common format of published FLS data sets: a folder of
grey-level PNG frames and a folder of PNG label masks of the same names (one value per class,
0 the background).

`sonarnav export frames SCENARIO --out DIR` writes the simulator's pings as such a set: each
ping scan-converted into sonarnav's fan, and its mask drawn from the simulated world's truth
(the footprint of every obstacle the sonar can see, class 1, clipped to the fan's sector and
range; through the realistic model, one mostly in another's shadow is left out; and class 2,
the part of each wall that echoes: its solid within a pulse behind the face each bearing
meets first, all of it in the clean model).

`sonarnav eval frames FOLDER --masks MASKS --out DIR` scores sonarnav's segmentation on such a
set. An object is a connected region of one class in a mask. It is found when a detection's
centre falls on it (or within `tolerance_m` of it: a sonar sees an object's near face, and the
labels of real sets outline what the labeller saw); a detection whose centre falls on no object
is a false alarm. Reported: recall per class, false alarms per frame, precision, and the pixel
IoU of the detected shapes against the objects, with examples drawn.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ...services.shared.fan import FanGeometry, ScanConverter
from ...services.shared.geometry import world_to_vehicle
from ...services.segmentation.core import SegmentationParams, Segmenter
from ...services.segmentation.frames import ellipse_in_image
from ...services.shared import walls as walls_mod
from ...services.sonar.core import first_hits
from . import frames as frames_mod
from ..running import inproc
from ..running import scenario as scenario_mod

OBSTACLE_CLASS = 1
WALL_CLASS = 2
CLASS_NAMES = {OBSTACLE_CLASS: "obstacle", WALL_CLASS: "wall"}
GRAZING_DEG = 75.0  # a face met further than this from its normal is not labelled: its echo is lost
MIN_WALL_PX = 12  # a wall's visible part smaller than this is not labelled (the segmentation's min_area_px)
EXAMPLES = 8  # frames drawn in the report, the worst first


# --- export -------------------------------------------------------------------------------

def _pixels_over(geometry: FanGeometry, lo_xy, hi_xy):
    """The image's pixels over a vehicle-frame box, (rows, cols, their centres' x, y), or None
    when the box is off the image."""
    (r0, c0), (r1, c1) = geometry.vehicle_to_pixel(np.array([[lo_xy[0], hi_xy[1]], [hi_xy[0], lo_xy[1]]]))
    rows = np.arange(max(0, math.floor(r0)), min(geometry.rows, math.ceil(r1) + 1))
    cols = np.arange(max(0, math.floor(c0)), min(geometry.cols, math.ceil(c1) + 1))
    if not len(rows) or not len(cols):
        return None
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    return rr, cc, geometry.pixel_to_vehicle(np.stack([rr, cc], axis=-1))


def obstacle_mask(geometry: FanGeometry, obstacles_vehicle) -> np.ndarray:
    """Class OBSTACLE_CLASS where a pixel's centre lies on an obstacle (vehicle-frame x, y,
    radius), inside the fan."""
    mask = np.zeros(geometry.shape, np.uint8)
    for x, y, radius in obstacles_vehicle:
        over = _pixels_over(geometry, (x - radius, y - radius), (x + radius, y + radius))
        if over is None:
            continue
        rr, cc, xy = over
        on = np.hypot(xy[..., 0] - x, xy[..., 1] - y) <= radius
        mask[rr[on], cc[on]] = OBSTACLE_CLASS
    return mask * geometry.mask


def wall_mask(geometry: FanGeometry, walls_local, obstacles_vehicle, echo_depth_m: float | None,
              rays: int = 2000) -> np.ndarray:
    """Class WALL_CLASS on what the sonar sees of each wall (wall, its vertices in the vehicle
    frame): the wall's solid, inside the fan, no deeper than `echo_depth_m` behind the first
    surface its bearing meets, and only where that surface is met within GRAZING_DEG of its
    normal (a wall's far side, the part in another's shadow and a face along the beam send
    nothing back: a quay alongside is met at grazing incidence); `echo_depth_m` None: all
    of it (the clean model draws it filled)."""
    mask = np.zeros(geometry.shape, np.uint8)
    if not walls_local:
        return mask
    half = geometry.half_angle_rad
    angles = np.linspace(-half, half, rays)
    nearest, cos_inc = first_hits(angles, obstacles_vehicle, walls=walls_local)
    faces_the_sonar = cos_inc >= math.cos(math.radians(GRAZING_DEG))
    for wall, pts in walls_local:
        over = _pixels_over(geometry, pts.min(axis=0) - wall.half_width_m, pts.max(axis=0) + wall.half_width_m)
        if over is None:
            continue
        rr, cc, xy = over
        on = walls_mod.solid(xy, wall, pts)
        if echo_depth_m is not None:
            ray = np.clip(np.round((np.arctan2(xy[..., 0], xy[..., 1]) + half) / (2 * half) * (rays - 1)), 0, rays - 1)
            ray = ray.astype(int)
            on &= (np.hypot(xy[..., 0], xy[..., 1]) <= nearest[ray] + echo_depth_m) & faces_the_sonar[ray]
        mask[rr[on], cc[on]] = WALL_CLASS
    mask *= geometry.mask
    # slivers a few pixels in size, where a face at grazing incidence breaks up between rays,
    # are more than a labeller would draw, and more than an echo could show
    for sliver in objects_of_class(mask, WALL_CLASS):
        if sliver.sum() < MIN_WALL_PX:
            mask[sliver] = 0
    return mask


def visible(obstacles_vehicle, sector_rad: float, max_range_m: float, rays: int = 1000,
            least_seen: float = 0.5, walls_local=()) -> list:
    """The obstacles the sonar can see: of the rays across the sector that meet one within
    range, at least `least_seen` of them meet it first (walls hide them too). One mostly
    hidden in the shadow of a nearer one is not labelled, as a labeller would not see it."""
    angles = np.linspace(-sector_rad / 2, sector_rad / 2, rays)
    nearest, _ = first_hits(angles, obstacles_vehicle, walls=walls_local)
    seen = []
    for obstacle in obstacles_vehicle:
        own, _ = first_hits(angles, [obstacle])
        meets = own <= max_range_m
        if meets.any() and np.mean(own[meets] <= nearest[meets] + 1e-9) >= least_seen:
            seen.append(obstacle)
    return seen


def export_frames(sc: scenario_mod.Scenario, out: str | Path, every: int = 5, max_frames: int | None = None,
                  time_limit_s: float | None = None, polar: bool = False, say: Callable[[str], None] = print) -> dict:
    """Runs the scenario in-process and writes every `every`-th ping as out/frames/NNNNNN.png,
    its mask as out/masks/NNNNNN.png, out/geometry.json (the fan, as `segment` and `eval
    frames` take it) and out/poses.csv (each frame's true pose, for persistence in the world).
    `polar`: the pings as the sonar made them, beams x samples (each row a beam, port first), and
    their masks sampled from the fan's at each sample's centre: what the segmentation service
    sees, and where it tells the seabed from what stands up from it."""
    if every < 1:
        raise frames_mod.FramesError(f"--every must be at least 1, not {every}")
    out = Path(out)
    (out / "frames").mkdir(parents=True, exist_ok=True)
    (out / "masks").mkdir(exist_ok=True)
    sonar = sc.sonar
    geometry = FanGeometry(max_range_m=sonar.max_range_m, half_angle_rad=sonar.sector_rad / 2)
    convert = ScanConverter(geometry)
    state = {"truth": None, "pings": 0, "written": 0, "objects": 0}
    sample_pixel = None  # polar: each sample's fan pixel (row, col)
    poses = [("frame", "stamp_s", "x_m", "y_m", "heading_rad")]  # the true pose of each frame

    def on_truth(msg):
        state["truth"] = msg

    def on_ping(msg):
        state["pings"] += 1
        t = state["truth"]
        if t is None or (state["pings"] - 1) % every or (max_frames is not None and state["written"] >= max_frames):
            return
        fan = convert(msg.intensities, msg.beam_angles_rad, 0.0, msg.range_resolution_m)
        position = np.array([t.x_m, t.y_m])
        local = [(*world_to_vehicle(np.array([o.x_m, o.y_m]), position, t.heading_rad), o.radius_m)
                 for o in t.obstacles]
        walls_local = [(w, world_to_vehicle(w.array(), position, t.heading_rad)) for w in sc.walls]
        clean = sonar.model == "clean"  # the paper's clean model draws everything, shadows or not
        walls = wall_mask(geometry, walls_local, local, None if clean else sonar.pulse_length_m)
        if not clean:
            local = visible(local, sonar.sector_rad, sonar.max_range_m, walls_local=walls_local)
        mask = obstacle_mask(geometry, local)
        mask = np.where(mask > 0, mask, walls)
        name = f"{msg.ping_number:06d}.png"
        if polar:
            nonlocal sample_pixel
            if sample_pixel is None:
                n_beams, n_bins = msg.intensities.shape
                ranges = (np.arange(n_bins) + 0.5) * msg.range_resolution_m
                angles = np.asarray(msg.beam_angles_rad, float)[:, None]
                xy = np.stack([ranges[None, :] * np.sin(angles), ranges[None, :] * np.cos(angles)], axis=-1)
                rc = np.rint(geometry.vehicle_to_pixel(xy)).astype(int)
                sample_pixel = (np.clip(rc[..., 0], 0, geometry.rows - 1), np.clip(rc[..., 1], 0, geometry.cols - 1))
            mask = mask[sample_pixel]
            # an object smaller than a sample may fall between samples' centres: the labeller sees none
            cv2.imwrite(str(out / "frames" / name), msg.intensities)
        else:
            cv2.imwrite(str(out / "frames" / name), fan)
        cv2.imwrite(str(out / "masks" / name), mask)
        poses.append((name, f"{msg.stamp_s:.3f}", f"{t.x_m:.4f}", f"{t.y_m:.4f}", f"{t.heading_rad:.6f}"))
        state["written"] += 1
        state["objects"] += count_objects(mask)
        if state["written"] % 50 == 0:
            say(f"  {state['written']} frames written (t = {t.stamp_s:.0f} s)")

    run = inproc.run(sc, time_limit_s=time_limit_s,
                     taps={"sim/truth": on_truth, "sensors/sonar/ping": on_ping},
                     stop_when=lambda: max_frames is not None and state["written"] >= max_frames)
    if not state["written"]:
        raise frames_mod.FramesError(f"{sc.name}: no pings were made")
    layout = {"sector_deg": round(math.degrees(sonar.sector_rad), 6), "range_m": sonar.max_range_m,
              "resolution_m": geometry.resolution_m,
              "classes": {str(k): v for k, v in CLASS_NAMES.items() if k == OBSTACLE_CLASS or sc.walls}}
    if polar:
        layout.update(polar="beams", beam_angles_deg=[round(float(a), 6) for a in np.degrees(sonar.beam_angles_rad)])
    (out / "geometry.json").write_text(json.dumps(layout, indent=1) + "\n")
    (out / "poses.csv").write_text("".join(",".join(row) + "\n" for row in poses))
    (out / "masks" / "classes.txt").write_text("".join(f"{k} {v}\n" for k, v in layout["classes"].items()))
    return {"frames": state["written"], "objects": state["objects"], "pings": state["pings"],
            "outcome": run.result["outcome"], "layout": layout}


def count_objects(mask: np.ndarray) -> int:
    return sum(len(objects_of_class(mask, value)) for value in np.unique(mask) if value)


# --- evaluation ---------------------------------------------------------------------------

def objects_of_class(mask: np.ndarray, value: int) -> list[np.ndarray]:
    """Each connected region (8-connected) of one class: its pixels as a boolean image."""
    n, labels = cv2.connectedComponents((mask == value).astype(np.uint8), connectivity=8)
    return [labels == i for i in range(1, n)]


def read_classes(masks: Path) -> dict[int, str]:
    """masks/classes.txt, if there: `VALUE NAME` per line."""
    path = masks / "classes.txt"
    names = {}
    if path.exists():
        for line in path.read_text().splitlines():
            parts = line.split("#")[0].split(None, 1)
            if len(parts) == 2 and parts[0].isdigit():
                names[int(parts[0])] = parts[1].strip()
    return names


RANGE_BANDS_M = (10.0, 20.0, 30.0)  # recall is also given by range, to each of these


@dataclass
class ClassTally:
    objects: int = 0
    found: int = 0
    whole: int = 0  # objects wholly inside the sector and window (none of them on the fan's edge)
    whole_found: int = 0
    by_band: dict = field(default_factory=dict)  # upper edge of the band -> [objects, found]

    @property
    def recall(self) -> float:
        return self.found / self.objects if self.objects else math.nan

    def add(self, found: bool, whole: bool, range_m: float) -> None:
        self.objects += 1
        self.found += found
        self.whole += whole
        self.whole_found += found and whole
        band = next((b for b in RANGE_BANDS_M if range_m <= b), math.inf)
        counts = self.by_band.setdefault(band, [0, 0])
        counts[0] += 1
        counts[1] += found


def fan_edge(geometry, shape) -> np.ndarray:
    """The pixels of a frame within two pixels of the fan's edge (its sides and arcs): an
    object touching them is cut by the sector or the window."""
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    xy = geometry.to_vehicle(np.stack([rows, cols], axis=-1).astype(float))
    fan = geometry.fan
    rng = np.hypot(xy[..., 0], xy[..., 1])
    inside = ((rng <= fan.max_range_m) & (rng >= geometry.min_range_m)
              & (np.abs(np.arctan2(xy[..., 0], xy[..., 1])) <= fan.half_angle_rad)).astype(np.uint8)
    ring = cv2.dilate(1 - inside, np.ones((5, 5), np.uint8)) > 0
    return ring | (cv2.dilate(inside, np.ones((5, 5), np.uint8)) == 0)


@dataclass
class FrameScore:
    name: str
    objects: int
    missed: list = field(default_factory=list)  # boolean images of the objects not found
    false_alarms: list = field(default_factory=list)  # the detections on nothing
    scored: list = field(default_factory=list)  # the detections within the scored range
    detections: int = 0


def score_frame(name, detections, mask, geometry, tolerance_px: float, by_class: dict[int, ClassTally],
                within_m: float | None, edge: np.ndarray | None = None) -> tuple[FrameScore, int, int]:
    """Matches one frame's detections to its mask's objects; returns the frame's score and the
    intersection and union (pixels) of the detected shapes with the objects."""
    h, w = mask.shape
    if within_m is not None:
        detections = [d for d in detections if math.hypot(*d.center_m) <= within_m]
    centres = [geometry.to_image(np.asarray(d.center_m)) for d in detections]
    on_detection = np.zeros((h, w), bool)
    for d in detections:
        outline = ellipse_in_image(geometry, d.center_m, d.semi_axes_m, d.orientation_rad)
        shape = np.zeros((h, w), np.uint8)
        cv2.fillPoly(shape, [np.round(outline[:, ::-1]).astype(np.int32)], 1)
        on_detection |= shape > 0
    kernel = None
    if tolerance_px >= 1:
        k = 2 * int(round(tolerance_px)) + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    score = FrameScore(name, 0, detections=len(detections), scored=list(detections))
    matched = [False] * len(detections)
    objects_px = np.zeros((h, w), bool)
    for value in (int(v) for v in np.unique(mask) if v):
        tally = by_class.setdefault(value, ClassTally())
        for obj in objects_of_class(mask, value):
            ys, xs = np.nonzero(obj)
            range_m = float(np.hypot(*geometry.to_vehicle(np.array([ys.mean(), xs.mean()]))))
            if within_m is not None and range_m > within_m:
                continue
            objects_px |= obj
            reach = cv2.dilate(obj.astype(np.uint8), kernel) > 0 if kernel is not None else obj
            hit = False
            for i, (row, col) in enumerate(centres):
                r, c = int(round(row)), int(round(col))
                if 0 <= r < h and 0 <= c < w and reach[r, c]:
                    matched[i] = hit = True
            tally.add(hit, edge is None or not edge[ys, xs].any(), range_m)
            score.objects += 1
            if not hit:
                score.missed.append(obj)
    score.false_alarms = [d for d, m in zip(detections, matched) if not m]
    return score, int((on_detection & objects_px).sum()), int((on_detection | objects_px).sum())


@dataclass(frozen=True)
class Persistence:
    """The planner's persistence filter, run over a sequence of frames: a detection counts once
    its track has been seen in `hits` of the last `of` frames that had it in view, or at once
    within `one_ping_within_m`. Tracks live in the world frame when the frames' poses are known,
    else in the sonar's (a sonar moving slowly between frames)."""

    hits: int = 3
    of: int = 5
    one_ping_within_m: float = 5.0
    frame_period_s: float = 0.1  # without poses, the time between frames


class PersistenceFilter:
    def __init__(self, persistence: Persistence, fan):
        from ...services.tracking.core import Tracker, TrackerParams

        self.p = persistence
        self.fan = fan
        self.tracker = Tracker(TrackerParams(persist_hits=persistence.hits, persist_of=persistence.of))

    def __call__(self, detections, t: float, pose: tuple[float, float, float] | None) -> list:
        from ...services.shared.geometry import vehicle_to_world
        from ...services.tracking.core import Measurement, to_avoid

        position, heading = (np.array(pose[:2]), pose[2]) if pose else (np.zeros(2), 0.0)
        meas = [Measurement(tuple(vehicle_to_world(np.asarray(d.center_m), position, heading)), d.semi_axes_m,
                            d.protection_semi_axes_m, d.orientation_rad + heading) for d in detections]
        tracks = self.tracker.update(meas, t, lambda xy: self.fan.contains(world_to_vehicle(xy, position, heading)))
        within = self.p.one_ping_within_m
        return [d for d, tr in zip(detections, tracks) if to_avoid(tr, math.hypot(*d.center_m), within)]


def read_poses(path: str | Path) -> dict[str, tuple[float, float, float, float]]:
    """poses.csv (as `export frames` writes it): frame, stamp_s, x_m, y_m, heading_rad."""
    import csv

    poses = {}
    with open(path, newline="") as f:
        for n, row in enumerate(csv.DictReader(f), 2):
            try:
                poses[row["frame"]] = (float(row["stamp_s"]), float(row["x_m"]), float(row["y_m"]),
                                       float(row["heading_rad"]))
            except (KeyError, TypeError, ValueError):
                raise frames_mod.FramesError(f"{path}:{n}: needs frame, stamp_s, x_m, y_m, heading_rad") from None
    return poses


def yolo_mask(path: Path, shape: tuple[int, int]) -> np.ndarray:
    """A YOLO label file (`class cx cy w h` per line, normalised to the image) as a mask of the
    image's `shape`: each box filled with its class + 1 (0 stays the background), clipped to the
    image (boxes may run past its edge)."""
    h, w = shape
    mask = np.zeros(shape, np.uint8)
    for n, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split("#")[0].split()
        if not parts:
            continue
        try:
            cls, cx, cy, bw, bh = int(parts[0]), *(float(v) for v in parts[1:5])
            if len(parts) != 5 or not 0 <= cls < 255 or min(bw, bh) < 0:
                raise ValueError
        except ValueError:
            raise frames_mod.FramesError(f"{path}:{n}: not a YOLO box (class cx cy w h, normalised): "
                                         f"{line.strip()!r}") from None
        r0, r1 = int(math.floor((cy - bh / 2) * h)), int(math.ceil((cy + bh / 2) * h))
        c0, c1 = int(math.floor((cx - bw / 2) * w)), int(math.ceil((cx + bw / 2) * w))
        mask[max(0, r0):max(0, min(h, r1)), max(0, c0):max(0, min(w, c1))] = cls + 1
    return mask


def _label_of(masks: Path, frame: Path) -> tuple[Path, str] | None:
    """The frame's label: a PNG mask of its name, or a YOLO box file of its stem."""
    for candidate, kind in ((masks / frame.name, "mask"), (masks / f"{frame.stem}.txt", "yolo")):
        if candidate.exists():
            return candidate, kind
    return None


def eval_frames(folder: str | Path, masks: str | Path, layout, out: str | Path, params: SegmentationParams,
                tolerance_m: float = 0.2, within_m: float | None = None,
                zones: frames_mod.ZoneChoice = frames_mod.ZoneChoice(), persistence: Persistence | None = None,
                poses: dict | None = None, say: Callable[[str], None] = print) -> dict:
    """Scores the segmentation on labelled frames: PNG masks (one value per class) or YOLO box
    files (`class cx cy w h`, the common format of published FLS sets; class c scored as c + 1),
    in `masks`, named as the frames. Frames of different sizes each have their geometry."""
    frames = frames_mod.list_frames(folder)
    masks = Path(masks)
    if not masks.is_dir():
        raise frames_mod.FramesError(f"{masks}: not a folder of masks or YOLO labels")
    labels = {p: _label_of(masks, p) for p in frames}
    missing = [p.name for p, label in labels.items() if label is None]
    if missing:
        raise frames_mod.FramesError(f"{len(missing)} frame(s) have no mask of the same name nor a YOLO .txt of the "
                                     f"same stem in {masks}, e.g. {missing[0]}")
    transposed = layout.polar == "ranges"  # frame and mask are (sample, beam): turned as segment turns them
    segment = frames_mod.FrameSegmenter(frames, layout, params)
    if poses is not None:
        unposed = [p.name for p in frames if p.name not in poses]
        if unposed:
            raise frames_mod.FramesError(f"{len(unposed)} frame(s) have no pose, e.g. {unposed[0]}")
    persist = None
    edges: dict[tuple, np.ndarray] = {}
    by_class: dict[int, ClassTally] = {}
    scores: list[FrameScore] = []
    zone_texts = []
    inter = union = 0
    out = Path(out)
    (out / "examples").mkdir(parents=True, exist_ok=True)
    examples = []
    for i, path in enumerate(frames):
        image = frames_mod.read_frame(path, layout)
        label, kind = labels[path]
        if kind == "yolo":
            mask = yolo_mask(label, cv2.imread(str(path), cv2.IMREAD_GRAYSCALE).shape)
        else:
            mask = cv2.imread(str(label), cv2.IMREAD_GRAYSCALE)
            if mask is None:
                raise frames_mod.FramesError(f"{label}: not a readable image")
        if transposed:
            mask = mask.T.copy()
        if mask.shape != image.shape:
            raise frames_mod.FramesError(f"{path.name}: the mask is {mask.shape[1]}x{mask.shape[0]} px, the frame "
                                         f"{image.shape[1]}x{image.shape[0]}")
        geometry, detections, zone_text = segment(path, image, None, zones)
        if image.shape not in edges:
            edges[image.shape] = fan_edge(geometry, image.shape)
            say(f"  frames of {image.shape[1]}x{image.shape[0]} px: {geometry.describe()}; {zone_text}")
            zone_texts.append(zone_text)
        if persistence is not None:
            if persist is None or persist.fan != geometry.fan:  # (a new geometry starts the tracks anew)
                persist = PersistenceFilter(persistence, geometry.fan)
            pose = poses[path.name] if poses else None
            detections = persist(detections, pose[0] if pose else i * persistence.frame_period_s,
                                 pose[1:] if pose else None)
        tolerance_px = tolerance_m / geometry.resolution_m
        score, i_px, u_px = score_frame(path.name, detections, mask, geometry, tolerance_px, by_class, within_m,
                                        edges[image.shape])
        inter, union = inter + i_px, union + u_px
        scores.append(score)
        badness = len(score.missed) + len(score.false_alarms)
        if badness:
            examples.append((badness, i, path, image, score, detections, geometry))
            examples = sorted(examples, key=lambda e: (-e[0], e[1]))[:EXAMPLES]
        if (i + 1) % 100 == 0:
            say(f"  {i + 1}/{len(frames)} frames")
    for _, _, path, image, score, detections, geometry in examples:
        drawn = draw_score(image, geometry, score, detections)
        cv2.imwrite(str(out / "examples" / f"{path.stem}.jpg"), drawn.transpose(1, 0, 2).copy() if transposed else drawn,
                    [cv2.IMWRITE_JPEG_QUALITY, 90])  # pictures to look at, a tenth of a PNG's size
    names = read_classes(masks)
    objects = sum(t.objects for t in by_class.values())
    found = sum(t.found for t in by_class.values())
    whole = sum(t.whole for t in by_class.values())
    whole_found = sum(t.whole_found for t in by_class.values())
    n_det = sum(s.detections for s in scores)
    n_fa = sum(len(s.false_alarms) for s in scores)
    on_objects = n_det - n_fa
    result = {
        "frames": len(frames), "geometry": "; ".join(g.describe() for g in segment.sizes()),
        "zone": "; ".join(dict.fromkeys(zone_texts)), "tolerance_m": tolerance_m,
        "within_m": within_m, "contrast_min": params.contrast_min,
        "persistence": None if persistence is None else
        f"{persistence.hits} of {persistence.of} frames ({'world' if poses else 'sonar'} frame), at once within "
        f"{persistence.one_ping_within_m:g} m",
        "objects": objects, "found": found, "recall": found / objects if objects else None,
        "whole_objects": whole, "whole_found": whole_found, "whole_recall": whole_found / whole if whole else None,
        "recall_by_range": {f"{lo:g}-{hi:g} m": (band[1] / band[0] if band[0] else None)
                            for lo, hi, band in _bands(by_class)},
        "recall_within_10_m": _recall_within(by_class, 10.0),
        "detections": n_det, "false_alarms": n_fa, "false_alarms_per_frame": n_fa / len(frames),
        "detections_per_found_object": on_objects / found if found else None,
        "precision": (n_det - n_fa) / n_det if n_det else None, "pixel_iou": inter / union if union else None,
        "pixel_intersection_px": inter, "pixel_union_px": union,
        "by_class": {names.get(v, str(v)): {"value": v, "objects": t.objects, "found": t.found,
                                            "recall": t.recall if t.objects else None,
                                            "whole_recall": t.whole_found / t.whole if t.whole else None}
                     for v, t in sorted(by_class.items())},
        "examples": [str(out / "examples" / f"{e[2].stem}.jpg") for e in examples],
    }
    (out / "result.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "report.md").write_text(report(result))
    return result


def _recall_within(by_class: dict[int, ClassTally], range_m: float) -> float | None:
    """Recall of the objects within `range_m` (a band edge): those the boat must not miss."""
    counts = [sum(t.by_band.get(hi, [0, 0])[k] for t in by_class.values() for hi in RANGE_BANDS_M if hi <= range_m)
              for k in (0, 1)]
    return counts[1] / counts[0] if counts[0] else None


def _bands(by_class: dict[int, ClassTally]):
    """(low, high, [objects, found]) per range band, every class together."""
    lo = 0.0
    for hi in (*RANGE_BANDS_M, math.inf):
        counts = [sum(t.by_band.get(hi, [0, 0])[k] for t in by_class.values()) for k in (0, 1)]
        if counts[0]:
            yield lo, hi, counts
        lo = hi


def draw_score(image, geometry, score: FrameScore, detections) -> np.ndarray:
    """Missed objects outlined in magenta, detections on an object in green, false alarms in red,
    detections beyond the scored range in grey, each detection's protection zone in teal."""
    img = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    for obj in score.missed:
        contours, _ = cv2.findContours(obj.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
        cv2.drawContours(img, contours, -1, (255, 0, 255), 1)
    false = {id(d) for d in score.false_alarms}
    scored = {id(d) for d in score.scored}
    for d in detections:
        colour = (0, 0, 255) if id(d) in false else (0, 200, 0) if id(d) in scored else (128, 128, 128)
        for axes, tint in ((d.semi_axes_m, colour), (d.protection_semi_axes_m, (160, 160, 0))):
            outline = ellipse_in_image(geometry, d.center_m, axes, d.orientation_rad)
            cv2.polylines(img, [np.round(outline[:, ::-1]).astype(np.int32)], True, tint, 1)
    return img


def _fmt(v, spec=".3f") -> str:
    return "–" if v is None else format(v, spec)


def report(r: dict) -> str:
    lines = ["# sonarnav eval frames", "",
             f"{r['frames']} frames; fan: {r['geometry']}; {r['zone']}. An object is found when a detection's centre falls on it "
             f"or within {r['tolerance_m']:g} m of it"
             + (f"; objects and detections beyond {r['within_m']:g} m are not scored." if r["within_m"] else ".")
             + f" Contrast test: {r['contrast_min']:g} (0: off). Persistence: {r['persistence'] or 'off'}.", "",
             "| objects | found | recall | recall within 10 m | recall, objects wholly in view | detections | "
             "false alarms per frame | detections per found object | precision | pixel IoU |",
             "|---|---|---|---|---|---|---|---|---|---|",
             f"| {r['objects']} | {r['found']} | {_fmt(r['recall'])} | {_fmt(r['recall_within_10_m'])} | "
             f"{_fmt(r['whole_recall'])} ({r['whole_objects']}) | {r['detections']} | "
             f"{r['false_alarms_per_frame']:.3f} | {_fmt(r['detections_per_found_object'], '.2f')} | "
             f"{_fmt(r['precision'])} | {_fmt(r['pixel_iou'])} |", "",
             "An object not wholly in view touches the fan's sides or arcs: the sector or the window cuts it.", "",
             "Recall by range: " + ", ".join(f"{band} {_fmt(v)}" for band, v in r["recall_by_range"].items()) + ".",
             "", "## By class", "", "| class | value | objects | found | recall | recall, wholly in view |",
             "|---|---|---|---|---|---|"]
    for name, c in r["by_class"].items():
        lines.append(f"| {name} | {c['value']} | {c['objects']} | {c['found']} | {_fmt(c['recall'])} | "
                     f"{_fmt(c['whole_recall'])} |")
    lines += ["", "## Examples", "",
              "The frames with the most misses and false alarms: missed objects outlined in magenta, detections "
              "on an object in green, false alarms in red, those beyond the scored range in grey, the protection "
              "zones in teal.", ""]
    lines += [f"![{Path(p).name}](examples/{Path(p).name})" for p in r["examples"]] or ["None: nothing missed, "
                                                                                        "no false alarm."]
    return "\n".join(lines) + "\n"


# --- the clutter study: what each filter costs in recall and gains in precision ---------------

# persistence over frames 0.5 s apart: 2 of 3 spans 1-1.5 s, as the harbour-clutter planner's 10 of
# 15 pings at 10 Hz does; a fish lives 1.5 s on average
CLUTTER_VARIANTS = (("neither", 0.0, None), ("contrast test", 3.0, None), ("persistence 2 of 3", 0.0, (2, 3)),
                    ("both", 3.0, (2, 3)))
POOLED = ("frames", "objects", "found", "whole_objects", "whole_found", "detections", "false_alarms",
          "pixel_intersection_px", "pixel_union_px")


def clutter_study(out: str | Path, scenario: str = "harbour-clutter", every: int = 5, max_frames: int = 300,
                  within_m: float = 25.0, runs: int = 3, say: Callable[[str], None] = print) -> dict:
    """Exports the scenario's pings as labelled sets, one a run (the scenario's own seed and the
    next ones: its noise, clutter and fish drawn anew), scores the segmentation on them with
    neither filter, each, and both, within `within_m` and over the whole range, and writes
    out/study.md and out/study.json (the runs pooled, and each run's recall); out/report.md and
    examples/ are those of both filters within range on the first run."""
    import tempfile

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    base = scenario_mod.load(scenario)
    seeds = [base.seed + k for k in range(runs)]
    pooled: dict[tuple[str, float | None], dict] = {}
    exported_frames = exported_objects = 0
    with tempfile.TemporaryDirectory(prefix="sonarnav-clutter-") as tmp:
        for run, seed in enumerate(seeds):
            sc = dataclasses.replace(base, seed=seed)
            where = Path(tmp) / f"set-{seed}"
            exported = export_frames(sc, where, every=every, max_frames=max_frames, polar=True, say=say)
            exported_frames += exported["frames"]
            exported_objects += exported["objects"]
            say(f"  seed {seed}: exported {exported['frames']} frames, {exported['objects']} labelled objects")
            layout = frames_mod.FrameLayout(max_range_m=exported["layout"]["range_m"], polar="beams",
                                            beam_angles_deg=tuple(exported["layout"]["beam_angles_deg"]))
            poses = read_poses(where / "poses.csv")
            for name, contrast_min, persist in CLUTTER_VARIANTS:
                for scope in (within_m, None):
                    keep = run == 0 and name == "both" and scope is not None
                    r = eval_frames(where / "frames", where / "masks", layout, out if keep else Path(tmp) / "eval",
                                    dataclasses.replace(sc.segmentation, contrast_min=contrast_min), within_m=scope,
                                    persistence=Persistence(*persist) if persist else None, poses=poses,
                                    say=lambda _: None)
                    row = pooled.setdefault((name, scope), {"variant": name, "within_m": scope, "recall_by_run": [],
                                                            **{k: 0 for k in POOLED}})
                    for k in POOLED:
                        row[k] += r[k]
                    row["recall_by_run"].append(r["recall"])
                    say(f"  seed {seed}: {name:20s} {'within %g m' % scope if scope else 'whole range':12s} recall "
                        f"{_fmt(r['recall'])}, {r['false_alarms_per_frame']:.3f} false alarms per frame")

    def ratio(row, a, b):
        return row[a] / row[b] if row[b] else None

    rows = [{**row, "recall": ratio(row, "found", "objects"), "whole_recall": ratio(row, "whole_found", "whole_objects"),
             "false_alarms_per_frame": row["false_alarms"] / row["frames"],
             "precision": (row["detections"] - row["false_alarms"]) / row["detections"] if row["detections"] else None,
             "pixel_iou": ratio(row, "pixel_intersection_px", "pixel_union_px")} for row in pooled.values()]
    result = {"scenario": scenario, "every": every, "seeds": seeds, "frames": exported_frames,
              "objects": exported_objects, "rows": rows}
    (out / "study.json").write_text(json.dumps(result, indent=1) + "\n")
    (out / "study.md").write_text(study_report(result))
    return result


def study_report(r: dict) -> str:
    seeds = ", ".join(str(s) for s in r["seeds"])
    lines = ["# What the contrast test and the persistence filter cost and gain", "",
             f"`sonarnav study clutter`: the {r['scenario']} scenario run in one process {len(r['seeds'])} times "
             f"(seeds {seeds}: its noise, clutter and fish drawn anew each time, and so the way it goes), every "
             f"{r['every']}th ping exported as a labelled frame ({r['frames']} frames, {r['objects']} labelled objects "
             "in all: the 0.5 m piles the sonar can see), and the segmentation scored on them by `sonarnav eval "
             "frames` with neither filter, each, and both. The runs are pooled (every object and frame counted "
             "once); each run's recall follows in brackets. Persistence tracks in the world frame (the frames' true "
             "poses) over these frames, 0.5 s apart (2 of 3 frames: the 1-1.5 s of the scenario's planner, 10 of 15 "
             "pings at 10 Hz); within 5 m, and in the first frame, one frame is enough. [report.md](report.md) is the "
             f"full report of both filters within range on the first run (seed {r['seeds'][0]}), with the worst frames "
             "drawn.", "",
             "| filters | scored | recall (each run) | recall, wholly in view | false alarms per frame | precision | "
             "pixel IoU |",
             "|---|---|---|---|---|---|---|"]
    for row in r["rows"]:
        scope = f"within {row['within_m']:g} m" if row["within_m"] else "whole range"
        each = ", ".join(_fmt(v) for v in row["recall_by_run"])
        lines.append(f"| {row['variant']} | {scope} | {_fmt(row['recall'])} ({each}) | {_fmt(row['whole_recall'])} | "
                     f"{row['false_alarms_per_frame']:.3f} | {_fmt(row['precision'])} | {_fmt(row['pixel_iou'])} |")
    lines += ["", "An object not wholly in view touches the fan's sides or arcs: the sector or the window cuts it."]
    return "\n".join(lines) + "\n"
