"""The monitor's Rerun recording, written by the service class and read back: the plots'
values, sent a line at a time, are each at its message's time, in order."""

import datetime
import json
import re
from pathlib import Path
import math

import numpy as np
import pytest
from rerun.chunk import RrdReader

from sonarnav.schemas import keys as K
from sonarnav.schemas import messages as m
from sonarnav.services.monitor import service as monitor_mod
from helpers import NoBus
from sonarnav.services.shell.registry import service_class




def plotted(path, entity: str) -> list[tuple[object, float]]:
    rows = []
    for chunk in RrdReader(path).store().stream():
        if str(chunk.entity_path) == entity:
            batch = chunk.to_record_batch().to_pydict()
            if "sim_time" not in batch:
                continue  # the line's name and colour, logged once (static)
            rows += [(t, v[0]) for t, v in zip(batch["sim_time"], batch["Scalars:scalars"])]
    return sorted(rows, key=lambda row: row[0])


def test_the_monitor_hears_what_it_logs_and_nothing_else():
    Monitor = service_class("monitor")
    logged = {k for k in K.TOPICS if hasattr(Monitor, "_log_" + k.replace("/", "_"))}
    assert set(Monitor.subscribes) == logged and len(Monitor.subscribes) == len(logged)
    assert "sensors/ahrs/heading" not in Monitor.subscribes and "sim/truth" in Monitor.subscribes


@pytest.mark.parametrize("wall_clock_stamps", [False, True], ids=["simulated", "wall-clock"])
def test_every_thrust_command_is_plotted_at_its_time(tmp_path, monkeypatch, wall_clock_stamps):
    monkeypatch.setattr(monitor_mod, "PLOTS_AT_MOST", 7)  # several batches, and a part of one at the end
    params = monitor_mod.MonitorParams(recording_path=str(tmp_path / "rec.rrd"), wall_clock_stamps=wall_clock_stamps)
    monitor = service_class("monitor")(params, NoBus())
    t0 = 1.8e9 if wall_clock_stamps else 0.0
    for i in range(30):
        monitor.on_message("control/thrust", m.ThrustCommand(stamp_s=t0 + 0.1 * i, left=i, right=-i), 0.0)
        monitor.poll(0.0)
    monitor.shutdown(0.0)
    left = plotted(monitor.recording_path, "/plots/thrust/left")
    right = plotted(monitor.recording_path, "/plots/thrust/right")
    if wall_clock_stamps:
        expected = [datetime.datetime.fromtimestamp(t0 + 0.1 * i, datetime.timezone.utc) for i in range(30)]
        times = [t.replace(tzinfo=datetime.timezone.utc) if t.tzinfo is None else t for t, _ in left]
    else:
        expected = [datetime.timedelta(seconds=0.1 * i) for i in range(30)]
        times = [t for t, _ in left]
    assert [v for _, v in left] == [float(i) for i in range(30)]
    assert [v for _, v in right] == [-float(i) for i in range(30)]
    assert all(abs((a - b).total_seconds()) < 1e-6 for a, b in zip(times, expected)) and len(times) == 30


@pytest.mark.parametrize("orientation_deg", [0.0, 30.0, -120.0])
def test_an_ellipse_outline_is_closed_and_on_the_ellipse(orientation_deg):
    o = math.radians(orientation_deg)
    pts = monitor_mod.ellipse_outline((2.0, 7.0), (1.5, 0.5), o)
    assert pts.shape == (48, 2) and np.allclose(pts[0], pts[-1])
    d = pts - (2.0, 7.0)
    along = d @ (math.sin(o), math.cos(o))  # the major axis points along (sin o, cos o)
    across = d @ (math.cos(o), -math.sin(o))
    assert np.allclose((along / 1.5) ** 2 + (across / 0.5) ** 2, 1.0)
    assert along.max() == pytest.approx(1.5) and across.max() == pytest.approx(0.5, abs=1e-3)


