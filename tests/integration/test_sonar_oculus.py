"""The Oculus M-series link in a whole run: the simulated head a process serving TCP and
broadcasting its status on UDP, the sonar service its client, every other service as on a
boat, all over Zenoh."""

import json
import subprocess
import sys

import pytest

from conftest import child_env

pytestmark = pytest.mark.integration


def test_paper_static_reaches_its_goal_through_an_oculus(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "sim", "paper-static", "--out", str(out),
                           "--sonar-oculus", "--quiet"], capture_output=True, text=True, timeout=400,
                          env=child_env(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads((out / "result.json").read_text())
    # the head publishes nothing itself: the obstacle is seen only through the Oculus link
    head = (out / "config" / "sonar-head.toml").read_text()
    assert "publish = false" in head and "serve = " in head
    log = (out / "logs" / "sonar.log").read_text()
    assert "an Oculus (part 1032" in log and "connected to the Oculus" in log  # found by its status broadcast
    assert r["reached_goal"] and not r["collided"] and r["min_inoffensive_distance_m"] > 1.5, r
    assert r["rejected_messages"]["sonar"] == 0
