"""Labelled frame sets: `sonarnav export frames` writes them from the simulator, `sonarnav eval
frames` scores the segmentation on them (or on any sonar's set) object by object."""

import json
import math
import subprocess
import sys

import cv2
import numpy as np

from sonarnav.services.segmentation.core import SegmentationParams
from sonarnav.services.segmentation.frames import CartesianFan
from sonarnav.tools.evaluation import labelled
from sonarnav.tools.evaluation.frames import FrameLayout, FramesError

SHAPE, APEX, RES = (320, 180), (400.0, 89.5), 0.025  # an ARIS-like fan, its apex below the image
FAN = CartesianFan(SHAPE, 30.0, 10.0, 2.25, APEX[0], APEX[1], RES)
LAYOUT = FrameLayout(sector_deg=30.0, max_range_m=10.0, min_range_m=2.25, apex_px=APEX, resolution_m=RES)


def labelled_frame(seed, echoes, labels):
    """A speckled fan with bright discs at `echoes` and label discs at `labels`, each (x, y,
    radius px, class) in metres and pixels."""
    rows, cols = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    xy = FAN.to_vehicle(np.stack([rows, cols], axis=-1))
    rng_m, bearing = np.hypot(xy[..., 0], xy[..., 1]), np.degrees(np.arctan2(xy[..., 0], xy[..., 1]))
    inside = (rng_m >= 2.25) & (rng_m <= 10.0) & (np.abs(bearing) <= 15.0)
    image = (np.random.default_rng(seed).integers(5, 50, SHAPE) * inside).astype(np.uint8)
    mask = np.zeros(SHAPE, np.uint8)
    for target, value in ((echoes, 230), (labels, None)):
        for x, y, radius_px, cls in target:
            row, col = FAN.to_image(np.array([x, y]))
            cv2.circle(image if value else mask, (int(round(col)), int(round(row))), radius_px, value or cls, -1)
    return image, mask


def write_set(folder, frames):
    (folder / "frames").mkdir(parents=True)
    (folder / "masks").mkdir()
    for i, (image, mask) in enumerate(frames):
        cv2.imwrite(str(folder / "frames" / f"{i:03d}.png"), image)
        cv2.imwrite(str(folder / "masks" / f"{i:03d}.png"), mask)


def test_objects_found_missed_and_false_alarms_are_counted_per_class(tmp_path):
    # per frame: a can (class 2) and a tyre (class 5) that echo, a bottle (class 2) that does
    # not, and an echo on nothing
    echoes = [(-0.5, 4.0, 6, 0), (0.6, 7.0, 8, 0), (0.0, 9.0, 6, 0)]
    labels = [(-0.5, 4.0, 6, 2), (0.6, 7.0, 8, 5), (0.3, 5.5, 5, 2)]
    write_set(tmp_path, [labelled_frame(s, echoes, labels) for s in range(3)])
    (tmp_path / "masks" / "classes.txt").write_text("# value name\n2 can\n5 tyre\n")
    r = labelled.eval_frames(tmp_path / "frames", tmp_path / "masks", LAYOUT, tmp_path / "ev", SegmentationParams(),
                             say=lambda _: None)
    assert r["objects"] == 9 and r["found"] == 6 and abs(r["recall"] - 2 / 3) < 1e-9
    assert r["by_class"]["can"] == {"value": 2, "objects": 6, "found": 3, "recall": 0.5, "whole_recall": 0.5}
    assert r["whole_objects"] == 9 and r["recall_by_range"] == {"0-10 m": 2 / 3}
    assert r["by_class"]["tyre"]["recall"] == 1.0
    assert r["detections"] == 9 and r["false_alarms"] == 3 and r["false_alarms_per_frame"] == 1.0
    assert abs(r["precision"] - 2 / 3) < 1e-9
    assert 0.2 < r["pixel_iou"] < 0.9  # the shapes overlap the objects, not all of them (a bottle missed)
    assert len(r["examples"]) == 3 and all(cv2.imread(p).shape[:2] == SHAPE for p in r["examples"])
    assert "| can | 2 | 6 | 3 | 0.500 |" in (tmp_path / "ev" / "report.md").read_text()
    # within 8 m: the far echo (9 m) is no longer scored, nor is any object beyond
    r = labelled.eval_frames(tmp_path / "frames", tmp_path / "masks", LAYOUT, tmp_path / "ev8", SegmentationParams(),
                             within_m=8.0, say=lambda _: None)
    assert r["false_alarms"] == 0 and r["objects"] == 9 and r["precision"] == 1.0


