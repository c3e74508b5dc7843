"""The Monte Carlo safety study: its draws, and a small study end to end."""

import json
import math
import subprocess
import sys

import pytest

from sonarnav.tools.studies import montecarlo
from sonarnav.tools.running import scenario


@pytest.mark.parametrize("cls", montecarlo.CLASSES)
def test_every_class_draws_a_valid_scenario_that_round_trips_as_a_file(cls, tmp_path):
    sc = montecarlo.draw(7, cls, seed=3)
    assert sc == montecarlo.draw(7, cls, seed=3)  # the same arguments, the same scenario
    assert sc != montecarlo.draw(8, cls, seed=3)
    from sonarnav.services.shell.config import to_dict, to_toml

    path = tmp_path / "run.toml"
    path.write_text(to_toml(to_dict(sc)))
    assert scenario.load(str(path)) == sc  # what `sonarnav sim FILE` would run
    assert 22 <= sc.mission.surge_ref <= 100 and 0.3 <= sc.sensors.gps_noise_m <= 1.0
    moving = [o for o in sc.obstacles if o.vx_m_s or o.vy_m_s]
    assert bool(moving) == (cls in ("head_on", "crossing", "overtaking"))


def test_the_crossing_vessel_comes_from_starboard_and_meets_the_track():
    sc = montecarlo.draw(2, "crossing", seed=1)
    (o,) = sc.obstacles
    assert o.x_m > 0 and o.vx_m_s < 0 and o.vy_m_s == 0  # from starboard, heading west
    speed = sc.vehicle.k_u_m_s_per_unit * sc.mission.surge_ref
    assert o.x_m / -o.vx_m_s == pytest.approx(o.y_m / speed, rel=1e-2)  # both at (0, y) at the same time


def test_the_whole_space_draws_every_bearing_situation_and_preset(tmp_path):
    """400 draws: goals and vessels from every quarter, one to three vessels, each on a
    course that meets the boat's way to the goal; clean water and clutter; AIS in about half."""
    import numpy as np

    from sonarnav.services.shell.config import to_dict, to_toml

    draws = [montecarlo.draw_space(i, seed=1) for i in range(400)]
    assert draws[5] == montecarlo.draw_space(5, seed=1) and draws[5] != montecarlo.draw_space(5, seed=2)
    path = tmp_path / "run.toml"
    path.write_text(to_toml(to_dict(draws[5])))
    assert scenario.load(str(path)) == draws[5]
    goals = np.degrees([math.atan2(*sc.mission.goal_m) for sc in draws])
    assert np.histogram(goals, bins=4, range=(-180, 180))[0].min() >= 70  # astern as often as ahead
    situations = {montecarlo.situation_of(sc) for sc in draws}
    assert situations == set(montecarlo.SPACE_CLASSES)
    assert {sc.name for sc in draws} and {sc.description.split("(")[1].split(")")[0] for sc in draws} == set(
        montecarlo.SPACE_PRESETS)
    with_ais = [any(o.ais_mmsi for o in sc.obstacles) for sc in draws]
    assert 0.4 <= np.mean(with_ais) <= 0.6
    approach = []
    for sc in draws:
        own = sc.vehicle.k_u_m_s_per_unit * sc.mission.surge_ref
        way = np.array(sc.mission.goal_m) / np.hypot(*sc.mission.goal_m)
        vessels = [o for o in sc.obstacles if o.vx_m_s or o.vy_m_s]
        assert 1 <= len(vessels) <= 3 and sc.time_limit_s >= 150
        for o in vessels:
            p, v = np.array([o.x_m, o.y_m]), np.array([o.vx_m_s, o.vy_m_s])
            assert 0.2 - 1e-3 <= np.hypot(*v) <= 1.5 + 1e-3 and np.hypot(*p) >= 6.0
            # where the boat, on its straight way, and the vessel are nearest: within a few metres
            t = np.linspace(0, np.hypot(*sc.mission.goal_m) / own, 2000)
            gap = np.hypot(*((p + v * t[:, None]) - own * way * t[:, None]).T)
            assert gap.min() < 4.0
            approach.append(math.degrees(math.atan2(-v[0], -v[1]) - math.atan2(*way)) % 360)
    assert np.histogram(approach, bins=8, range=(0, 360))[0].min() >= 50  # from every side


def test_a_run_of_the_whole_space_is_reported_by_its_situation():
    sc = montecarlo.draw_space(3, seed=1)
    row = montecarlo.run_one((3, montecarlo.SPACE, sc))
    assert row["class"] == montecarlo.situation_of(sc) == "crossing_port"
    assert row["vessels"] == 1 and row["reachable"] and not row["collided"]
    assert "static_taken_for_moving" in row and "ghost_max_m" in row


def test_a_small_study_writes_rows_scenarios_and_a_report(tmp_path):
    out = tmp_path / "mc"
    r = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "study", "montecarlo", "--runs", "2",
                        "--classes", "berth,unreachable", "--workers", "2", "--out", str(out)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    rows = json.loads((out / "runs.json").read_text())
    assert [x["class"] for x in rows] == ["berth", "unreachable"]
    for x in rows:
        assert (out / x["scenario"]).exists() and not x["collided"], x
        assert x["min_id_m"] > 0
    assert rows[0]["reached_goal"] and rows[0]["time_over_straight"] >= 1.0
    assert rows[1]["outcome"] == "goal_unreachable" and rows[1]["success"]
    text = (out / "report.md").read_text()
    assert "collisions: **0**" in text and "| berth | 1 | 0 | 100.0 % |" in text
    assert (out / "distributions.png").stat().st_size > 0
    assert "2/2" in r.stderr  # the progress bar
    summary = json.loads((out / "summary.json").read_text())
    assert summary["all"]["runs"] == 2 and summary["unreachable"]["unreachable_reported"] == 1.0
    assert not math.isnan(summary["berth"]["final_error_median_m"])


def test_an_unknown_class_is_refused_with_the_list(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "study", "montecarlo", "--runs", "2",
                        "--classes", "fog", "--out", str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "unknown class fog" in r.stderr and "head_on" in r.stderr


def test_draw_only_writes_the_study_s_scenario_files_and_runs_none(tmp_path):
    """A published study's runs are drawn again from its seed, byte for byte, without running."""
    args = ["--runs", "3", "--seed", "7", "--classes", "berth,crossing"]
    for out, extra in ((tmp_path / "drawn", ["--draw-only"]), (tmp_path / "study", ["--workers", "2"])):
        r = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "study", "montecarlo", *args, *extra,
                            "--out", str(out)], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    drawn = sorted(p.name for p in (tmp_path / "drawn" / "scenarios").iterdir())
    assert drawn == ["montecarlo-0000-berth.toml", "montecarlo-0001-crossing.toml", "montecarlo-0002-berth.toml"]
    for name in drawn:
        assert (tmp_path / "drawn" / "scenarios" / name).read_bytes() == \
            (tmp_path / "study" / "scenarios" / name).read_bytes()
    assert sorted(p.name for p in (tmp_path / "drawn").iterdir()) == ["scenarios"]  # nothing run, nothing reported