def rows_of(path, entity: str, component: str) -> list[tuple[float, object]]:
    """(simulated time in s, the component's value) of each row logged to `entity`."""
    rows = []
    for chunk in RrdReader(path).store().stream():
        if str(chunk.entity_path) == entity:
            batch = chunk.to_record_batch()
            times, values = batch.column("sim_time").to_pylist(), batch.column(component).to_pylist()
            rows += [(t.total_seconds(), v) for t, v in zip(times, values)]
    return sorted(rows, key=lambda row: row[0])


def test_what_stands_still_is_logged_again_only_when_it_moves(tmp_path):
    """Static piles and a waypoint held for a while are logged once, not every truth and
    command (the viewer shows them till the next): a moved pile or a new waypoint is."""
    params = monitor_mod.MonitorParams(recording_path=str(tmp_path / "rec.rrd"))
    monitor = service_class("monitor")(params, NoBus())
    piles = [m.TruthObstacle(x_m=0.5, y_m=6.0, radius_m=0.5), m.TruthObstacle(x_m=-3.0, y_m=11.0, radius_m=0.8)]
    moved = [piles[0], m.TruthObstacle(x_m=-2.9, y_m=11.0, radius_m=0.8)]
    for i, obstacles in enumerate([piles] * 5 + [moved] * 3):
        monitor.on_message("sim/truth", m.Truth(stamp_s=0.2 * i, x_m=0.0, y_m=0.1 * i, heading_rad=0.0, surge_m_s=0.5,
                                                yaw_rate_rad_s=0.0, vehicle_radius_m=0.3, obstacles=obstacles), 0.0)
    for i, waypoint in enumerate([(0.0, 1.3)] * 4 + [(0.2, 2.6)] * 4):
        monitor.on_message("control/guidance", m.GuidanceCommand(
            stamp_s=0.1 * i, state="tracking", heading_rad=0.0, head_ref=128, surge_ref=22, active_waypoint=1 + i // 4,
            waypoint_m=waypoint), 0.0)
    monitor.shutdown(0.0)
    obstacles = rows_of(monitor.recording_path, "/world/obstacles", "LineStrips3D:strips")
    assert [t for t, _ in obstacles] == pytest.approx([0.0, 1.0])
    assert [len(strips) for _, strips in obstacles] == [2, 2]
    assert np.mean(np.array(obstacles[1][1][1])[:, 0]) == pytest.approx(-2.9, abs=1e-6)  # the moved pile's centre
    assert len(rows_of(monitor.recording_path, "/world/vehicle/truth", "Points3D:positions")) == 8  # every truth
    waypoints = rows_of(monitor.recording_path, "/world/waypoints/active", "Points3D:positions")
    assert [t for t, _ in waypoints] == pytest.approx([0.0, 0.4])
    assert [p[0][:2] for _, p in waypoints] == [pytest.approx([0.0, 1.3]), pytest.approx([0.2, 2.6])]


# -- what the shore sees: the chart, the sonar view's grid, the states, the layout -----------------

def entities(path) -> dict[str, list]:
    """Every entity of a recording, with its chunks' record batches."""
    found: dict[str, list] = {}
    for chunk in RrdReader(path).store().stream():
        found.setdefault(str(chunk.entity_path), []).append(chunk.to_record_batch())
    return found


def column(batches, component: str) -> list:
    return [v for b in batches if component in b.schema.names for v in b.column(component).to_pylist()]


MISSION = m.Mission(mission_id="t", start_m=(0.0, 0.0), goal_m=(3.5, 22.0), origin_lat_deg=43.0, origin_lon_deg=5.0)
QUAY = m.TruthWall(points_m=np.array([[-2.0, -10.0], [-2.0, 34.0]]), thickness_m=1.0)


def track(id, x, y, vx, zone, **kw) -> m.Track:
    return m.Track(id=id, x_m=x, y_m=y, vx_m_s=vx, vy_m_s=0.0, covariance=np.eye(4), semi_axes_m=(0.5, 0.5),
                   protection_semi_axes_m=(zone, zone), hits=5, moving=vx > 0, last_seen_s=0.0, **kw)


