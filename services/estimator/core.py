"""Position estimation (paper §6.4): dead reckoning, eq. (24)-(25), and GPS fixes.

    X(t + dt) = X(t) + k * SurgeRef * sin(psi_b) * dt
    Y(t + dt) = Y(t) + k * SurgeRef * cos(psi_b) * dt

The paper prints HeadRef inside the sine and cosine; its text says the heading is the
AHRS's, which is what the equations need to integrate a velocity, so psi_b is used here.
GPS fixes are projected to local X/Y (an equirectangular projection about the mission
origin: well under a centimetre of error over the few hundred metres of a mission). Three
modes: "kalman" (the default) fuses heading, thrust model and fixes in a Kalman filter
(kalman.py), which a GPS with a metre of noise needs; "gps" blends each fix into the dead
reckoning with a fixed gain (1 = take the fix as it is), the paper's set-up; and
"dead_reckoning" ignores fixes (the paper's tank, under a roof).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .kalman import KalmanParams, KalmanState, predict, update_fix

MODES = ("kalman", "gps", "dead_reckoning")


@dataclass(frozen=True)
class EstimatorParams:
    mode: str = "kalman"  # or "gps": dead reckoning blended with fixes (the paper's); "dead_reckoning": fixes ignored
    k_m_s_per_unit: float = 0.01  # k of eq. 24-25: speed per unit of SurgeRef
    dt_s: float = 0.2  # the paper's integration step
    gps_gain: float = 0.5  # "gps" mode only
    gps_timeout_s: float = 2.0  # an older fix is not used
    # Beyond eq. 24-25: the speed follows k * SurgeRef with this time constant instead of
    # jumping to it (0: the paper's eq. as printed). A vehicle takes seconds to get going,
    # and eq. 24-25 count those seconds at full speed.
    surge_time_constant_s: float = 2.0
    max_fix_distance_m: float = 100_000.0  # a fix farther from the mission's origin is refused as implausible
    reinit_distance_m: float = 2.0  # a first fix this far from the start re-places the estimate (a restart)
    # Fail-safe: no pose is published (guidance then stops the vehicle) while the heading is
    # older than this, or, in "gps" mode, while the last fix used is older than
    # max_dead_reckoning_s (0: dead reckoning may go on for ever, as in the paper's runs).
    heading_timeout_s: float = 1.0
    max_dead_reckoning_s: float = 0.0
    kalman: KalmanParams = field(default_factory=KalmanParams)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, not {self.mode!r}")
        if self.surge_time_constant_s < 0:
            raise ValueError("surge_time_constant_s must not be negative")
        if self.heading_timeout_s <= 0 or self.max_dead_reckoning_s < 0:
            raise ValueError("heading_timeout_s must be positive and max_dead_reckoning_s not negative")


def withheld(params: EstimatorParams, now: float, heading_at_s: float, gps_used_at_s: float) -> str:
    """Why no pose may be published now ("" when it may): a stale heading, or a GPS lost
    for longer than dead reckoning is trusted."""
    if now - heading_at_s > params.heading_timeout_s:
        return "stale_heading"
    if params.mode != "dead_reckoning" and params.max_dead_reckoning_s > 0 and \
            (gps_used_at_s < 0 or now - gps_used_at_s > params.max_dead_reckoning_s):
        return "no_gps"
    return ""


@dataclass
class EstimatorState:
    x_m: float
    y_m: float
    gps_used_at_s: float = -1.0
    speed_m_s: float = 0.0
    kf: KalmanState | None = None  # "kalman" mode's filter, made at the first step
    fix_tried_at_s: float = -1.0  # the latest fix the filter has taken or refused

    @property
    def sigma_m(self) -> float:
        """1-sigma position uncertainty per axis; -1 where the mode does not estimate one."""
        return self.kf.sigma_m if self.kf is not None else -1.0

    def place(self, x_m: float, y_m: float) -> None:
        """Put the estimate at a known place (a restart, a first fix far from the start)."""
        self.x_m, self.y_m = x_m, y_m
        if self.kf is not None:
            self.kf.s[:2] = (x_m, y_m)


def dead_reckon(x_m: float, y_m: float, surge_ref: float, heading_rad: float, k: float, dt_s: float) -> tuple[float, float]:
    """Eq. (24)-(25); `k * surge_ref` is the speed."""
    return (x_m + k * surge_ref * math.sin(heading_rad) * dt_s,
            y_m + k * surge_ref * math.cos(heading_rad) * dt_s)


def step(state: EstimatorState, params: EstimatorParams, now: float, *, surge_ref: float, heading_rad: float,
         fix_xy: tuple[float, float] | None, fix_at_s: float, fix_sigma_m: float = -1.0) -> str:
    """Advance the estimate by one dt; returns the source of this estimate."""
    target = params.k_m_s_per_unit * surge_ref
    if params.mode == "kalman":
        return _step_kalman(state, params, now, target, heading_rad, fix_xy, fix_at_s, fix_sigma_m)
    tau = params.surge_time_constant_s
    state.speed_m_s = target if tau <= 0 else state.speed_m_s + (target - state.speed_m_s) * min(1.0, params.dt_s / tau)
    state.x_m, state.y_m = dead_reckon(state.x_m, state.y_m, state.speed_m_s, heading_rad, 1.0, params.dt_s)
    if params.mode == "gps" and fix_xy is not None and now - fix_at_s <= params.gps_timeout_s \
            and fix_at_s > state.gps_used_at_s:
        g = params.gps_gain
        state.x_m += g * (fix_xy[0] - state.x_m)
        state.y_m += g * (fix_xy[1] - state.y_m)
        state.gps_used_at_s = fix_at_s
    if params.mode == "gps" and state.gps_used_at_s >= 0 and now - state.gps_used_at_s <= params.gps_timeout_s:
        return "gps"
    return "dead_reckoning"


def _step_kalman(state: EstimatorState, params: EstimatorParams, now: float, target_m_s: float, heading_rad: float,
                 fix_xy: tuple[float, float] | None, fix_at_s: float, fix_sigma_m: float) -> str:
    kp = params.kalman
    if state.kf is None:
        state.kf = KalmanState.at(state.x_m, state.y_m, kp, state.speed_m_s)
    predict(state.kf, kp, heading_rad=heading_rad, speed_target_m_s=target_m_s,
            tau_s=params.surge_time_constant_s, dt_s=params.dt_s)
    if fix_xy is not None and now - fix_at_s <= params.gps_timeout_s and fix_at_s > state.fix_tried_at_s:
        state.fix_tried_at_s = fix_at_s
        if update_fix(state.kf, kp, fix_xy, sigma_m=fix_sigma_m, heading_rad=heading_rad, fix_age_s=now - fix_at_s):
            state.gps_used_at_s = fix_at_s
    state.x_m, state.y_m, state.speed_m_s = (float(v) for v in state.kf.s[:3])
    if state.gps_used_at_s >= 0 and now - state.gps_used_at_s <= params.gps_timeout_s:
        return "gps"
    return "dead_reckoning"
