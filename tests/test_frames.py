"""`sonarnav segment`: segmentation of recorded fan images from a folder of PNG frames."""

import csv
import math
import subprocess
import sys

import cv2
import numpy as np

from sonarnav.services.shared.fan import FanGeometry, ScanConverter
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


# --- any sonar's fan: drawn with known geometry, found again --------------------------------

from sonarnav.services.segmentation.frames import CartesianFan, PolarFrame, find_fan  # noqa: E402

# (image shape, apex (row, col), sector deg, window start px, far arc px): apex on and off the image
FANS = [((320, 180), (400.0, 89.5), 30.0, 90.0, 400.0),  # an ARIS-like narrow fan, apex far below
        ((300, 600), (299.5, 299.5), 90.0, 0.0, 299.5),  # apex on the bottom edge
        ((500, 866), (499.5, 432.5), 120.0, 0.0, 500.0),  # sonarnav's own fan
        ((400, 900), (450.0, 449.5), 130.0, 60.0, 420.0)]  # wide, a window start, apex below


def drawn_fan(shape, apex, sector_deg, r_min_px, r_max_px, seed=0, blobs=()):
    """Speckle in the fan, black outside, bright discs at (row, col, radius px)."""
    rows, cols = np.mgrid[0:shape[0], 0:shape[1]]
    x, y = cols - apex[1], apex[0] - rows
    r, bearing = np.hypot(x, y), np.degrees(np.arctan2(x, y))
    inside = (r <= r_max_px) & (r >= r_min_px) & (np.abs(bearing) <= sector_deg / 2)
    image = np.random.default_rng(seed).integers(5, 50, shape).astype(np.uint8)
    for row, col, radius in blobs:
        cv2.circle(image, (int(round(col)), int(round(row))), int(radius), 230, -1)
    return image * inside


def test_the_fan_is_found_from_its_edges_and_arcs_apex_on_or_off_the_image():
    for shape, apex, sector, r_min, r_max in FANS:
        frames = [drawn_fan(shape, apex, sector, r_min, r_max, seed=s) for s in range(3)]
        fan = find_fan(frames, max_range_m=r_max * 0.02)
        assert abs(fan.sector_deg - sector) < 0.5, (sector, fan.describe())
        assert math.hypot(fan.apex_row - apex[0], fan.apex_col - apex[1]) < 1.5, (sector, fan.describe())
        assert abs(fan.min_range_m / 0.02 - r_min) < 1.5 and abs(fan.resolution_m - 0.02) < 1e-4, fan.describe()
        on_image = apex[0] < shape[0]
        assert ("on the image" in fan.describe()) == on_image


def test_no_fan_in_the_images_is_a_clear_error():
    from sonarnav.services.segmentation.frames import FrameGeometryError

    for frames, says in (([np.zeros((50, 80), np.uint8)], "black"),
                         ([np.full((50, 80), 40, np.uint8)], "border")):
        try:
            find_fan(frames, max_range_m=10.0)
        except FrameGeometryError as exc:
            assert says in str(exc)
        else:
            raise AssertionError("a frame with no fan was taken for one")


def test_the_image_and_the_sonar_frame_agree_both_ways():
    fan = CartesianFan(shape=(320, 180), sector_deg=30.0, max_range_m=10.0, min_range_m=2.25,
                       apex_row=400.0, apex_col=89.5, resolution_m=0.025)
    rc = np.array([[10.0, 20.0], [300.0, 150.0]])
    assert np.allclose(fan.to_image(fan.to_vehicle(rc)), rc)
    assert np.allclose(fan.to_vehicle([400.0, 89.5]), [0.0, 0.0])  # the apex is the sonar
    polar = PolarFrame.evenly((64, 300), 90.0, 15.0, 1.0)
    rc = np.array([[3.2, 17.0], [60.0, 250.5]])
    assert np.allclose(polar.to_image(polar.to_vehicle(rc)), rc)


def run_segment(*args):
    return subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "segment", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_an_aris_like_fan_with_its_apex_below_the_image_gives_positions_in_metres_and_pixels(tmp_path):
    """30 degrees, the window 2.25-10 m, 2.5 cm pixels: the apex 400 px down, 80 px below the
    image. Each frame has one bright target; segment finds it where it was drawn, given the
    geometry or finding it."""
    shape, apex, res = (320, 180), (400.0, 89.5), 0.025
    truth = CartesianFan(shape, 30.0, 10.0, 2.25, apex[0], apex[1], res)
    targets = [(-0.6, 5.0), (0.4, 7.5), (0.0, 9.0)]
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, xy in enumerate(targets):
        row, col = truth.to_image(np.array(xy))
        image = drawn_fan(shape, apex, 30.0, 2.25 / res, 10.0 / res, seed=i, blobs=[(row, col, 8)])
        cv2.imwrite(str(folder / f"f{i}.png"), image)
    for how in (["--sector-deg", 30, "--range-m", 10, "--min-range-m", 2.25, "--apex", *apex,
                 "--resolution-m", res], ["--auto", "--range-m", 10]):
        out = tmp_path / how[0].strip("-")
        proc = run_segment(folder, *how, "--out", out, "--overlays")
        assert proc.returncode == 0, proc.stderr
        assert "off the image" in proc.stdout and "3 frames, 3 detections" in proc.stdout, proc.stdout
        with open(out / "detections.csv") as f:
            rows = list(csv.DictReader(f))
        for row, xy in zip(rows, targets):
            drawn_row, drawn_col = truth.to_image(np.array(xy))
            # the 'front' circle sits a radius behind the echo's near face: the disc's centre
            assert math.hypot(float(row["x_m"]) - xy[0], float(row["y_m"]) - xy[1]) < 0.06, (how, row)
            assert math.hypot(float(row["row_px"]) - drawn_row, float(row["col_px"]) - drawn_col) < 2.5, (how, row)
            assert 14 <= float(row["width_px"]) <= 20, row  # a disc of radius 8 px
        overlay = cv2.imread(str(out / "overlays" / "f0.png"))
        assert overlay.shape[:2] == shape  # drawn on the frame as it came