def a_run(monitor, n: int = 5) -> None:
    """A mission, truths with a quay, tracks (a pile and a vessel), plans with and without a path."""
    monitor.on_message("mission/current", MISSION, 0.0)
    for i in range(n):
        t = 0.2 * i
        monitor.on_message("sim/truth", m.Truth(stamp_s=t, x_m=0.0, y_m=0.1 * i, heading_rad=0.0, surge_m_s=0.5,
                                                yaw_rate_rad_s=0.0, vehicle_radius_m=0.3, walls=[QUAY]), 0.0)
        monitor.on_message("perception/tracks", m.Tracks(stamp_s=t, ping_number=i, tracks=[
            track(1, 1.0, 8.0, 0.0, 2.0), track(2, -1.0, 15.0, 0.5, 3.0, encounter="crossing_stand_on")]), 0.0)
        monitor.on_message("planning/path", m.Path(
            stamp_s=t, ping_number=i, plan_id=i, path_found=i < 3, reason="" if i < 3 else "start_blocked",
            sonar_path_px=np.array([[499, 433], [300, 433]], dtype=np.int32),
            waypoints_world_m=np.array([[0.0, 1.3], [0.0, 2.6]])), 0.0)
        monitor.on_message("control/guidance", m.GuidanceCommand(
            stamp_s=t, state="tracking" if i < 3 else "stale_waypoints", heading_rad=0.0, head_ref=0, surge_ref=40,
            active_waypoint=1, waypoint_m=(0.0, 1.3)), 0.0)


def recorded(tmp_path):
    """A monitor that has recorded a_run, and its recording's entities."""
    monitor = service_class("monitor")(monitor_mod.MonitorParams(recording_path=str(tmp_path / "rec.rrd")), NoBus())
    a_run(monitor)
    monitor.shutdown(0.0)
    return monitor, entities(monitor.recording_path)


def test_the_chart_holds_the_harbour_the_tracks_and_their_zones(tmp_path):
    """Offline the chart has no map tiles: the scenario's walls are drawn on it (in the land
    colour), and each track is a point in its meaning's colour ringed by its protection zone."""
    monitor, e = recorded(tmp_path)
    walls = column(e["/map/walls"], "GeoLineStrings:line_strings")
    assert len(walls) == 1 and len(walls[0][0]) == 2
    (lat0, lon0), (lat1, lon1) = walls[0][0]
    assert lat0 < 43.0 < lat1 and lon0 == pytest.approx(lon1) and lon0 < 5.0  # the quay, west of the origin
    assert column(e["/map/walls"], "GeoLineStrings:colors")[0] == [monitor_mod.LAND]
    colours = column(e["/map/tracks"], "GeoPoints:colors")
    assert colours[-1] == [monitor_mod.OBSTACLE, monitor_mod.VESSEL]
    zones = column(e["/map/tracks/zones"], "GeoLineStrings:line_strings")[-1]
    assert len(zones) == 2 and len(zones[0]) == 48
    path = column(e["/map/path"], "GeoLineStrings:line_strings")
    assert len(path) == 5 and len(path[0][0]) == 3  # the plan's pose, then its two waypoints
    assert column(e["/map/path"], "GeoLineStrings:colors")[-1] == [monitor_mod.PREVIOUS_WP]  # no path: kept ones
    labels = column(e["/world/tracks"], "Arrows3D:labels")[-1]
    assert labels == ["", "#2 vessel crossing_stand_on"]  # piles unnamed: their labels would pile up


