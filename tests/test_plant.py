"""The simulated vehicle: thrust to speed, turning, and the lift drift of §6.5."""

import math

import numpy as np
import pytest

from helpers import RecordingBus
from sonarnav.services.actuator.core import thrust_mapping
from sonarnav.services.plant.core import ObstacleSpec, SensorParams, VehicleParams, World


def drive(world, surge, head, seconds):
    left, right = thrust_mapping(surge, head)
    for _ in range(int(seconds / 0.02)):
        world.command(left, right, world.t)
        world.step(0.02)


def test_surge_ref_22_settles_near_the_paper_s_speed():
    w = World(VehicleParams(), (), SensorParams())
    drive(w, 22, 0, 20.0)
    assert w.state.surge_m_s == pytest.approx(0.2153, abs=0.002)  # 0.22 less the commands' truncation
    assert w.state.heading_rad == pytest.approx(0.0)


def test_positive_headref_turns_to_starboard():
    w = World(VehicleParams(), (), SensorParams())
    drive(w, 22, 40, 5.0)
    assert w.state.yaw_rate_rad_s > 0 and w.state.heading_rad > 0 and w.state.x_m > 0


def test_lift_drift_pushes_outward_of_the_turn():
    plain = World(VehicleParams(), (), SensorParams())
    drifting = World(VehicleParams(lift_drift_s=1.5), (), SensorParams())
    for w in (plain, drifting):
        drive(w, 22, 0, 10.0)
        drive(w, 22, 40, 4.0)  # a starboard turn: outward is to port, west
    assert drifting.state.x_m < plain.state.x_m - 0.05


def test_thruster_box_stops_without_commands():
    w = World(VehicleParams(thruster_timeout_s=1.0), (), SensorParams())
    drive(w, 50, 0, 5.0)
    v = w.state.surge_m_s
    for _ in range(int(10 / 0.02)):
        w.step(0.02)  # no more commands
    assert v > 0.4 and w.state.surge_m_s < 0.05


def test_moving_obstacle_stops_at_its_end():
    o = ObstacleSpec(x_m=-0.25, y_m=6.5, radius_m=0.5, vy_m_s=-0.11, stop_x_m=-0.25, stop_y_m=0.0)
    assert o.position(10.0)[:2] == pytest.approx((-0.25, 5.4))
    assert o.position(100.0) == (-0.25, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("speed, every", [(1.0, 1), (5.0, 1), (10.0, 2), (20.0, 4)])
def test_the_clock_and_the_truth_go_every_step_up_to_250_a_wall_second(speed, every):
    """Each message costs every service 100-200 µs to receive: beyond --speed 5 the clock and
    the truth go out every k-th step, together."""
    from sonarnav.services.plant.service import Plant, PlantParams

    bus = RecordingBus()
    plant = Plant(PlantParams(speed=speed, autostart=True), bus)
    for _ in range(40):
        plant.iterate(0.0)
    clocks = [msg.stamp_s for suffix, msg in bus.sent if suffix == "sim/clock"]
    truths = [msg.stamp_s for suffix, msg in bus.sent if suffix == "sim/truth"]
    assert len(clocks) == 40 // every
    assert clocks == truths == pytest.approx([0.02 * every * (i + 1) for i in range(40 // every)])
    assert 40 // every / (40 * plant.period_s) <= 250.0 + 1e-6  # clocks per wall second, at the speed


@pytest.mark.parametrize("heading_hz, gps_hz", [(25.0, 5.0), (20.0, 5.0), (50.0, 1.0), (15.0, 3.0)])
def test_the_sensors_report_at_their_rates(heading_hz, gps_hz):
    """A rate the 0.02 s step does not divide is kept on average (20 Hz: every 2 or 3 steps),
    one the step divides on its exact steps (the default 25 Hz heading: every other step)."""
    from sonarnav.services.plant.service import Plant, PlantParams

    bus = RecordingBus()
    plant = Plant(PlantParams(autostart=True, heading_rate_hz=heading_hz, gps_rate_hz=gps_hz), bus)
    steps = 500  # 10 s
    for _ in range(steps):
        plant.iterate(0.0)
    for suffix, hz in (("sensors/ahrs/heading", heading_hz), ("sensors/gps/fix", gps_hz)):
        stamps = np.array([msg.stamp_s for s, msg in bus.sent if s == suffix])
        assert len(stamps) == round(10.0 * hz)
        gaps = np.round(np.diff(stamps) / 0.02).astype(int)
        period_steps = 1.0 / (hz * 0.02)
        assert set(gaps) <= {math.floor(period_steps), math.ceil(period_steps)}
        if period_steps == int(period_steps):
            assert stamps == pytest.approx(0.02 * period_steps * np.arange(1, len(stamps) + 1))
