"""Scenario files: one TOML file describes a simulated run — the mission, the obstacles,
the vehicle, the instruments and the tuning of each service. Every table maps onto the
parameters of the service that uses it, so a key that is misspelt or unknown is an error
that names it. `sonarnav scenario show paper-static` prints a complete example."""

from __future__ import annotations

import math
import uuid
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path

from ...schemas import messages as m
from ...services.actuator.core import ActuatorParams
from ...services.shell.config import ConfigError, parse_toml
from ...services.estimator.core import EstimatorParams
from ...services.guidance.core import GuidanceParams
from ...services.mission.core import MissionPlan
from ...services.plant.core import ObstacleSpec, SensorParams, VehicleParams
from ...services.planner.service import PlannerServiceParams
from ...services.segmentation.core import SegmentationParams
from ...services.sonar.core import SonarParams
from ...services.shared.walls import WallSet, WallSpec


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str = ""
    time_limit_s: float = 300.0  # simulated seconds
    seed: int = 1  # every random generator of the run is seeded from it
    start_heading_deg: float = 0.0
    sonar_rate_hz: float = 10.0
    mission: MissionPlan = MissionPlan()
    obstacles: tuple[ObstacleSpec, ...] = ()
    walls: tuple[WallSpec, ...] = ()  # quays, pontoons, breakwaters
    vehicle: VehicleParams = VehicleParams()
    sensors: SensorParams = SensorParams()
    sonar: SonarParams = SonarParams()
    segmentation: SegmentationParams = SegmentationParams()
    planner: PlannerServiceParams = PlannerServiceParams()
    guidance: GuidanceParams = GuidanceParams()
    estimator: EstimatorParams = EstimatorParams()
    actuator: ActuatorParams = ActuatorParams()

    def __post_init__(self):
        if self.time_limit_s <= 0:
            raise ValueError("time_limit_s must be positive")
        for i, o in enumerate(self.obstacles):
            if o.radius_m <= 0:
                raise ValueError(f"obstacles[{i}] at ({o.x_m}, {o.y_m}) needs a positive radius_m")
            # where it is at the start, and where it ends (a moving one may stop)
            gap = math.dist((o.x_m, o.y_m), self.mission.start_m) - o.radius_m - self.vehicle.radius_m
            if gap < 0:
                raise ValueError(f"obstacles[{i}] at ({o.x_m}, {o.y_m}), radius {o.radius_m} m, overlaps the vehicle "
                                 f"at mission.start_m {list(self.mission.start_m)} (vehicle.radius_m "
                                 f"{self.vehicle.radius_m}): they would start in collision")
            if math.dist((o.x_m, o.y_m), self.mission.goal_m) < o.radius_m and not (o.vx_m_s or o.vy_m_s):
                raise ValueError(f"mission.goal_m {list(self.mission.goal_m)} is inside obstacles[{i}] "
                                 f"at ({o.x_m}, {o.y_m}): no vehicle can reach it")

        for i, w in enumerate(self.walls):
            one = WallSet([w])
            gap = one.clearance(self.mission.start_m) - self.vehicle.radius_m
            if gap < 0:
                raise ValueError(f"walls[{i}] (thickness_m {w.thickness_m}) overlaps the vehicle at mission.start_m "
                                 f"{list(self.mission.start_m)} (vehicle.radius_m {self.vehicle.radius_m}): "
                                 f"they would start in collision")
            if one.clearance(self.mission.goal_m) < 0:
                raise ValueError(f"mission.goal_m {list(self.mission.goal_m)} is inside walls[{i}]: "
                                 f"no vehicle can reach it")

    def mission_message(self, mission_id: str | None = None) -> m.Mission:
        return self.mission.message(mission_id or f"{self.name}-{uuid.uuid4().hex[:8]}", self.vehicle.radius_m)

    def sensors_with_origin(self) -> SensorParams:
        return replace(self.sensors, origin_lat_deg=self.mission.origin_lat_deg,
                       origin_lon_deg=self.mission.origin_lon_deg)


def builtin_names() -> list[str]:
    root = resources.files("sonarnav.tools.running.scenarios")
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def builtin_text(name: str) -> str:
    return (resources.files("sonarnav.tools.running.scenarios") / f"{name}.toml").read_text()


def parse(text: str, origin: str) -> Scenario:
    return parse_toml(Scenario, text, origin)


def load(name_or_path: str) -> Scenario:
    """A built-in scenario by name, or a scenario file by path."""
    if name_or_path in builtin_names():
        return parse(builtin_text(name_or_path), f"built-in scenario {name_or_path}")
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.exists():
            raise ConfigError(f"{p}: no such scenario file")
        return parse(p.read_text(), str(p))
    raise ConfigError(f"unknown scenario {name_or_path!r}: not a built-in ({', '.join(builtin_names())}) "
                      f"nor a file")