def test_a_chart_file_is_drawn_and_a_broken_one_is_named(tmp_path, caplog):
    chart = tmp_path / "harbour.geojson"
    chart.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": "north quay"},
         "geometry": {"type": "LineString", "coordinates": [[5.0, 43.0], [5.001, 43.0]]}},
        {"type": "Feature", "properties": {"name": "pontoon B"},
         "geometry": {"type": "Polygon", "coordinates": [[[5.0, 43.0001], [5.0002, 43.0001], [5.0002, 43.0002],
                                                          [5.0, 43.0001]]]}},
        {"type": "Feature", "properties": {"name": "green mark"}, "geometry": {"type": "Point",
                                                                              "coordinates": [5.0005, 43.0003]}}]}))
    params = monitor_mod.MonitorParams(recording_path=str(tmp_path / "rec.rrd"), chart_path=str(chart))
    monitor = service_class("monitor")(params, NoBus())
    monitor.shutdown(0.0)
    e = entities(monitor.recording_path)
    lines = column(e["/map/chart/lines"], "GeoLineStrings:line_strings")[0]
    assert [len(line) for line in lines] == [2, 4] and lines[0][0] == pytest.approx([43.0, 5.0])
    assert column(e["/map/chart/marks"], "GeoPoints:positions")[0] == [pytest.approx([43.0003, 5.0005])]
    assert monitor.detail()["chart_ok"] == 1.0

    chart.write_text('{"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[543.0, 5.0]]}}')
    monitor = service_class("monitor")(params, NoBus())  # records all the same
    assert monitor.detail()["chart_ok"] == 0.0
    assert any("[543.0, 5.0] is not a longitude and latitude" in r.getMessage() for r in caplog.records)
    monitor.shutdown(0.0)


@pytest.mark.parametrize("text, error", [
    ("not json", "not JSON"),
    ('{"type": "FeatureCollection", "features": []}', "no geometry"),
    ('{"type": "Circle", "coordinates": [5, 43]}', "geometry type 'Circle' is not GeoJSON"),
    ('{"type": "Point", "coordinates": [5]}', "must be [longitude, latitude]"),
])
def test_read_chart_says_what_is_wrong(tmp_path, text, error):
    from sonarnav.services.monitor.chart import read_chart

    f = tmp_path / "c.geojson"
    f.write_text(text)
    with pytest.raises(ValueError, match=re.escape(error)):
        read_chart(f)
    with pytest.raises(ValueError, match="No such file"):
        read_chart(tmp_path / "missing.geojson")


def test_the_sonar_view_has_rings_bearings_and_the_planners_state(tmp_path):
    monitor, e = recorded(tmp_path)
    rings = column(e["/sonar/fan/grid/rings"], "LineStrips2D:strips")[0]
    bearings = column(e["/sonar/fan/grid/bearings"], "LineStrips2D:strips")[0]
    assert len(rings) == 6 and len(bearings) == 5  # every 5 m to 30 m; -60, -30, 0, 30, 60 degrees
    labels = column(e["/sonar/fan/grid/labels"], "Points2D:labels")[0]
    assert labels[:6] == ["5 m", "10 m", "15 m", "20 m", "25 m", "30 m"] and labels[6:] == [
        "-60°", "-30°", "0°", "+30°", "+60°"]
    # the 30 m ring's ends are the fan's corners: (row, col) -> x = col, y = row in the image
    g = monitor.geometry
    end = np.array(rings[5][-1])
    assert end == pytest.approx([g.cols - 0.5 + 0.5, g.rows - 0.5 - 15.0 / g.resolution_m + 0.5], abs=1.5)
    written = column(e["/sonar/fan/state"], "Points2D:labels")
    assert written[0] == ["planner: path to the goal"]
    assert written[-1] == ["planner: start blocked: following the previous waypoints"]
    states = column(e["/states/planner"], "StateChange:state")
    assert states == [["path to the goal"], ["start blocked: following the previous waypoints"]]  # on change only
    assert column(e["/states/guidance"], "StateChange:state") == [["tracking"], ["stale waypoints"]]


