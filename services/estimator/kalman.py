"""A Kalman filter of the vehicle's position and surge speed, fusing the AHRS heading, the
thrust model and GPS fixes (beyond the paper, whose estimator is eq. 24-25 dead reckoning
with the fix taken as it comes).

State s = [X, Y, u, c]: east, north (m), the speed through the water along the heading
(m/s), and c, the thrust model's scale (1: k is right). The heading psi_b is measured well
enough (a few mrad) to be an input, not a state, which keeps the model linear in s for a
given heading and command:

    X' = X + u sin(psi_b) dt
    Y' = Y + u cos(psi_b) dt
    u' = u + a (c k SurgeRef - u),   a = min(1, dt / tau)      the thrust model, first order
    c' = c                                                      a slow random walk

so a boat that is slower than k says (a load, fouling, a tired battery) is learnt from the
fixes instead of being pulled back by each one. Process noise: on the position, white
velocity noise for what the model leaves out (sway in turns, current, wind); on u, white
acceleration noise; on c, its drift. A fix measures (X, Y) with sigma per axis: the receiver's
own (GST) when it reports one, else the configured figure. A fix whose innovation is
improbable (Mahalanobis distance beyond the gate) is refused; after a run of refusals the
filter believes the fixes again and restarts at the latest one, so a filter that drifted
(or a vehicle that was moved) is never locked out by its own confidence.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class KalmanParams:
    gps_sigma_m: float = 1.0  # per axis, for fixes that do not report their own
    position_noise_m_s: float = 0.05  # white velocity noise on X and Y: what the model misses
    speed_noise_m_s2: float = 0.05  # white acceleration noise on u: thrust model error
    scale_noise_per_sqrt_s: float = 0.01  # the drift of the thrust model's scale c
    initial_sigma_m: float = 1.0
    initial_speed_sigma_m_s: float = 0.1
    initial_scale_sigma: float = 0.3  # k may be 30 % off
    gate_sigma: float = 4.0  # a fix further than this many sigmas of the innovation is refused
    refusals_before_reset: int = 5

    def __post_init__(self):
        for name in ("gps_sigma_m", "initial_sigma_m", "gate_sigma"):
            if not getattr(self, name) > 0:
                raise ValueError(f"kalman.{name} must be positive")
        for name in ("position_noise_m_s", "speed_noise_m_s2", "scale_noise_per_sqrt_s", "initial_speed_sigma_m_s",
                     "initial_scale_sigma"):
            if getattr(self, name) < 0:
                raise ValueError(f"kalman.{name} must not be negative")
        if self.refusals_before_reset < 1:
            raise ValueError("kalman.refusals_before_reset must be at least 1")


@dataclass
class KalmanState:
    s: np.ndarray  # [X, Y, u, c]
    P: np.ndarray  # 4x4 covariance
    refused_in_a_row: int = 0
    refused: int = 0
    resets: int = 0
    last_nis: float = 0.0  # normalised innovation squared of the latest fix (2 on average when consistent)

    @classmethod
    def at(cls, x_m: float, y_m: float, params: KalmanParams, speed_m_s: float = 0.0) -> "KalmanState":
        return cls(np.array([x_m, y_m, speed_m_s, 1.0], dtype=float),
                   np.diag([params.initial_sigma_m ** 2, params.initial_sigma_m ** 2,
                            params.initial_speed_sigma_m_s ** 2, params.initial_scale_sigma ** 2]))

    @property
    def sigma_m(self) -> float:
        """1-sigma position uncertainty: the root of the larger eigenvalue of P's position block."""
        return float(math.sqrt(max(np.linalg.eigvalsh(self.P[:2, :2])[-1], 0.0)))


def predict(st: KalmanState, params: KalmanParams, *, heading_rad: float, speed_target_m_s: float,
            tau_s: float, dt_s: float) -> None:
    """Advance by dt with the thrust model, `speed_target_m_s` = k SurgeRef (tau 0: the speed
    is the target at once, as eq. 24-25 have it)."""
    a = 1.0 if tau_s <= 0 else min(1.0, dt_s / tau_s)
    sh, ch = math.sin(heading_rad), math.cos(heading_rad)
    F = np.array([[1.0, 0.0, sh * dt_s, 0.0],
                  [0.0, 1.0, ch * dt_s, 0.0],
                  [0.0, 0.0, 1.0 - a, a * speed_target_m_s],
                  [0.0, 0.0, 0.0, 1.0]])
    x, y, u, c = st.s
    st.s = np.array([x + u * sh * dt_s, y + u * ch * dt_s, u + a * (c * speed_target_m_s - u), c])
    qp = params.position_noise_m_s ** 2 * dt_s
    qu = params.speed_noise_m_s2 ** 2 * dt_s
    qc = params.scale_noise_per_sqrt_s ** 2 * dt_s
    st.P = F @ st.P @ F.T + np.diag([qp, qp, qu, qc])


def update_fix(st: KalmanState, params: KalmanParams, fix_xy: tuple[float, float], *, sigma_m: float = -1.0,
               heading_rad: float = 0.0, fix_age_s: float = 0.0) -> bool:
    """Take a fix (X, Y) made `fix_age_s` ago; returns whether it was used. The fix is carried
    forward to now along the present velocity, so a late fix does not pull the estimate back."""
    sigma = sigma_m if sigma_m > 0 else params.gps_sigma_m
    u = st.s[2]
    age = max(0.0, fix_age_s)
    z = np.array([fix_xy[0] + u * math.sin(heading_rad) * age, fix_xy[1] + u * math.cos(heading_rad) * age])
    H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    R = np.eye(2) * sigma ** 2
    innovation = z - H @ st.s
    S = H @ st.P @ H.T + R
    nis = float(innovation @ np.linalg.solve(S, innovation))
    st.last_nis = nis
    if nis > params.gate_sigma ** 2:
        st.refused += 1
        st.refused_in_a_row += 1
        if st.refused_in_a_row < params.refusals_before_reset:
            return False
        # the fixes keep disagreeing: they are right and the estimate is not
        st.s = np.array([z[0], z[1], u, st.s[3]])
        st.P = np.diag([sigma ** 2, sigma ** 2, max(st.P[2, 2], params.initial_speed_sigma_m_s ** 2),
                        max(st.P[3, 3], params.initial_scale_sigma ** 2)])
        st.refused_in_a_row = 0
        st.resets += 1
        return True
    K = st.P @ H.T @ np.linalg.inv(S)
    st.s = st.s + K @ innovation
    st.P = (np.eye(4) - K @ H) @ st.P
    st.P = (st.P + st.P.T) / 2  # keep it symmetric against rounding
    st.refused_in_a_row = 0
    return True
