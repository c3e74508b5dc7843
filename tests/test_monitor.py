"""The monitor's Rerun recording, written by the service class and read back: the plots'
values, sent a line at a time, are each at its message's time, in order."""

import datetime
import math

import numpy as np
import pytest
from rerun.chunk import RrdReader

from sonarnav.schemas import keys as K
from sonarnav.schemas import messages as m
from sonarnav.services.monitor import service as monitor_mod
from sonarnav.services.registry import service_class


class NoBus:
    published = 0

    def publish(self, suffix, msg):
        pass


def plotted(path, entity: str) -> list[tuple[object, float]]:
    rows = []
    for chunk in RrdReader(path).store().stream():
        if str(chunk.entity_path) == entity:
            batch = chunk.to_record_batch().to_pydict()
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
