"""The benchmark tool's bookkeeping (the benchmarks themselves run in `sonarnav bench`)."""

from sonarnav.tools.evaluation import bench
from sonarnav.tools.running import sim


def test_keep_up_counts_the_runs_that_kept_up_at_the_speed_asked_for(monkeypatch, capsys):
    calls = []

    def fake_run(scenario, out, *, speed, vehicle, quiet):
        calls.append((scenario, speed))
        behind = {"guidance": 0.56} if speed == 8.0 and len(calls) % 2 else {}
        return {"outcome": "arrived", "error": "", "fell_behind": behind,
                "max_input_age_s": {"segmentation": 0.1 * speed, "planner": 0.2, "guidance": 0.3},
                "slowed_for_lag_commands": 0, "min_inoffensive_distance_m": 1.9, "recording_dropped_messages": 0,
                "recording_unwritten_messages": 0, "cpu_cores": {"sonar": 0.3, "monitor": 0.4},
                "max_tick_late_s": {"sonar": 0.6}, "skipped_ticks": {"sonar": 5} if speed == 8.0 else {}}

    monkeypatch.setattr(sim, "run", fake_run)
    r = bench.bench_keep_up(runs=4, speed_x=8.0)
    assert calls == [("harbour-shallow", 5.0)] + [("harbour-shallow", 8.0)] * 4
    assert r["kept_up_at_speed_8"] == "2 of 4" and not r["met"]
    assert r["target"].startswith("keeps up at --speed 8 ")
    assert r["ratio_oldest_input_speed_8_over_5"] == 1.6  # 0.8 s against 0.5 s
    bench._print("keep-up", r)
    assert r["speed_8"][0]["skipped_ticks"] == {"sonar": 5} and r["speed_5"][0]["max_tick_late_s"] == {"sonar": 0.6}
    out = capsys.readouterr().out
    assert "kept up at --speed 8: 2 of 4" in out
    assert out.count("ticks skipped: sonar 5") == 4 and out.count("ticks skipped: none") == 1
