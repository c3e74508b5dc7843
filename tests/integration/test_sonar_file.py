"""A real head's recording as the boat's sonar: every service a process, the world simulated,
the pings a real ARIS file's (../shared/data), over and over."""

import json
import re
import subprocess
import sys

import pytest

from conftest import child_env, unclean_stops
from helpers import real
from sonarnav.tools.field.recorder import read_pings

pytestmark = pytest.mark.integration


def test_a_real_recording_plays_as_the_boats_sonar(tmp_path):
    recording = real("aris-sample", "sample.aris")
    shown = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "scenario", "show", "paper-static"],
                           capture_output=True, text=True, timeout=60, env=child_env(tmp_path))
    assert shown.returncode == 0, shown.stderr
    scenario = tmp_path / "short.toml"
    scenario.write_text(re.sub(r"(?m)^time_limit_s = .*$", "time_limit_s = 12.0", shown.stdout))
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "sim", str(scenario), "--out", str(out),
                           "--sonar-file", str(recording), "--quiet"], capture_output=True, text=True, timeout=300,
                          env=child_env(out))
    assert (out / "result.json").exists(), proc.stdout + proc.stderr
    r = json.loads((out / "result.json").read_text())
    assert not r.get("error"), r
    sonar_cfg = (out / "config" / "sonar.toml").read_text()
    assert 'source = "file"' in sonar_cfg and "sample.aris" in sonar_cfg and "loop = true" in sonar_cfg
    log = (out / "logs" / "sonar.log").read_text()
    assert "replaying 6 pings" in log
    assert r["rejected_messages"]["segmentation"] == 0  # the ARIS pings, 48 beams x 2000, segmented
    assert not unclean_stops(out, r)


def test_a_sonar_file_of_no_known_format_is_refused_before_anything_starts(tmp_path):
    bad = tmp_path / "notes.aris"
    bad.write_text("not a sonar file\n")
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "sim", "paper-static", "--out",
                           str(tmp_path / "run"), "--sonar-file", str(bad), "--quiet"], capture_output=True, text=True,
                          timeout=120, env=child_env(tmp_path))
    assert proc.returncode == 2 and "--sonar-file" in proc.stderr and "not a sonar recording" in proc.stderr


def test_replay_reads_every_head_s_recording():
    for parts, n in ((("aris-sample", "sample.aris"), 6), (("oculus-capture", "three_pings_8bit.raw"), 3)):
        assert len(list(read_pings(real(*parts)))) == n
