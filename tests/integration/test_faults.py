"""Fault drills over real Zenoh with real signals: services killed with SIGKILL mid-run
are restarted (the systemd policy, applied by the launcher) and the others ride through."""

import csv
import json
import re
import subprocess
import sys

import pytest

from conftest import child_env, unclean_stops
from sonarnav.tools.running.sim import summary_text

pytestmark = pytest.mark.integration


def drill(tmp_path, kills, scenario="paper-static"):
    out = tmp_path / "drill"
    args = [sys.executable, "-m", "sonarnav.tools.cli", "sim", scenario, "--out", str(out), "--quiet"]
    for name, at in kills:
        args += ["--kill", f"{name}@{at}"]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=400, env=child_env(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads((out / "result.json").read_text())
    with open(out / "trajectory.csv") as f:
        trace = [{k: float(v) for k, v in row.items()} for row in csv.DictReader(f)]
    return out, result, trace


@pytest.mark.parametrize("kills", [
    # the planner dies while the vehicle rounds the obstacle, which is then outside the
    # sonar's sector: only the state it kept lets the restarted planner know it is there
    (("planner", 34), ("segmentation", 45), ("sonar", 65)),
    (("estimator", 25), ("guidance", 45), ("monitor", 65)),
], ids=["perception-and-planning", "navigation-control-and-monitor"])
def test_kill_minus_nine_in_turn(tmp_path, kills):
    out, r, trace = drill(tmp_path, kills)
    assert r["error"] == ""
    assert [f["service"] for f in r["faults"]] == [k for k, _ in kills]
    assert r["restarts"] == {k: 1 for k, _ in kills}, r["restarts"]
    assert not r["collided"] and r["min_inoffensive_distance_m"] > 1.5, summary_text(r)
    assert r["reached_goal"], summary_text(r)
    assert not unclean_stops(out, r), unclean_stops(out, r)
    if "planner" in r["restarts"]:
        assert "restored" in (out / "logs" / "planner.log").read_text()
    if "estimator" in r["restarts"]:  # not from the mission's start: the boat is 4 m on by then
        assert "restarted mid-mission" in (out / "logs" / "estimator.log").read_text()
    killed = {f["service"]: f["sim_time_s"] for f in r["faults"]}
    if "guidance" in killed:
        t0 = killed["guidance"]
        neutral = [row["t_s"] for row in trace if t0 < row["t_s"] < t0 + 3 and
                   (row["thrust_left"], row["thrust_right"]) == (128, 128)]
        assert neutral, "thrust never went neutral after guidance died"
        assert neutral[0] - t0 <= 0.5 + 0.2, f"neutral only {neutral[0] - t0:.2f} s after the kill"
    if "monitor" in killed:
        assert (out / "recording-1.rrd").exists()  # the restarted monitor keeps the first recording


def test_a_restarted_velocity_aware_planner_takes_its_tracks_back(tmp_path):
    # harbour-shallow: the realistic sonar, the tracker in place of the obstacle memory
    out, r, _ = drill(tmp_path, (("planner", 40),), scenario="harbour-shallow")
    assert r["restarts"] == {"planner": 1}
    assert r["reached_goal"] and not r["collided"] and r["min_inoffensive_distance_m"] > 1.0, summary_text(r)
    restored = re.search(r"restored \d+ remembered zone\(s\), (\d+) track\(s\)", (out / "logs" / "planner.log").read_text())
    assert restored and int(restored.group(1)) >= 2  # the piles it had seen, some out of its sector by then
