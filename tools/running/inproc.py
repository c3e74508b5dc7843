"""A deterministic single-process run of the same services: one simulated clock, an
in-memory bus that still encodes and decodes every message, no Zenoh and no pacing.

For batch studies and regression tests; the multi-process run over Zenoh (tools/running/sim.py)
stays the reference. Messages are delivered in publication order at the time step they
were published in, so a run is reproducible to the bit for a given scenario and seed.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Callable

from ...schemas import decode, encode
from ...schemas import keys as K
from ...services.shell.registry import service_class
from ...services.shell.runtime import Bus, Service
from . import scenario as scenario_mod
from .sim import SETTLE_S, Evaluation, _summarise, service_configs

CONTROL_SERVICES = ("sonar", "segmentation", "planner", "guidance", "actuator", "estimator")


class Hub:
    def __init__(self):
        self.queue: deque[tuple[str, bytes]] = deque()
        self.subscribers: dict[str, list[Service]] = {}
        self.taps: dict[str, list[Callable[[Any], None]]] = {}

    def bus(self) -> Bus:
        hub = self

        class _Bus(Bus):
            published = 0

            def publish(self, suffix, msg):
                hub.queue.append((suffix, encode(msg)))
                self.published += 1

        return _Bus()

    def deliver(self, now: float) -> None:
        while self.queue:
            suffix, payload = self.queue.popleft()
            msg = decode(K.TOPICS[suffix].message, payload)
            for tap in self.taps.get(suffix, ()):
                tap(msg)
            for svc in self.subscribers.get(suffix, ()):
                svc.on_message(suffix, msg, now)


@dataclass
class InprocRun:
    scenario: scenario_mod.Scenario
    evaluation: Evaluation
    result: dict
    paths: list  # every Path message, for studies and tests


def run(sc: scenario_mod.Scenario | str, *, time_limit_s: float | None = None,
        on_progress: Callable[[float], None] | None = None, taps: dict[str, Callable[[Any], None]] | None = None,
        stop_when: Callable[[], bool] | None = None) -> InprocRun:
    if isinstance(sc, str):
        sc = scenario_mod.load(sc)
    from pathlib import Path

    configs = service_configs(sc, "asv1", "tcp/127.0.0.1:0", 1.0, Path("."), recording_id="inproc")
    hub = Hub()
    services: dict[str, Service] = {}
    for name in ("plant", *CONTROL_SERVICES):
        cls = service_class(name)
        svc = cls(configs[name].params, hub.bus())
        services[name] = svc
        for s in cls.subscribes:
            hub.subscribers.setdefault(s, []).append(svc)
    ev = Evaluation(vehicle_radius_m=sc.vehicle.radius_m)
    paths: list = []
    hub.taps = {"sim/truth": [ev.on_truth], "planning/path": [ev.on_path, paths.append],
                "control/guidance": [ev.on_guidance],
                "nav/pose": [lambda msg: setattr(ev, "estimate", (msg.x_m, msg.y_m))]}
    for suffix, fn in (taps or {}).items():
        hub.taps.setdefault(suffix, []).append(fn)

    plant = services["plant"]
    limit = time_limit_s if time_limit_s is not None else sc.time_limit_s
    mission = sc.mission_message("inproc")
    for svc in services.values():
        if "mission/current" in type(svc).subscribes:
            svc.on_message("mission/current", mission, 0.0)
    plant.started = True
    next_tick = {n: 0.0 for n in CONTROL_SERVICES}
    outcome = "time_limit"
    steps = 0
    while True:
        plant.iterate(plant.world.t)
        steps += 1
        t = plant.world.t
        hub.deliver(t)
        for name in CONTROL_SERVICES:
            svc = services[name]
            if svc.period_s and t >= next_tick[name] - 1e-9:
                svc.iterate(t)
                next_tick[name] += svc.period_s
                hub.deliver(t)
        if on_progress and steps % 500 == 0:
            on_progress(t)
        if ev.arrived_at_s is not None and t >= ev.arrived_at_s + SETTLE_S:
            outcome = "arrived"
            break
        if ev.unreachable_at_s is not None and t >= ev.unreachable_at_s + SETTLE_S:
            outcome = "goal_unreachable"
            break
        if t >= limit - 1e-9 or (stop_when is not None and stop_when()):
            break
    result = _summarise(sc, ev, outcome, wall_run_s=math.nan)
    result["scenario"] = sc.name
    return InprocRun(sc, ev, result, paths)
