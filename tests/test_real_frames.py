"""Real frames as a user brings them: a labelled Oculus recording whose range setting changed
(frames of four heights, YOLO boxes), and recordings that carry their own geometry."""

import csv
import subprocess
import sys

import cv2
import numpy as np
import pytest

from sonarnav.services.segmentation.core import SegmentationParams
from sonarnav.tools.evaluation import frames, labelled
from helpers import real


def test_yolo_boxes_become_a_mask_clipped_to_the_image(tmp_path):
    label = tmp_path / "f.txt"
    label.write_text("0 0.5 0.5 0.5 0.25\n2 0.875 0.875 0.5 0.25\n")
    mask = labelled.yolo_mask(label, (40, 20))
    assert (mask == 1).sum() == 10 * 10 and mask[15:25, 5:15].min() == 1
    assert (mask == 3).sum() == 10 * 8 and mask[-1, -1] == 3  # runs past the corner: clipped
    label.write_text("0 0.5 0.5\n")
    with pytest.raises(frames.FramesError, match="not a YOLO box"):
        labelled.yolo_mask(label, (40, 20))


def test_the_real_oculus_frames_are_seen_as_they_are(tmp_path):
    """Only the geometry given: the sector and the range sample. The object found in nearly every
    frame, in one piece, and the textured seabed around it not taken for obstacles."""
    folder = real("oculus-m3000d-frames")
    layout = frames.FrameLayout(sector_deg=130.0, polar="ranges", range_resolution_m=0.02)
    r = labelled.eval_frames(folder / "images", folder / "labels", layout, tmp_path, SegmentationParams(
        extended_piece_m=0.0), say=lambda _: None)
    assert r["frames"] == 300 and r["objects"] == 300
    assert len(r["geometry"].split("; ")) == 4  # four frame heights, each its own range
    assert r["recall"] >= 0.9 and r["recall_within_10_m"] >= 0.9
    assert r["false_alarms_per_frame"] <= 0.5
    assert r["detections_per_found_object"] <= 1.5


def test_the_shadow_test_is_what_keeps_the_seabed_out(tmp_path):
    folder = real("oculus-m3000d-frames")
    layout = frames.FrameLayout(sector_deg=130.0, polar="ranges", range_resolution_m=0.02)
    names = sorted((folder / "images").iterdir())[:30]
    sub = tmp_path / "images"
    sub.mkdir()
    for p in names:
        (sub / p.name).symlink_to(p)
    off = labelled.eval_frames(sub, folder / "labels", layout, tmp_path / "off", SegmentationParams(
        extended_piece_m=0.0, shadow_ratio_max=0.0, merge_gap_m=0.0), say=lambda _: None)
    assert off["false_alarms_per_frame"] > 10  # the seabed's texture, taken for obstacles


def run(*args):
    return subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", *args], capture_output=True, text=True,
                          timeout=120)


@pytest.mark.parametrize("name, pings", [(("aris-sample", "sample.aris"), 6),
                                         (("oculus-capture", "three_pings_8bit.raw"), 3)])
def test_segment_reads_a_recording_with_its_own_geometry(tmp_path, name, pings):
    out = run("segment", str(real(*name)), "--out", str(tmp_path), "--overlays")
    assert out.returncode == 0, out.stderr
    assert f"{pings} frames" in out.stdout
    with open(tmp_path / "detections.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["frame"] for r in rows} <= {f"ping_{i:06d}" for i in range(pings)}
    assert len(list((tmp_path / "overlays").iterdir())) == pings


def test_segment_takes_a_folder_of_frames_of_several_heights(tmp_path):
    folder = real("oculus-m3000d-frames", "images")
    heights = {}
    for p in sorted(folder.iterdir()):
        heights.setdefault(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE).shape[0], p)
    sub = tmp_path / "frames"
    sub.mkdir()
    for p in heights.values():
        (sub / p.name).symlink_to(p)
    out = run("segment", str(sub), "--polar", "ranges", "--sector-deg", "130", "--range-resolution-m", "0.02",
              "--out", str(tmp_path / "out"))
    assert out.returncode == 0, out.stderr
    assert out.stderr.count("frames of ") == len(heights) == 4
    for h in heights:
        assert f"{h} samples over 0.00-{h * 0.02:.2f} m" in out.stderr
