"""The simulated world: the vehicle's dynamics, the obstacles, and the instruments.

The vehicle is driven by its two thrusters only. A command c (0-255) gives a drive
T(c) = sign * ((c - 128) / 12.8)^2 (zero for 127/128): the inverse of the thrust mapping of
eq. (13)-(14), so the sum of the two drives is the SurgeRef and their difference the
HeadRef that were asked for, as the quadratic thrust curve of Fig. 13 makes it. Then

    du/dt = (k_u * (T_L + T_R) - u) / tau_u      surge speed, k_u = 0.01 m/s per unit
    dr/dt = (k_r * (T_L - T_R) - r) / tau_r      yaw rate (starboard positive)

so SurgeRef = 22 settles at 0.22 m/s, the paper's speed. While turning, the hull may sway
outward of the turn (`lift_drift_s`), which no dead reckoning of eq. (24)-(25) sees.
Obstacles are discs, static or moving on a straight line (optionally stopping at an end);
a vessel may carry an AIS transponder that reports its position and velocity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..actuator.core import thrust_to_drive
from ..shared.geodesy import local_to_latlon
from ..shared.geometry import wrap_angle


@dataclass(frozen=True)
class VehicleParams:
    k_u_m_s_per_unit: float = 0.01
    tau_u_s: float = 2.0
    k_r_rad_s_per_unit: float = 0.005  # HeadRef 100 settles at 0.5 rad/s (29 deg/s)
    tau_r_s: float = 0.8
    radius_m: float = 0.5
    thruster_timeout_s: float = 1.0  # the thruster box's own failsafe: no command, propellers stop
    # Sway while turning, v = -lift_drift_s * u * r (outward of the turn): the lift force at
    # the hull's angle of attack that the paper blames for its tank runs' drift (§6.5).
    # 0 (no drift) except in the tank scenarios.
    lift_drift_s: float = 0.0


@dataclass(frozen=True)
class ObstacleSpec:
    x_m: float
    y_m: float
    radius_m: float
    vx_m_s: float = 0.0
    vy_m_s: float = 0.0
    stop_x_m: float | None = None  # a moving obstacle stops here
    stop_y_m: float | None = None
    # a vessel with an AIS transponder: its MMSI (0: none), a position report this often
    # (class A under way: 10 s; class B: 30 s), its own GNSS's error (sigma per axis)
    ais_mmsi: int = 0
    ais_interval_s: float = 10.0
    ais_noise_m: float = 1.0

    def __post_init__(self):
        if not 0 <= self.ais_mmsi <= 999_999_999:
            raise ValueError(f"ais_mmsi must be a 9-digit MMSI (or 0: no AIS), not {self.ais_mmsi}")
        if not self.ais_interval_s > 0 or self.ais_noise_m < 0:
            raise ValueError("ais_interval_s must be positive and ais_noise_m not negative")

    def position(self, t: float) -> tuple[float, float, float, float]:
        """(x, y, vx, vy) at time t."""
        x, y = self.x_m + self.vx_m_s * t, self.y_m + self.vy_m_s * t
        if self.stop_x_m is not None and self.stop_y_m is not None:
            speed = math.hypot(self.vx_m_s, self.vy_m_s)
            total = math.hypot(self.stop_x_m - self.x_m, self.stop_y_m - self.y_m)
            if speed > 0 and speed * t >= total:
                return self.stop_x_m, self.stop_y_m, 0.0, 0.0
        return x, y, self.vx_m_s, self.vy_m_s


@dataclass(frozen=True)
class SensorParams:
    heading_noise_rad: float = 0.0
    gps_noise_m: float = 0.0  # sigma per axis, white
    origin_lat_deg: float = 0.0
    origin_lon_deg: float = 0.0
    # The receiver reports its error (GST) as its noise, or at least a couple of centimetres
    # (a perfect fix is never claimed); False: it reports none, as many receivers do.
    report_gps_sigma: bool = True

    @property
    def reported_gps_sigma_m(self) -> float:
        return max(self.gps_noise_m, 0.02) if self.report_gps_sigma else -1.0


@dataclass
class VehicleState:
    x_m: float = 0.0
    y_m: float = 0.0
    heading_rad: float = 0.0
    surge_m_s: float = 0.0
    yaw_rate_rad_s: float = 0.0


@dataclass
class World:
    vehicle: VehicleParams
    obstacles: tuple[ObstacleSpec, ...]
    sensors: SensorParams
    state: VehicleState = field(default_factory=VehicleState)
    t: float = 0.0
    thrust: tuple[int, int] = (128, 128)
    thrust_at_s: float = -math.inf
    rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(0))
    # the vessels' own GNSS noise: a generator of its own, so that a vessel with AIS does
    # not change the vehicle's sensor noise
    ais_rng: np.random.Generator = field(default_factory=lambda: np.random.default_rng(1))
    ais_next_s: dict = field(default_factory=dict)  # obstacle index -> its next AIS report

    def command(self, left: int, right: int, now: float) -> None:
        self.thrust = (int(left), int(right))
        self.thrust_at_s = now

    def step(self, dt: float) -> None:
        """Advance by dt (semi-implicit Euler; dt well below the time constants)."""
        p, s = self.vehicle, self.state
        left, right = self.thrust if self.t - self.thrust_at_s <= p.thruster_timeout_s else (128, 128)
        tl, tr = thrust_to_drive(left), thrust_to_drive(right)
        s.surge_m_s += dt * (p.k_u_m_s_per_unit * (tl + tr) - s.surge_m_s) / p.tau_u_s
        s.yaw_rate_rad_s += dt * (p.k_r_rad_s_per_unit * (tl - tr) - s.yaw_rate_rad_s) / p.tau_r_s
        s.heading_rad = wrap_angle(s.heading_rad + s.yaw_rate_rad_s * dt)
        sway = -p.lift_drift_s * s.surge_m_s * s.yaw_rate_rad_s  # starboard positive
        sin_h, cos_h = math.sin(s.heading_rad), math.cos(s.heading_rad)
        s.x_m += (s.surge_m_s * sin_h + sway * cos_h) * dt
        s.y_m += (s.surge_m_s * cos_h - sway * sin_h) * dt
        self.t += dt

    def obstacles_now(self) -> list[tuple[float, float, float, float, float]]:
        """(x, y, radius, vx, vy) of every obstacle at the current time."""
        out = []
        for o in self.obstacles:
            x, y, vx, vy = o.position(self.t)
            out.append((x, y, o.radius_m, vx, vy))
        return out

    def ais_due(self) -> list[tuple[ObstacleSpec, float, float, float, float]]:
        """The AIS position reports due at this step: (vessel, x, y, vx, vy), the position as
        the vessel's own GNSS has it. The first reports are spread over the interval."""
        out = []
        for i, o in enumerate(self.obstacles):
            if not o.ais_mmsi:
                continue
            due = self.ais_next_s.setdefault(i, o.ais_interval_s * (o.ais_mmsi % 97) / 97)
            if self.t + 1e-9 < due:
                continue
            self.ais_next_s[i] = due + o.ais_interval_s
            x, y, vx, vy = o.position(self.t)
            n = o.ais_noise_m
            if n > 0:
                x, y = x + self.ais_rng.normal(0.0, n), y + self.ais_rng.normal(0.0, n)
            out.append((o, x, y, vx, vy))
        return out

    def latlon(self, x: float, y: float) -> tuple[float, float]:
        return local_to_latlon(x, y, self.sensors.origin_lat_deg, self.sensors.origin_lon_deg)

    def ahrs_heading(self) -> float:
        n = self.sensors.heading_noise_rad
        return wrap_angle(self.state.heading_rad + (self.rng.normal(0.0, n) if n > 0 else 0.0))

    def gps_fix(self) -> tuple[float, float]:
        n = self.sensors.gps_noise_m
        x = self.state.x_m + (self.rng.normal(0.0, n) if n > 0 else 0.0)
        y = self.state.y_m + (self.rng.normal(0.0, n) if n > 0 else 0.0)
        return local_to_latlon(x, y, self.sensors.origin_lat_deg, self.sensors.origin_lon_deg)
