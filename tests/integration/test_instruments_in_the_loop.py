"""The boat's instruments in the loop: paper-static run with every service a process, the
plant speaking NMEA, gpsd, the Maestro's protocol or MAVLink, and the adapters running
deploy/boat's own configuration files. It reaches its goal through each; instruments
that fail mid-run stop the boat, and it goes on when they return."""

from collections import Counter

import pytest

from conftest import unclean_stops
from sonarnav.tools.running import sim

pytestmark = pytest.mark.integration


def check_clean(r, out):
    assert r["error"] == "", r["error"]
    assert not unclean_stops(out, r), unclean_stops(out, r)
    assert all(v == 0 for v in r["rejected_messages"].values()), r["rejected_messages"]


@pytest.mark.parametrize("kinds", [("nmea", "maestro"), ("gpsd",), ("mavlink",)], ids=",".join)
def test_paper_static_reaches_its_goal_through_the_real_protocols(kinds, tmp_path):
    r = sim.run("paper-static", str(tmp_path / "run"), speed=5.0, vehicle="hil", quiet=True, instruments=kinds)
    check_clean(r, tmp_path / "run")
    assert r["reached_goal"] and not r["collided"], r
    assert r["min_inoffensive_distance_m"] > 2.0
    st = r["instrument_status"]
    if "mavlink" in kinds:
        assert set(st) == {"actuator"} and st["actuator"]["guided"] == 1.0 and st["actuator"]["driver_sent"] > 500
    else:
        for name in ("gps", "heading"):
            assert st[name]["checksum_errors"] == 0 and st[name]["published_readings"] > 100, (name, st[name])
            assert st[name]["latency_ms_median"] < 20.0
    if "maestro" in kinds:
        assert st["actuator"]["driver_sent"] > 500 and st["actuator"]["maestro_error_bits"] == 0
        from rerun.chunk import RrdReader

        rows = Counter()
        for chunk in RrdReader(tmp_path / "run" / "recording.rrd").store().stream():
            rows[str(chunk.entity_path)] += chunk.num_rows
        # the shore's chart: the GPS track, the goal and the tracked obstacles as positions on the earth
        for entity in ("/map/vehicle/gps", "/map/vehicle/gps_track", "/map/goal", "/map/tracks", "/map/path"):
            assert rows[entity] > 0, entity


def test_instruments_failing_mid_run_stop_the_boat_until_they_return(tmp_path):
    r = sim.run("paper-static", str(tmp_path / "run"), speed=5.0, vehicle="hil", quiet=True,
                instruments=("nmea", "maestro"), instrument_faults=("heading-silent@40-46", "unplug@60-64"))
    check_clean(r, tmp_path / "run")
    assert r["reached_goal"] and not r["collided"]
    assert "stale_pose" in r["guidance_states"]  # no heading -> no pose -> guidance stopped the boat
    logs = tmp_path / "run" / "logs"
    assert "no heading for" in (logs / "estimator.log").read_text()
    for name in ("gps", "actuator"):  # the pulled cable: lost, then open again
        text = (logs / f"{name}.log").read_text()
        assert "lost serial" in text and "open again after" in text, name
    assert r["instrument_status"]["actuator"]["link_opens"] >= 2


def test_a_vessel_out_of_the_sonars_sector_is_given_way_to_from_its_ais_reports(tmp_path):
    """colregs-crossing-ais with the plant as an AIS receiver sending !AIVDM over UDP and the
    boat's ais adapter (deploy/boat/config/ais.toml) decoding it for the planner."""
    r = sim.run("colregs-crossing-ais", str(tmp_path / "run"), speed=3.0, vehicle="hil", quiet=True,
                instruments=("ais",))
    check_clean(r, tmp_path / "run")
    assert r["reached_goal"] and not r["collided"] and r["min_inoffensive_distance_m"] > 2.0, r["ended"]
    assert "giving_way" in r["guidance_states"]
    st = r["instrument_status"]["ais"]
    assert st["vessels"] == 1.0 and st["published_readings"] >= 5 and st["checksum_errors"] == 0, st
    assert "AIS vessel 235000123" in (tmp_path / "run" / "logs" / "planner.log").read_text()
    from rerun.chunk import RrdReader

    rows = Counter()
    for chunk in RrdReader(tmp_path / "run" / "recording.rrd").store().stream():
        rows[str(chunk.entity_path)] += chunk.num_rows
    assert rows["/map/ais/235000123"] >= 5  # the shore's chart shows the vessel where it says it is
