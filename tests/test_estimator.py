"""Position estimation: eq. (24)-(25) and GPS fixes."""

import math

import pytest

from sonarnav.services.shared import geodesy
from sonarnav.services.estimator import core


def test_eq24_25_dead_reckoning():
    x, y = core.dead_reckon(0.0, 0.0, surge_ref=22, heading_rad=0.0, k=0.01, dt_s=0.2)
    assert (x, y) == pytest.approx((0.0, 0.044))
    x, y = core.dead_reckon(1.0, 2.0, surge_ref=22, heading_rad=math.radians(30), k=0.01, dt_s=0.2)
    assert x == pytest.approx(1.0 + 0.22 * 0.5 * 0.2)
    assert y == pytest.approx(2.0 + 0.22 * math.cos(math.radians(30)) * 0.2)


def test_dead_reckoning_over_time_matches_speed():
    st = core.EstimatorState(0.0, 0.0)
    p = core.EstimatorParams(mode="dead_reckoning", surge_time_constant_s=0.0)  # eq. 24-25 as printed
    for i in range(50):  # 10 s
        assert core.step(st, p, i * 0.2, surge_ref=22, heading_rad=math.pi / 2, fix_xy=(99, 99),
                         fix_at_s=i * 0.2) == "dead_reckoning"
    assert (st.x_m, st.y_m) == pytest.approx((2.2, 0.0), abs=1e-9)  # fixes ignored in this mode


def test_latlon_round_trip_and_scale():
    lat, lon = geodesy.local_to_latlon(100.0, -250.0, 7.2, 100.6)
    assert geodesy.latlon_to_local(lat, lon, 7.2, 100.6) == pytest.approx((100.0, -250.0), abs=1e-6)
    # one minute of latitude is one nautical mile (1852 m) to within 0.2 %
    assert geodesy.latlon_to_local(7.2 + 1 / 60, 100.6, 7.2, 100.6)[1] == pytest.approx(1852, rel=2e-3)


def test_gps_fix_blends_and_is_used_once():
    st = core.EstimatorState(0.0, 0.0)
    p = core.EstimatorParams(mode="gps", gps_gain=0.5)
    assert core.step(st, p, 1.0, surge_ref=0, heading_rad=0.0, fix_xy=(2.0, 4.0), fix_at_s=0.9) == "gps"
    assert (st.x_m, st.y_m) == pytest.approx((1.0, 2.0))
    core.step(st, p, 1.2, surge_ref=0, heading_rad=0.0, fix_xy=(2.0, 4.0), fix_at_s=0.9)
    assert (st.x_m, st.y_m) == pytest.approx((1.0, 2.0))  # the same fix is not applied twice
    assert core.step(st, p, 5.0, surge_ref=0, heading_rad=0.0, fix_xy=(2.0, 4.0), fix_at_s=0.9) == "dead_reckoning"


def test_surge_time_constant_models_the_acceleration():
    p = core.EstimatorParams(mode="dead_reckoning", surge_time_constant_s=2.0)
    st = core.EstimatorState(0.0, 0.0)
    core.step(st, p, 0.0, surge_ref=22, heading_rad=0.0, fix_xy=None, fix_at_s=0.0)
    assert st.speed_m_s == pytest.approx(0.22 * 0.1)  # one step of 0.2 s into a 2 s lag
    for i in range(200):
        core.step(st, p, 0.2 * i, surge_ref=22, heading_rad=0.0, fix_xy=None, fix_at_s=0.0)
    assert st.speed_m_s == pytest.approx(0.22, rel=1e-3)


@pytest.mark.parametrize("mode, max_dr, heading_at, gps_at, why", [
    ("gps", 10.0, 99.5, 95.0, ""),
    ("gps", 10.0, 98.5, 95.0, "stale_heading"),  # the heading is 1.5 s old
    ("gps", 10.0, 99.5, 85.0, "no_gps"),  # the last fix used is 15 s old
    ("gps", 10.0, 99.5, -1.0, "no_gps"),  # no fix yet
    ("gps", 0.0, 99.5, -1.0, ""),  # dead reckoning for ever (the paper's runs)
    ("dead_reckoning", 10.0, 99.5, -1.0, ""),
])
def test_the_pose_is_withheld_when_its_inputs_are_gone(mode, max_dr, heading_at, gps_at, why):
    from sonarnav.services.estimator.core import EstimatorParams, withheld

    p = EstimatorParams(mode=mode, heading_timeout_s=1.0, max_dead_reckoning_s=max_dr)
    assert withheld(p, 100.0, heading_at, gps_at) == why
