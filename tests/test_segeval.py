"""`sonarnav eval segmentation`: the scoring itself, and the issue's targets on a subset."""

import json
import subprocess
import sys
from types import SimpleNamespace

from sonarnav.tools.evaluation import segeval


def det(x, y, r):
    return SimpleNamespace(center_m=(x, y), semi_axes_m=(r, r))


def test_matching_counts_hits_misses_and_false_alarms():
    t = segeval.match([det(0.1, 10.0, 0.4), det(5.0, 5.0, 0.3)], [(0.0, 10.0, 0.5), (-3.0, 8.0, 0.5)])
    assert (t.truths, t.hits, t.detections, t.false_alarms) == (2, 1, 2, 1)
    assert abs(t.centre_errors_m[0] - 0.1) < 1e-9 and abs(t.size_errors_m[0] + 0.1) < 1e-9
    s = t.summary()
    assert s["recall"] == 0.5 and s["precision"] == 0.5


def test_quick_evaluation_meets_the_targets_and_writes_its_report(tmp_path):
    out = tmp_path / "eval"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "eval", "segmentation", "--out", str(out),
                           "--quick", "--pings", "15"], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    result = json.loads((out / "result.json").read_text())
    t = result["targets"]
    assert t["met"], t
    assert t["recall"] >= 0.95 and t["precision"] >= 0.95 and t["centre_error_median_m"] <= 0.15
    assert set(result["by"]) == {"range_m", "noise", "water_depth_m", "radius_m"}
    assert "targets met" in proc.stdout
    assert (out / "by_range.png").stat().st_size > 10_000
    assert "| 25.0 |" in (out / "report.md").read_text()
