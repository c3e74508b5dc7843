"""The Kalman filter of position and surge speed (estimator mode "kalman")."""

import math

import numpy as np
import pytest

from sonarnav.services.estimator import core
from sonarnav.services.estimator.kalman import KalmanParams, KalmanState, predict, update_fix

DT = 0.2


def drive(noise_m: float, speed_m_s: float, seconds: float, seed: int = 1, p: core.EstimatorParams | None = None,
          k_true: float = 0.01, fix_every: int = 1):
    """A vehicle driven north at SurgeRef = speed / k with a first-order lag of 2 s, fixes of
    `noise_m` sigma per axis: returns the estimate errors and the filter's sigmas over time."""
    rng = np.random.default_rng(seed)
    p = p or core.EstimatorParams()
    st = core.EstimatorState(0.0, 0.0)
    x = y = u = 0.0
    errors, sigmas = [], []
    surge = speed_m_s / 0.01
    for i in range(int(seconds / DT)):
        t = i * DT
        u += (k_true * surge - u) * DT / 2.0
        y += u * DT
        fix = (x + rng.normal(0, noise_m), y + rng.normal(0, noise_m)) if i % fix_every == 0 else None
        core.step(st, p, t, surge_ref=surge, heading_rad=0.0, fix_xy=fix, fix_at_s=t if fix else -1.0,
                  fix_sigma_m=noise_m)
        errors.append(math.hypot(st.x_m - x, st.y_m - y))
        sigmas.append(st.sigma_m)
    return np.array(errors), np.array(sigmas), st


@pytest.mark.parametrize("speed", [0.22, 0.5, 1.0])
def test_a_metre_of_gps_noise_is_filtered_to_a_fraction(speed):
    errors, sigmas, _ = drive(1.0, speed, 120.0)
    settled = errors[len(errors) // 4:]  # after 30 s
    # a raw fix is 1.25 m off on average (Rayleigh with sigma 1 m); the filter several times less
    assert np.median(settled) < 0.35
    # and it knows how uncertain it is: its sigma is of the size of its error
    assert 0.1 < np.median(sigmas[len(sigmas) // 4:]) < 0.5
    assert np.mean(settled ** 2) / 2 < 4 * np.median(sigmas[len(sigmas) // 4:]) ** 2


def test_a_wrong_thrust_model_is_corrected_by_the_fixes():
    # the vehicle is 30 % slower than the model says: the speed state learns it
    errors, _, st = drive(0.3, 0.5, 120.0, k_true=0.007)
    assert st.speed_m_s == pytest.approx(0.35, abs=0.05)
    assert st.kf.s[3] == pytest.approx(0.7, abs=0.1)  # the thrust model's scale
    assert np.median(errors[len(errors) // 2:]) < 0.3


def test_without_fixes_the_uncertainty_grows():
    p = core.EstimatorParams()
    st = core.EstimatorState(0.0, 0.0)
    core.step(st, p, 0.0, surge_ref=22, heading_rad=0.0, fix_xy=(0.0, 0.0), fix_at_s=0.0, fix_sigma_m=0.1)
    s0 = st.sigma_m
    for i in range(1, 100):
        core.step(st, p, i * DT, surge_ref=22, heading_rad=0.0, fix_xy=None, fix_at_s=-1.0)
    assert st.sigma_m > 2 * s0


def test_an_outlier_fix_is_refused_and_a_run_of_them_resets_the_filter():
    kp = KalmanParams(gps_sigma_m=0.5, refusals_before_reset=3)
    st = KalmanState.at(0.0, 0.0, kp)
    for _ in range(20):
        predict(st, kp, heading_rad=0.0, speed_target_m_s=0.0, tau_s=2.0, dt_s=DT)
        assert update_fix(st, kp, (0.0, 0.0))
    assert not update_fix(st, kp, (30.0, 0.0))  # 30 m off: a multipath jump
    assert st.s[0] == pytest.approx(0.0, abs=1e-9) and st.refused == 1
    assert not update_fix(st, kp, (30.0, 0.0))
    assert update_fix(st, kp, (30.0, 0.0))  # the third in a row: the fixes are right
    assert st.s[0] == pytest.approx(30.0) and st.resets == 1
    assert update_fix(st, kp, (30.1, 0.0))  # and it goes on from there


def test_a_late_fix_is_carried_forward_along_the_motion():
    kp = KalmanParams(gps_sigma_m=0.01, initial_sigma_m=10.0)
    st = KalmanState.at(0.0, 0.0, kp, speed_m_s=1.0)
    # the vehicle was at y=0 half a second ago, going north at 1 m/s: it is at y=0.5 now
    update_fix(st, kp, (0.0, 0.0), heading_rad=0.0, fix_age_s=0.5)
    assert st.s[1] == pytest.approx(0.5, abs=0.02)


def test_the_receivers_own_sigma_is_used_when_it_reports_one():
    kp = KalmanParams(gps_sigma_m=5.0, initial_sigma_m=1.0)
    a, b = KalmanState.at(0.0, 0.0, kp), KalmanState.at(0.0, 0.0, kp)
    update_fix(a, kp, (1.0, 0.0))  # sigma 5 m: barely moves
    update_fix(b, kp, (1.0, 0.0), sigma_m=0.1)  # sigma 0.1 m: taken nearly as it is
    assert a.s[0] < 0.1 < 0.9 < b.s[0]


def test_bad_kalman_parameters_are_refused():
    with pytest.raises(ValueError, match="gps_sigma_m"):
        KalmanParams(gps_sigma_m=0.0)
    with pytest.raises(ValueError, match="mode"):
        core.EstimatorParams(mode="ekf")