def test_polar_frames_either_way_round(tmp_path):
    sonar = SonarParams(sector_rad=math.radians(90.0), max_range_m=15.0, n_beams=96, n_bins=300, water_depth_m=0.0)
    obstacle = (2.0, 9.0, 0.5)
    ping = render_ping(sonar, np.zeros(2), 0.0, [obstacle], np.random.default_rng(3))
    angles = tmp_path / "angles.txt"
    angles.write_text("# degrees\n" + "\n".join(f"{math.degrees(a):.6f}" for a in sonar.beam_angles_rad))
    for rows_are, image in (("beams", ping), ("ranges", ping.T)):
        folder = tmp_path / rows_are
        folder.mkdir()
        cv2.imwrite(str(folder / "p.png"), image)
        proc = run_segment(folder, "--polar", rows_are, "--beam-angles", angles, "--range-m", 15, "--out",
                           tmp_path / f"out-{rows_are}")
        assert proc.returncode == 0, proc.stderr
        with open(tmp_path / f"out-{rows_are}" / "detections.csv") as f:
            (row,) = list(csv.DictReader(f))
        assert math.hypot(float(row["x_m"]) - 2.0, float(row["y_m"]) - 9.0) < 0.25, row
        beam = np.interp(math.atan2(2.0, 9.0), sonar.beam_angles_rad, np.arange(96))
        bin_ = math.hypot(2.0, 9.0) / sonar.range_resolution_m - 0.5
        found = (float(row["row_px"]), float(row["col_px"]))
        found_beam, found_bin = found if rows_are == "beams" else found[::-1]
        assert abs(found_beam - beam) < 2 and abs(found_bin - bin_) < 5, (rows_are, row)  # 2 beams, 0.25 m


def test_what_the_frames_lack_is_said(tmp_path):
    folder = tmp_path / "frames"
    folder.mkdir()
    cv2.imwrite(str(folder / "a.png"), drawn_fan((100, 100), (99.5, 49.5), 60.0, 0.0, 99.5))
    for args, says in ((["--auto"], "--range-m or --resolution-m"), (["--range-m", 10], "--sector-deg"),
                       (["--polar", "beams", "--range-m", 10], "--sector-deg or --beam-angles"),
                       (["--sector-deg", 60, "--range-m", 10, "--min-range-m", 12], "minimum range")):
        proc = run_segment(folder, *args, "--out", tmp_path / "o")
        assert proc.returncode == 2 and says in proc.stderr, (args, proc.stderr)


def test_the_protection_zone_grows_with_the_boat_its_speed_and_the_pixel(tmp_path):
    from sonarnav.services.segmentation.core import ProtectionZone

    small_slow = ProtectionZone(vehicle_radius_m=0.3, speed_m_s=0.2, resolution_m=0.025).radius_m
    assert abs(small_slow - (0.5 + 0.3 + 0.6 + 0.05)) < 1e-9
    assert ProtectionZone(0.6, 0.2, 0.025).radius_m > small_slow
    assert ProtectionZone(0.3, 1.0, 0.025).radius_m > small_slow
    assert ProtectionZone(0.3, 0.2, 0.10).radius_m > small_slow
    folder = tmp_path / "frames"
    folder.mkdir()
    fan = CartesianFan((320, 180), 30.0, 10.0, 2.25, 400.0, 89.5, 0.025)
    row, col = fan.to_image(np.array([0.0, 6.0]))
    cv2.imwrite(str(folder / "a.png"), drawn_fan((320, 180), (400.0, 89.5), 30.0, 90.0, 400.0, blobs=[(row, col, 8)]))
    common = ["--sector-deg", 30, "--range-m", 10, "--min-range-m", 2.25, "--apex", 400.0, 89.5]
    proc = run_segment(folder, *common, "--vehicle-radius-m", 0.3, "--speed-m-s", 0.2, "--out", tmp_path / "o")
    assert proc.returncode == 0, proc.stderr
    assert "protection zone 1.45 m = obstacle 0.5 m + vehicle 0.3 m + 0.2 m/s x 3 s" in proc.stdout, proc.stdout
    with open(tmp_path / "o" / "detections.csv") as f:
        (det,) = list(csv.DictReader(f))
    # the zone, grown by the beam's footprint at 6 m (1 degree: 0.1 m)
    assert 1.45 < float(det["protection_minor_m"]) < 1.45 + 0.11, det
    proc = run_segment(folder, *common, "--protection-radius-m", 3.5, "--out", tmp_path / "p")
    assert proc.returncode == 0 and "protection zone 3.50 m (given)" in proc.stdout, proc.stdout
