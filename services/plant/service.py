"""plant (simulation only): the vehicle, the obstacles, the walls and the instruments; owns the
simulated clock. Publishes the AHRS heading and GPS fixes as real instruments would, and
the ground truth on a stream no control service reads."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ...schemas import messages as m
from ..shell.runtime import Service
from ..shared.walls import WallSpec
from .core import ObstacleSpec, SensorParams, VehicleParams, VehicleState, World
from .instruments import InstrumentBench, InstrumentSimParams

# The clock, and the truth with it, go out at most this many times a wall second: every
# service spends 100-200 µs of CPU on each message it receives through Zenoh, and at --speed 10
# a clock every step (2 ms) would keep some 0.6 of a 2-core machine busy in the eight services.
# Up to --speed 5 they go every step; beyond, every other step or less often (no service ticks
# faster than 20 Hz, the sonar pings at 10). Collisions are then judged every other step, which
# gives the least clearance to within a hundredth of a millimetre (every fourth, to 2 mm).
CLOCK_AT_MOST_HZ = 250.0
MAX_SPEED = 1000.0  # simulated seconds per wall second, at the most


@dataclass(frozen=True)
class PlantParams:
    speed: float = 1.0  # simulated seconds per wall second
    dt_s: float = 0.02  # integration step
    start_m: tuple[float, float] = (0.0, 0.0)
    start_heading_deg: float = 0.0
    heading_rate_hz: float = 25.0  # the AHRS: every other step of 0.02 s
    gps_rate_hz: float = 5.0
    seed: int = 1
    autostart: bool = False  # start the clock at once instead of waiting for sim/control "start"
    vehicle: VehicleParams = VehicleParams()
    sensors: SensorParams = SensorParams()
    obstacles: tuple[ObstacleSpec, ...] = ()
    walls: tuple[WallSpec, ...] = ()
    # instruments that speak their real protocols instead of publishing on the bus
    # (hardware in the loop: `sonarnav sim --instruments`)
    instruments: InstrumentSimParams = InstrumentSimParams()

    def __post_init__(self):
        if not (0 < self.speed <= MAX_SPEED):
            raise ValueError(f"speed must be in (0, {MAX_SPEED:g}], got {self.speed}")
        if not (0 < self.dt_s <= 0.1):
            raise ValueError(f"dt_s must be in (0, 0.1] s, got {self.dt_s}")
        for name in ("heading_rate_hz", "gps_rate_hz"):
            if not (0 < getattr(self, name) <= 1 / self.dt_s):
                raise ValueError(f"{name} must be in (0, {1 / self.dt_s:g}] (one per step at most)")


def due(step: int, per_step: float) -> bool:
    """Whether a sensor that reports `per_step` times a step (at most once) reports on this step
    (counted from 1): the whole number of its reports due by the step's end went up. The margin
    keeps a rate the step divides (5 Hz on steps of 0.02 s) on its exact steps despite rounding."""
    return math.floor(step * per_step + 1e-9) > math.floor((step - 1) * per_step + 1e-9)


class Plant(Service):
    name = "plant"
    Params = PlantParams
    subscribes = ("control/thrust", "sim/control")
    publishes = ("sim/clock", "sim/truth", "sensors/ahrs/heading", "sensors/gps/fix", "sensors/ais/report")

    @classmethod
    def publishes_for(cls, params):
        ip = params.instruments
        return tuple(s for s in cls.publishes if not (s == "sensors/gps/fix" and not ip.bus_gps)
                     and not (s == "sensors/ahrs/heading" and not ip.bus_heading)
                     and not (s == "sensors/ais/report" and not ip.bus_ais))

    def __init__(self, params: PlantParams, bus):
        super().__init__(params, bus)
        self.period_s = params.dt_s / params.speed  # wall seconds per step
        state = VehicleState(x_m=params.start_m[0], y_m=params.start_m[1],
                             heading_rad=math.radians(params.start_heading_deg))
        self.world = World(params.vehicle, tuple(params.obstacles), params.sensors, state,
                           rng=np.random.default_rng(params.seed))
        self.truth_walls = [m.TruthWall(points_m=w.array(), thickness_m=w.thickness_m, closed=w.closed)
                            for w in params.walls]
        self.started = params.autostart
        self.steps = 0
        # each sensor's share of a step: it reports on the steps where its count of reports
        # due goes up, so a rate the step does not divide is kept on average (20 Hz on steps of
        # 0.02 s: every 2 or 3 steps, not every 2, which would be 25 Hz)
        self._heading_per_step = params.heading_rate_hz * params.dt_s
        self._gps_per_step = params.gps_rate_hz * params.dt_s
        self._clock_every = max(1, math.ceil(params.speed / params.dt_s / CLOCK_AT_MOST_HZ - 1e-9))
        self._idle_ticks = 0
        ip = params.instruments
        self.bench = None
        if not (ip.bus_gps and ip.bus_heading and ip.bus_thrust and ip.bus_ais):
            self.bench = InstrumentBench(self.world, ip, gps_period_s=1.0 / params.gps_rate_hz,
                                         heading_period_s=1.0 / params.heading_rate_hz)

    def on_message(self, suffix, msg, now):
        if suffix == "control/thrust":
            if not self.params.instruments.bus_thrust:
                return  # the thrusters are driven through their protocol
            self.world.command(msg.left, msg.right, self.world.t)
        elif suffix == "sim/control" and msg.command == "start":
            self.started = True

    def iterate(self, now):
        if not self.started:
            if self.bench is not None:
                self.bench.step(time.time())  # the instruments talk before the clock starts (heartbeats, links)
            self._idle_ticks += 1
            if self._idle_ticks % max(1, round(0.1 / self.period_s)) == 0:
                self.bus.publish("sim/clock", m.SimClock(stamp_s=0.0, running=False))
            return
        w = self.world
        w.step(self.params.dt_s)
        self.steps += 1
        if self.bench is not None:
            self.bench.step(time.time())
        t = w.t
        if self.steps % self._clock_every == 0:
            s = w.state
            self.bus.publish("sim/clock", m.SimClock(stamp_s=t))
            self.bus.publish("sim/truth", m.Truth(
                stamp_s=t, x_m=s.x_m, y_m=s.y_m, heading_rad=s.heading_rad, surge_m_s=s.surge_m_s,
                yaw_rate_rad_s=s.yaw_rate_rad_s, vehicle_radius_m=w.vehicle.radius_m,
                obstacles=[m.TruthObstacle(x_m=x, y_m=y, radius_m=r, vx_m_s=vx, vy_m_s=vy)
                           for x, y, r, vx, vy in w.obstacles_now()],
                thrust_left=w.thrust[0], thrust_right=w.thrust[1], walls=self.truth_walls))
        ip = self.params.instruments
        if ip.bus_heading and due(self.steps, self._heading_per_step):
            self.bus.publish("sensors/ahrs/heading", m.Heading(stamp_s=t, heading_rad=w.ahrs_heading()))
        if ip.bus_gps and due(self.steps, self._gps_per_step):
            lat, lon = w.gps_fix()
            self.bus.publish("sensors/gps/fix", m.GpsFix(stamp_s=t, latitude_deg=lat, longitude_deg=lon,
                                                          sigma_m=w.sensors.reported_gps_sigma_m))
        for vessel, x, y, vx, vy in w.ais_due():
            if self.bench is not None and not ip.bus_ais:
                self.bench.ais(vessel, x, y, vx, vy)
                continue
            lat, lon = w.latlon(x, y)
            self.bus.publish("sensors/ais/report", m.AisReport(
                stamp_s=t, mmsi=vessel.ais_mmsi, latitude_deg=lat, longitude_deg=lon, speed_m_s=math.hypot(vx, vy),
                course_rad=math.atan2(vx, vy), length_m=2 * vessel.radius_m, beam_m=2 * vessel.radius_m))

    def shutdown(self, now):
        if self.bench is not None:
            self.bench.close()

    def detail(self):
        d = {"sim_time_s": self.world.t, "steps": self.steps}
        if self.bench is not None:
            d["protocol_thrust_commands"] = float(self.bench.thrust_commands)
            if self.bench.autopilot is not None:
                d["autopilot_targets"] = float(self.bench.autopilot.targets)
        return d