def test_the_sonar_view_follows_the_heads(tmp_path):
    """Obstacles found in a 20 m, 130-degree head's view: the fan, its grid and what is drawn
    over it are in that view from then on."""
    monitor = service_class("monitor")(monitor_mod.MonitorParams(recording_path=str(tmp_path / "rec.rrd")), NoBus())
    monitor.on_message("perception/obstacles", m.Obstacles(stamp_s=1.0, ping_number=1, view_max_range_m=20.0,
                                                           view_half_angle_rad=math.radians(65.0)), 1.0)
    monitor.shutdown(1.0)
    assert (monitor.geometry.max_range_m, monitor.geometry.half_angle_rad) == (20.0, math.radians(65.0))
    labels = column(entities(monitor.recording_path)["/sonar/fan/grid/labels"], "Points2D:labels")
    assert labels[0][:6] == ["5 m", "10 m", "15 m", "20 m", "25 m", "30 m"]  # the paper's view, at the start
    assert labels[-1] == ["5 m", "10 m", "15 m", "20 m", "-65°", "-60°", "-30°", "0°", "+30°", "+60°", "+65°"]


def test_every_plot_line_is_named_with_its_panel_s_unit(tmp_path):
    from sonarnav.services.monitor import layout

    monitor, e = recorded(tmp_path)
    plotted_entities = {name for name in e if name.startswith("/plots/") and name != "/plots/gps/hdop"}
    assert plotted_entities <= {"/" + s for s in layout.SERIES}, plotted_entities - {"/" + s for s in layout.SERIES}
    for s in layout.SERIES.values():
        assert column(e["/" + s.entity], "SeriesLines:names") == [[s.name]]
    for title, _ in layout.PANELS.values():
        assert re.search(r"\((m|ms|m/s|deg.*|count|-100\.\.100|0\.\.255.*)\)$", title), title


def test_the_layout_shows_the_whole_run_north_up():
    from sonarnav.services.monitor import layout

    position, target = layout.world_eye((0.0, 0.0), (3.5, 22.0))
    assert target == pytest.approx((1.75, 11.0, 0.0)) and position[0] == pytest.approx(1.75)
    assert position[1] < target[1] and position[2] >= 25.0  # above, a little south: north is up on screen
    bp = layout.blueprint((0.0, 0.0), (3.5, 22.0))
    assert bp is not None and set(layout.views()) == {"sonar-view", "world", "chart", "plots", "states", "legend"}
    assert 17.0 <= layout.chart_zoom((0.0, 0.0), (3.5, 22.0)) <= 20.0


# -- the recording, in parts ----------------------------------------------------------------

from sonarnav.services.monitor.rotation import Part, next_part, parts_of, should_rotate, to_drop  # noqa: E402


@pytest.mark.parametrize("size_mb, age_s, part_max_mb, part_max_s, rotate", [
    (10, 10, 500, 3600, False),
    (500, 10, 500, 3600, True),
    (10, 3600, 500, 3600, True),
    (10_000, 10_000, 0, 0, False),  # no limits
    (10_000, 10, 0, 3600, False),
])
def test_a_part_is_full_past_its_size_or_age(size_mb, age_s, part_max_mb, part_max_s, rotate):
    assert should_rotate(int(size_mb * 1e6), 1000.0, 1000.0 + age_s, part_max_mb, part_max_s) is rotate


def parts(*specs):
    return [Part(f"r-{i}.rrd", int(mb * 1e6), t) for i, (mb, t) in enumerate(specs)]