def test_an_object_cut_by_the_fans_edge_is_scored_apart(tmp_path):
    # a tyre half outside the sector (bearing 15 deg at 6 m) and a can wholly inside, both echoing
    edge_xy = (6.0 * math.sin(math.radians(15.0)), 6.0 * math.cos(math.radians(15.0)))
    echoes = [(0.0, 5.0, 6, 0)]
    labels = [(0.0, 5.0, 6, 2), (*edge_xy, 8, 5)]
    write_set(tmp_path, [labelled_frame(0, echoes, labels)])
    r = labelled.eval_frames(tmp_path / "frames", tmp_path / "masks", LAYOUT, tmp_path / "ev", SegmentationParams(),
                             say=lambda _: None)
    assert r["objects"] == 2 and r["found"] == 1 and r["whole_objects"] == 1 and r["whole_recall"] == 1.0


def test_a_frame_without_its_mask_is_named(tmp_path):
    write_set(tmp_path, [labelled_frame(0, [], []), labelled_frame(1, [], [])])
    (tmp_path / "masks" / "001.png").unlink()
    try:
        labelled.eval_frames(tmp_path / "frames", tmp_path / "masks", LAYOUT, tmp_path / "ev", SegmentationParams(),
                             say=lambda _: None)
    except FramesError as exc:
        assert "1 frame(s) have no mask" in str(exc) and "001.png" in str(exc)
    else:
        raise AssertionError("a missing mask went unnoticed")


def test_an_obstacle_in_anothers_shadow_is_not_labelled():
    near, hidden, aside = (0.0, 5.0, 0.6), (0.0, 10.0, 0.4), (4.0, 10.0, 0.4)
    assert labelled.visible([near, hidden, aside], np.radians(120.0), 30.0) == [near, aside]
    assert labelled.visible([(0.0, 35.0, 0.5)], np.radians(120.0), 30.0) == []  # beyond the range


def test_the_simulators_pings_exported_as_a_labelled_set_score_back(tmp_path):
    out = tmp_path / "set"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "export", "frames", "paper-multi", "--out",
                           str(out), "--every", "20", "--max-frames", "6"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "6 frames of" in proc.stdout and "sonarnav eval frames" in proc.stdout
    poses = labelled.read_poses(out / "poses.csv")
    assert len(poses) == 6 and all(abs(x) < 5 and -1 < y < 30 for _, x, y, _ in poses.values())
    geometry = json.loads((out / "geometry.json").read_text())
    assert geometry["sector_deg"] == 120.0 and geometry["range_m"] == 30.0
    names = sorted(p.name for p in (out / "frames").iterdir())
    assert len(names) == 6 and names == sorted(p.name for p in (out / "masks").glob("*.png"))
    fan = cv2.imread(str(out / "frames" / names[0]), cv2.IMREAD_GRAYSCALE)
    mask = cv2.imread(str(out / "masks" / names[0]), cv2.IMREAD_GRAYSCALE)
    assert fan.shape == mask.shape == (500, 866) and set(np.unique(mask)) == {0, 1}
    assert fan[mask > 0].mean() > 4 * fan[mask == 0].mean()  # the labels lie on the echoes
    ev = tmp_path / "ev"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "eval", "frames", str(out / "frames"),
                           "--masks", str(out / "masks"), "--out", str(ev), "--sector-deg", "120", "--range-m", "30"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    r = json.loads((ev / "result.json").read_text())
    assert r["objects"] >= 6 and r["recall"] == 1.0 and r["false_alarms"] == 0, r
    assert r["by_class"]["obstacle"]["objects"] == r["objects"]


