"""Quays, pontoons and walls (issue 9, item 4): their geometry, both sonar models' echoes
and shadows, their segmentation, the scenario checks, the evaluation's clearance, and the
built-in harbour-quay scenario run in process."""

import math

import numpy as np
import pytest

from sonarnav.schemas import messages as m
from sonarnav.schemas.codec import decode, encode
from sonarnav.services.shared import walls
from sonarnav.services.shared.evaluation import WallClearance
from sonarnav.services.shared.fan import FanGeometry
from sonarnav.services.segmentation.core import SegmentationParams, Segmenter
from sonarnav.services.sonar.core import SonarParams, render_ping
from sonarnav.services.shared.walls import WallSet, WallSpec
from sonarnav.tools.running import inproc, scenario
from sonarnav.services.shell.config import ConfigError

ACROSS = WallSpec(((-6.0, 12.0), (6.0, 12.0)), thickness_m=1.0)  # a wall across the view, its face at 11.5 m
PONTOON = WallSpec(((0.0, 5.0), (4.0, 5.0), (4.0, 8.0), (0.0, 8.0)), thickness_m=0.2, closed=True)


def test_clearance_of_an_open_and_a_closed_wall():
    assert walls.clearance((0.0, 0.0), ACROSS) == pytest.approx(11.5)
    assert walls.clearance((8.0, 12.0), ACROSS) == pytest.approx(1.5)  # off its end, to the round end
    assert walls.clearance((0.0, 12.2), ACROSS) == pytest.approx(-0.3)  # inside it
    assert walls.clearance((2.0, 6.5), PONTOON) == pytest.approx(-1.6)  # deep inside the pontoon: negative
    assert walls.clearance((2.0, 0.0), PONTOON) == pytest.approx(4.9)


def test_the_compiled_set_agrees_with_each_wall_on_random_points():
    rng = np.random.default_rng(3)
    wset = WallSet([ACROSS, PONTOON])
    for xy in rng.uniform(-10, 15, (300, 2)):
        expect = min(walls.clearance(xy, ACROSS), walls.clearance(xy, PONTOON))
        assert wset.clearance(xy) == pytest.approx(expect, abs=1e-9)
    assert WallSet([]).clearance((0.0, 0.0)) == math.inf


def test_rays_meet_the_face_at_its_range_and_incidence():
    angles = np.radians(np.array([-20.0, 0.0, 20.0, 45.0]))
    hit, cos_inc = walls.ray_hits(angles, ACROSS.array(), ACROSS.half_width_m, False)
    assert hit[:3] == pytest.approx(11.5 / np.cos(angles[:3]))
    assert cos_inc[:3] == pytest.approx(np.cos(angles[:3]))
    assert hit[3] == math.inf  # 45 degrees passes beyond its end (x = 11.5 > 6.5 at the face)


def test_wall_spec_refuses_what_is_not_a_wall():
    with pytest.raises(ValueError, match="at least 2 points"):
        WallSpec(((0.0, 1.0),))
    with pytest.raises(ValueError, match="at least 3 points"):
        WallSpec(((0.0, 1.0), (1.0, 1.0)), closed=True)
    with pytest.raises(ValueError, match="thickness_m must be positive"):
        WallSpec(((0.0, 1.0), (1.0, 1.0)), thickness_m=0.0)
    with pytest.raises(ValueError, match="repeats a point"):
        WallSpec(((0.0, 1.0), (0.0, 1.0)))


def _beam_profile(image, params, bearing_deg):
    beam = int(np.argmin(np.abs(params.beam_angles_rad - math.radians(bearing_deg))))
    return image[beam].astype(float)


def test_realistic_sonar_echoes_the_face_and_shadows_behind_it():
    params = SonarParams(model="realistic")
    r = params.bin_ranges_m
    rng = np.random.default_rng(0)
    mean = lambda w: np.mean([render_ping(params, np.zeros(2), 0.0, [], np.random.default_rng(i), walls=w)  # noqa: E731
                              for i in range(6)], axis=0)
    with_wall, open_water = mean([ACROSS]), mean([])
    profile = _beam_profile(with_wall, params, 0.0)
    face = (r > 11.3) & (r < 12.0)
    behind = (r > 14.0) & (r < 25.0)
    assert profile[face].max() > 4 * _beam_profile(open_water, params, 0.0)[face].max()
    assert profile[behind].mean() < 0.5 * _beam_profile(open_water, params, 0.0)[behind].mean()  # its shadow
    # beyond its end (35 degrees: x = 8 m at 11.5 m ahead), the seabed as in open water
    assert _beam_profile(with_wall, params, 40.0)[behind].mean() == pytest.approx(
        _beam_profile(open_water, params, 40.0)[behind].mean(), rel=0.2)
    assert render_ping(params, np.zeros(2), 0.0, [], rng, walls=[ACROSS]).dtype == np.uint8


