"""Names of the services, and where their shells live (imported on demand, so that a
service pulls in only its own dependencies: rerun only in the monitor)."""

from __future__ import annotations

import importlib

from .runtime import Service

SERVICES = {
    "plant": "sonarnav.services.plant.service:Plant",
    "sonar": "sonarnav.services.sonar.service:Sonar",
    "segmentation": "sonarnav.services.segmentation.service:Segmentation",
    "planner": "sonarnav.services.planner.service:Planner",
    "guidance": "sonarnav.services.guidance.service:Guidance",
    "actuator": "sonarnav.services.actuator.service:Actuator",
    "estimator": "sonarnav.services.estimator.service:Estimator",
    "monitor": "sonarnav.services.monitor.service:Monitor",
    "mission": "sonarnav.services.mission.service:MissionManager",
    # instrument adapters (the boat's GPS and heading sensor, its AIS receiver)
    "gps": "sonarnav.services.instruments.adapters:GpsAdapter",
    "heading": "sonarnav.services.instruments.adapters:HeadingAdapter",
    "ais": "sonarnav.services.instruments.ais:AisAdapter",
}
# What `sonarnav sim` starts (the launcher itself plays the mission console there).
SIM_SERVICES = ("plant", "sonar", "segmentation", "planner", "guidance", "actuator", "estimator", "monitor")


def service_class(name: str) -> type[Service]:
    try:
        module, cls = SERVICES[name].split(":")
    except KeyError:
        raise KeyError(f"unknown service {name!r}; the services are: {', '.join(SERVICES)}") from None
    return getattr(importlib.import_module(module), cls)
