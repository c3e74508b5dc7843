"""Harbour situations over real processes and Zenoh: leaving a berth inside a pile's
protection zone."""

import re

import pytest

from sonarnav.tools import scenario, sim

pytestmark = pytest.mark.integration


def test_leaving_a_berth_over_zenoh(tmp_path):
    text = scenario.builtin_text("harbour-shallow")
    text = re.sub(r"\[\[obstacles\]\].*?(?=\[sensors\])", "[[obstacles]]\nx_m = 1.2\ny_m = 1.0\nradius_m = 0.5\n\n",
                  text, flags=re.S)
    text = text.replace('name = "harbour-shallow"', 'name = "berth"').replace("goal_m = [0.0, 25.0]",
                                                                              "goal_m = [0.0, 20.0]")
    path = tmp_path / "berth.toml"
    path.write_text(text)
    assert scenario.load(str(path)).obstacles[0].x_m == 1.2  # the pile, 1.56 m off the starboard bow
    r = sim.run(str(path), str(tmp_path / "run"), speed=5.0, vehicle="berth", quiet=True)
    assert r["error"] == "" and r["reached_goal"] and not r["collided"], r
    assert r["min_inoffensive_distance_m"] > 0.0
    assert all(s["clean"] for s in r["shutdown"].values())