def test_clean_sonar_fills_the_wall_like_a_disc():
    params = SonarParams(model="clean", noise_floor=0.0)
    image = render_ping(params, np.zeros(2), 0.0, [], np.random.default_rng(0), walls=[ACROSS])
    cx, cy = params.cell_xy
    inside = (np.abs(cx) < 5.5) & (np.abs(cy - 12.0) < 0.4)
    outside = np.abs(cy - 12.0) > 0.7
    assert (image[inside] > 0).all() and (image[outside] == 0).all()


def test_a_wall_seen_from_a_heading_is_where_the_world_puts_it():
    params = SonarParams(model="clean", noise_floor=0.0)
    # the same wall from a boat at (12, 0) heading west: 12 m ahead, across the view
    wall = WallSpec(((0.0, -6.0), (0.0, 6.0)), thickness_m=1.0)
    image = render_ping(params, np.array([12.0, 0.0]), -math.pi / 2, [], np.random.default_rng(0), walls=[wall])
    assert image[:, (params.bin_ranges_m > 11.6) & (params.bin_ranges_m < 12.4)].any()
    assert not image[:, params.bin_ranges_m < 11.4].any()


def test_segmentation_keeps_a_walls_extent():
    params = SonarParams(model="realistic")
    ping = render_ping(params, np.zeros(2), 0.0, [], np.random.default_rng(1), walls=[ACROSS])
    seg = Segmenter(FanGeometry(), SegmentationParams(extended_piece_m=1.0))
    found, _ = seg.segment_ping(ping, params.beam_angles_rad, 0.0, params.range_resolution_m, 2.5)
    xs = np.array([d.center_m[0] for d in found])
    ys = np.array([d.center_m[1] for d in found])
    assert len(found) >= 6  # a row of pieces, not one circle
    assert xs.min() < -4.5 and xs.max() > 4.5  # its extent, to within a metre of its ends
    assert np.all(np.abs(ys - 11.5) < 1.0)  # along its face


def test_truth_carries_walls_and_older_truths_still_decode():
    t = m.Truth(stamp_s=1.0, x_m=0.0, y_m=0.0, heading_rad=0.0, surge_m_s=0.0, yaw_rate_rad_s=0.0,
                vehicle_radius_m=0.5, walls=[m.TruthWall(points_m=PONTOON.array(), thickness_m=0.2, closed=True)])
    back = decode(m.Truth, encode(t))
    assert walls.of_message(back.walls[0]) == PONTOON
    old = decode(m.Truth, encode(m.Truth(stamp_s=1.0, x_m=0.0, y_m=0.0, heading_rad=0.0, surge_m_s=0.0,
                                         yaw_rate_rad_s=0.0, vehicle_radius_m=0.5)))
    assert old.walls == []
    clear = WallClearance()
    assert clear(back) == pytest.approx(walls.clearance((0.0, 0.0), PONTOON) - 0.5)
    inside = m.Truth(stamp_s=2.0, x_m=2.0, y_m=6.5, heading_rad=0.0, surge_m_s=0.0, yaw_rate_rad_s=0.0,
                     vehicle_radius_m=0.5, walls=back.walls)
    assert clear(inside) == pytest.approx(-2.1)


SCENARIO = """
name = "walls-check"
[mission]
start_m = [0.0, 0.0]
goal_m = [0.0, 20.0]
[[walls]]
{wall}
"""


