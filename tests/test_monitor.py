"""The monitor's Rerun recording, written by the service class and read back: the plots'
values, sent a line at a time, are each at its message's time, in order."""

import datetime
import math

import numpy as np
import pytest
from rerun.chunk import RrdReader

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