def test_persistence_over_frames_drops_what_is_seen_once_and_keeps_what_stays(tmp_path):
    """A fish at 8 m in one frame of five, a can in all of them but the first: with 2 of 3 the
    fish is no false alarm and the can is found from its second frame; a fish within 5 m counts
    at once. (What the first frame sees counts at once: it has nothing to persist against.)"""
    can = (0.0, 7.0, 6, 2)
    frames = [labelled_frame(0, [], [])]
    for k in range(1, 5):
        echoes = [can[:3] + (0,)]
        if k == 2:
            echoes.append((0.6, 8.5, 4, 0))  # the fish, not labelled
        if k == 3:
            echoes.append((-0.4, 4.0, 4, 0))  # a close one: one frame is enough to avoid it
        frames.append(labelled_frame(k, echoes, [can]))
    write_set(tmp_path, frames)
    plain = labelled.eval_frames(tmp_path / "frames", tmp_path / "masks", LAYOUT, tmp_path / "a", SegmentationParams(),
                                 say=lambda _: None)
    assert plain["found"] == 4 and plain["false_alarms"] == 2
    kept = labelled.eval_frames(tmp_path / "frames", tmp_path / "masks", LAYOUT, tmp_path / "b", SegmentationParams(),
                                persistence=labelled.Persistence(2, 3), say=lambda _: None)
    assert kept["found"] == 3 and kept["false_alarms"] == 1  # the can's first frame waits; the close fish stays
    assert kept["persistence"] == "2 of 3 frames (sonar frame), at once within 5 m"
    # in the world frame, from the poses (the sonar held still)
    poses = {f"{k:03d}.png": (0.1 * k, 0.0, 0.0, 0.0) for k in range(5)}
    world = labelled.eval_frames(tmp_path / "frames", tmp_path / "masks", LAYOUT, tmp_path / "c", SegmentationParams(),
                                 persistence=labelled.Persistence(2, 3), poses=poses, say=lambda _: None)
    assert world["found"] == 3 and "world frame" in world["persistence"]
    del poses["004.png"]
    try:
        labelled.eval_frames(tmp_path / "frames", tmp_path / "masks", LAYOUT, tmp_path / "d", SegmentationParams(),
                             persistence=labelled.Persistence(2, 3), poses=poses, say=lambda _: None)
    except FramesError as exc:
        assert "1 frame(s) have no pose" in str(exc)
    else:
        raise AssertionError("a frame without its pose went unnoticed")


def test_the_clutter_study_scores_each_filter_on_the_same_frames(tmp_path):
    r = labelled.clutter_study(tmp_path, max_frames=12, runs=2, say=lambda _: None)
    rows = {(row["variant"], row["within_m"]): row for row in r["rows"]}
    assert len(rows) == 8 and r["frames"] == 24 and r["seeds"] == [5, 6]
    for row in rows.values():  # the two runs pooled: every object and frame counted once
        assert row["frames"] == 24
        if row["within_m"] is None:
            assert row["objects"] == r["objects"]
        assert len(row["recall_by_run"]) == 2
        assert row["recall"] == row["found"] / row["objects"]
        assert min(row["recall_by_run"]) <= row["recall"] <= max(row["recall_by_run"])
    for scope in (25.0, None):
        neither, contrast = rows[("neither", scope)], rows[("contrast test", scope)]
        persist, both = rows[("persistence 2 of 3", scope)], rows[("both", scope)]
        # a filter only takes detections away: never more false alarms, never more recall
        assert contrast["false_alarms_per_frame"] <= neither["false_alarms_per_frame"]
        assert persist["false_alarms_per_frame"] <= neither["false_alarms_per_frame"]
        assert both["false_alarms_per_frame"] <= min(contrast["false_alarms_per_frame"],
                                                      persist["false_alarms_per_frame"])
        assert both["recall"] <= min(contrast["recall"], persist["recall"]) <= neither["recall"]
    # the frames are the pings as the sonar made them; harbour-clutter's seabed (where the beam
    # meets it, 25-30 m) gives patches a threshold takes, the scenario's shadow test being off
    assert rows[("neither", None)]["false_alarms_per_frame"] > 3
    assert "| both | within 25 m |" in (tmp_path / "study.md").read_text()
    assert (tmp_path / "report.md").exists()