@pytest.mark.parametrize("wall, message", [
    ('points_m = [[-0.6, -5.0], [-0.6, 5.0]]\nthickness_m = 0.5', r"walls\[0\].*overlaps the vehicle at mission.start_m"),
    ('points_m = [[-3.0, 18.0], [3.0, 18.0], [3.0, 22.0], [-3.0, 22.0]]\nclosed = true',
     r"mission.goal_m \[0.0, 20.0\] is inside walls\[0\]"),
    ('points_m = [[1.0, 5.0]]', r"walls\[0\].*at least 2 points"),
    ('points_m = [[1.0, 5.0], [2.0, 5.0]]\nheight_m = 2.0', r"height_m"),
])
def test_scenario_check_refuses_bad_walls(wall, message):
    with pytest.raises((ConfigError, ValueError), match=message):
        scenario.parse(SCENARIO.format(wall=wall), "test")


def test_harbour_quay_leaves_the_berth_rounds_the_pontoon_and_arrives():
    """The built-in harbour-quay: the boat starts 1 m off a quay's face, well inside its zone,
    must round a pontoon's end 11 m out and turn into the next basin. On 2026-12-15 it
    arrived in 91.3 s, 0.12 m from the goal, 1.89 m clear of everything once away from the
    berth (1.0 m, the start's, overall)."""
    run = inproc.run("harbour-quay")
    r = run.result
    assert r["reached_goal"] and not r["collided"], r["ended"]
    trace = np.array(run.evaluation.trace, float)
    assert np.nanmin(trace[:, 6]) >= 0.95  # never nearer anything than at the berth
    away = trace[trace[:, 0] > 20.0]
    assert np.nanmin(away[:, 6]) > 1.0
    assert trace[:, 1].max() > 9.0 + 0.15 + 0.5  # it went round the pontoon's end, not through it


def test_exported_frames_label_what_the_sonar_sees_of_the_walls(tmp_path):
    """`sonarnav export frames harbour-quay`: class 2 on the walls' echoing faces, no deeper
    than a pulse behind them; `eval frames` then scores the walls as their own class, and the
    pieces of a wall's echo, which fall on it, are not false alarms. On 2026-12-15 the
    pontoon's face was found in all 4 frames and the quay alongside, met about 70 degrees
    from its normal, in 2 of 4: its echo (61 against 10 around it, in frame 40) is under the
    adaptive threshold's margin (wall recall 0.75)."""
    import json
    import subprocess
    import sys

    import cv2

    out = tmp_path / "set"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "export", "frames", "harbour-quay", "--out",
                           str(out), "--every", "40", "--max-frames", "4"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert (out / "masks" / "classes.txt").read_text() == "1 obstacle\n2 wall\n"
    assert json.loads((out / "geometry.json").read_text())["classes"] == {"1": "obstacle", "2": "wall"}
    names = sorted(p.name for p in (out / "masks").glob("*.png"))
    fan = cv2.imread(str(out / "frames" / names[0]), cv2.IMREAD_GRAYSCALE)
    mask = cv2.imread(str(out / "masks" / names[0]), cv2.IMREAD_GRAYSCALE)
    assert set(np.unique(mask)) == {0, 2}  # the first frame: the berth; the quay and the pontoon ahead
    from sonarnav.tools.evaluation.labelled import objects_of_class

    for name in names:  # every label lies on an echo
        fan = cv2.imread(str(out / "frames" / name), cv2.IMREAD_GRAYSCALE)
        for wall in objects_of_class(cv2.imread(str(out / "masks" / name), cv2.IMREAD_GRAYSCALE), 2):
            around = cv2.dilate(wall.astype(np.uint8), np.ones((15, 15), np.uint8)).astype(bool) & ~wall
            assert fan[wall].mean() > 3 * fan[around].mean(), name
    # no deeper than a pulse behind the face: along the middle column, the pontoon's label
    # (its face 13.85 m ahead of the start) is at most 0.3 m + two pixels deep
    column = mask[:, 433]
    rows = np.nonzero(column == 2)[0]
    assert len(rows) and (rows.max() - rows.min() + 1) * 0.06 <= 0.3 + 0.12
    ev = tmp_path / "ev"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "eval", "frames", str(out / "frames"),
                           "--masks", str(out / "masks"), "--out", str(ev), "--sector-deg", "120", "--range-m", "30",
                           "--extended-piece-m", "1.0"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    r = json.loads((ev / "result.json").read_text())
    walls = r["by_class"]["wall"]
    assert walls["objects"] >= 4 and walls["found"] >= 4, r["by_class"]  # the pontoon's face, in every frame
    assert r["false_alarms_per_frame"] <= 1.0, r