@pytest.mark.parametrize("specs, keep_mb, keep_s, dropped", [
    ([(100, 0), (100, 10), (100, 20)], 0, 0, []),  # no limit
    ([(100, 0), (100, 10), (100, 20)], 250, 0, ["r-0.rrd"]),  # the oldest, till the rest fit
    ([(100, 0), (100, 10), (100, 20)], 150, 0, ["r-0.rrd", "r-1.rrd"]),
    ([(100, 0), (100, 10), (100, 20)], 50, 0, ["r-0.rrd", "r-1.rrd"]),  # never the one being written
    ([(100, 0), (100, 10), (100, 20)], 0, 25, ["r-0.rrd"]),  # now = 30: older than 25 s
    ([(100, 0), (100, 10), (100, 20)], 0, 15, ["r-0.rrd", "r-1.rrd"]),
    ([(100, 20), (100, 0), (100, 25)], 0, 15, ["r-1.rrd"]),  # by time, not by name
    ([(100, 0), (100, 29), (100, 20)], 250, 5, ["r-0.rrd"]),  # the current one (r-2) is never dropped
])
def test_the_oldest_parts_go_past_the_kept_total(specs, keep_mb, keep_s, dropped):
    ps = parts(*specs)
    assert [p.path for p in to_drop(ps, "r-2.rrd", 30.0, keep_mb, keep_s)] == dropped


def test_a_recording_s_parts_are_its_own_files_only(tmp_path):
    for name in ("rec.rrd", "rec-1.rrd", "rec-12.rrd", "rec-old.rrd", "record.rrd", "rec-1.rrd.tmp", "other.rrd"):
        (tmp_path / name).write_bytes(b"x")
    assert [Path(p).name for p in parts_of(str(tmp_path / "rec.rrd"))] == ["rec-1.rrd", "rec-12.rrd", "rec.rrd"]
    assert Path(next_part(str(tmp_path / "rec.rrd"))).name == "rec-13.rrd"
    assert next_part(str(tmp_path / "new.rrd")) == str(tmp_path / "new.rrd")
    (tmp_path / "rec.rrd").unlink()  # an old part deleted: its name is not taken again
    assert Path(next_part(str(tmp_path / "rec.rrd"))).name == "rec-13.rrd"


def test_the_recording_rotates_and_each_part_opens_on_its_own(tmp_path, monkeypatch):
    """A part full (here past 1 byte) closes; the next begins with the layout and everything
    logged once (the quay, the goal, the plots' names), so it reads without the others; the
    oldest parts go past the kept total (here 2 bytes), counted in the status."""
    params = monitor_mod.MonitorParams(recording_path=str(tmp_path / "rec.rrd"), part_max_mb=1e-6, part_max_s=0,
                                       keep_mb=2e-6, keep_s=0)
    monitor = service_class("monitor")(params, NoBus())
    a_run(monitor, 3)
    for i in range(4):  # a second and more between checks
        monitor.last_rotation_check -= 2.0
        monitor.rec.flush(timeout_sec=1.0)
        monitor.poll(0.0)
        a_run(monitor, 2)
    monitor.shutdown(0.0)
    assert [Path(p).name for p in parts_of(str(tmp_path / "rec.rrd"))] == ["rec-4.rrd"]
    assert Path(monitor.recording_path).name == "rec-4.rrd"
    assert [Path(p).name for p in monitor.parts_dropped] == ["rec.rrd", "rec-1.rrd", "rec-2.rrd", "rec-3.rrd"]
    detail = monitor.detail()
    assert detail["recording_parts_dropped"] == 4 and detail["recording_mb_dropped"] > 0
    last = entities(monitor.recording_path)
    assert "/map/walls" in last and "/world/goal" in last and "/legend" in last
    assert column(last["/plots/thrust/left"], "SeriesLines:names") == [["left"]]
    assert column(last["/sonar/fan/grid/rings"], "LineStrips2D:strips")


def test_the_chart_s_points_are_where_the_estimator_puts_them(tmp_path):
    from sonarnav.services.shared.geodesy import local_to_latlon

    monitor = service_class("monitor")(monitor_mod.MonitorParams(recording_path=str(tmp_path / "rec.rrd")), NoBus())
    monitor.on_message("mission/current", MISSION, 0.0)
    xy = np.array([[0.0, 0.0], [12.5, -30.0], [-400.0, 250.0]])
    assert monitor._geo(xy) == pytest.approx(np.array([local_to_latlon(x, y, 43.0, 5.0) for x, y in xy]), abs=1e-12)
    monitor.shutdown(0.0)
