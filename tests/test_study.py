"""The study command on reduced sweeps: its table, plots, report and recording."""

import csv
import json
import math

import pytest

from sonarnav.tools.studies import study


def test_shortest_around_disc():
    # start and goal 10 m either side of a 3.5 m disc: two tangents and an arc
    t = math.sqrt(100 - 3.5 ** 2)
    arc = 3.5 * (math.pi - 2 * math.acos(0.35))
    assert study.shortest_around_disc((0, 0), (0, 20), (0, 10), 3.5) == pytest.approx(2 * t + arc)
    assert study.shortest_around_disc((0, 0), (0, 20), (5, 10), 3.5) == pytest.approx(20.0)


@pytest.mark.parametrize("name", study.STUDIES)
def test_every_study_has_variants(name):
    full, quick = study.variants(name), study.variants(name, quick=True)
    assert len(full) >= len(quick) >= 2
    assert len({v.label for v in full}) == len(full)


def test_unknown_study():
    with pytest.raises(KeyError, match="unknown study"):
        study.variants("weather")


@pytest.mark.parametrize("name", ["radius", "paper"])
def test_reduced_study_writes_table_plots_report(name, tmp_path):
    out = tmp_path / name
    study.run_study(name, str(out), workers=2, quick=True)
    rows = json.loads((out / "results.json").read_text())
    assert len(rows) == len(study.variants(name, quick=True))
    with open(out / "results.csv") as f:
        assert len(list(csv.DictReader(f))) == len(rows)
    for r in rows:
        assert not r["collided"]
        # at 1.12 m/s the vehicle, which has no brakes, coasts past the goal's 0.5 m
        assert r["reached_goal"] or r.get("surge_m_s", 0) >= 0.74
    if name == "radius":  # Fig. 7a: the larger the obstacle, the closer the call (the paper: a risk at 1.5 m)
        by = {r["radius_m"]: r for r in rows}
        assert by[1.5]["min_id_m"] < by[0.5]["min_id_m"] - 0.8
        assert 30 < by[1.5]["min_id_time_s"] < 60
    pngs = sorted(p.name for p in out.glob("*.png"))
    assert "inoffensive_distance.png" in pngs or "radius_inoffensive_distance.png" in pngs
    for p in out.glob("*.png"):
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    report = (out / "report.md").read_text()
    assert "| variant |" in report and "![" in report
    if name == "paper":
        assert "## Beside the paper" in report and "≈ (0, 19.68)" in report
    from rerun.chunk import RrdReader

    entities = {c.entity_path for c in RrdReader(out / "recording.rrd").store().stream()}
    assert any(e.endswith("/inoffensive_distance_m") for e in entities)


def test_speed_study_fluctuates_at_high_speed():
    """Fig. 7b: min ID little affected at low speed; at 1.12 m/s the heading fluctuates."""
    slow, fast = (study.row(study.run_variant(v)) for v in study.variants("speed", quick=True))
    assert not slow["collided"] and not fast["collided"]
    assert fast["heading_rate_rms_deg_s"] > 2 * slow["heading_rate_rms_deg_s"]
    assert fast["min_id_m"] < slow["min_id_m"]
