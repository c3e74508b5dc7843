"""`sonarnav segment`: segmentation of recorded fan images from a folder of PNG frames."""

import csv
import math
import subprocess
import sys

import cv2
import numpy as np

from sonarnav.services.fan import FanGeometry, ScanConverter
from sonarnav.services.sonar.core import SonarParams, render_ping


def test_folder_of_fan_images_gives_obstacles_in_metres(tmp_path):
    # frames as another sonar's software would export them: a 130-degree, 20 m fan, 400 px tall
    sonar = SonarParams(sector_rad=math.radians(130.0), max_range_m=20.0, n_bins=400, water_depth_m=2.0)
    geometry = FanGeometry(max_range_m=20.0, half_angle_rad=math.radians(65.0), resolution_m=0.05)
    convert = ScanConverter(geometry)
    folder = tmp_path / "frames"
    folder.mkdir()
    truth = [(2.0, 8.0 + i, 0.5) for i in range(3)]
    for i, obstacle in enumerate(truth):
        ping = render_ping(sonar, np.zeros(2), 0.0, [obstacle], np.random.default_rng(i))
        fan = convert(ping, sonar.beam_angles_rad, 0.0, sonar.range_resolution_m)
        padded = cv2.copyMakeBorder(fan, 0, 0, 5, 5, cv2.BORDER_CONSTANT, value=0)  # exporters pad
        cv2.imwrite(str(folder / f"frame{i:04d}.png"), padded)
    (folder / "readme.txt").write_text("not a frame")
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "segment", str(folder), "--sector-deg", "130",
                           "--range-m", "20", "--out", str(out), "--overlays"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "3 frames, 3 detections" in proc.stdout
    with open(out / "detections.csv") as f:
        rows = list(csv.DictReader(f))
    for row, (x, y, _) in zip(rows, truth):
        assert math.hypot(float(row["x_m"]) - x, float(row["y_m"]) - y) < 0.25, row
    assert len(list((out / "overlays").glob("*.png"))) == 3


def test_no_frames_is_a_clear_error(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "segment", str(tmp_path), "--sector-deg", "120",
                           "--range-m", "30", "--out", str(tmp_path / "o")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "no .png frames" in proc.stderr
