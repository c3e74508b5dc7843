"""A deterministic single-process run of the same services, through the same runtime as the
boat's (services/shell/runtime.Host on services/shell/memory's in-memory transport): the
latest message per key, subscriptions as each service's configuration gives them, the
simulated clock from the world's `sim/clock`, ticks and polls at the shell's cadence, and
every service's outputs a compute time after its pass, so the picture ages as it does on a boat.

For batch studies and regression tests; the multi-process run over Zenoh (tools/running/sim.py)
is the reference, and `sonarnav study agreement` measures how often the two end alike. A run
is reproducible to the bit for a given scenario, seed and timing.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ...schemas import decode
from ...schemas import keys as K
from ...services.shell.memory import MemoryTransport, Timing
from ...services.shell.registry import service_class
from . import scenario as scenario_mod
from .sim import SETTLE_S, Evaluation, _summarise, service_configs

CONTROL_SERVICES = ("sonar", "segmentation", "planner", "guidance", "actuator", "estimator")
# Seconds from a pass that publishes to its outputs: the medians of `sonarnav bench
# --only service-compute` (harbour-ten, 2 cores); `compute_from_bench` takes another machine's.
COMPUTE_S = {"sonar": 0.0020, "segmentation": 0.0034, "planner": 0.0010, "guidance": 0.00016,
             "actuator": 0.00003, "estimator": 0.00026, "plant": 0.0}
DEFAULT_TIMING = Timing(compute_s=dict(COMPUTE_S))
INSTANT = Timing(hop_s=0.0)  # no compute time, no hop: every message in the pass it was published


def compute_from_bench(path: str | Path) -> Timing:
    """The timing of a `sonarnav bench --json` file: its per-service compute medians and its
    Zenoh hop; a service it did not measure keeps the default."""
    data = json.loads(Path(path).read_text())
    measured = {k.removeprefix("pass_"): row for k, row in data.get("service_compute", {}).items()
                if k.startswith("pass_")}
    compute = {**COMPUTE_S, **{name: row["median_ms"] / 1e3 for name, row in measured.items()}}
    hop_ms = data.get("latency", {}).get("reference_zenoh_loopback_same_payload", {}).get("median_ms")
    return Timing(hop_s=hop_ms / 1e3 if hop_ms else DEFAULT_TIMING.hop_s, compute_s=compute)


@dataclass
class InprocRun:
    scenario: scenario_mod.Scenario
    evaluation: Evaluation
    result: dict
    paths: list  # every Path message, for studies and tests
    pass_wall_s: dict[str, list[float]]  # with `measure`: each service's passes that published, wall seconds


def run(sc: scenario_mod.Scenario | str, *, time_limit_s: float | None = None,
        on_progress: Callable[[float], None] | None = None, taps: dict[str, Callable[[Any], None]] | None = None,
        stop_when: Callable[[], bool] | None = None, timing: Timing | None = None,
        measure: bool = False) -> InprocRun:
    if isinstance(sc, str):
        sc = scenario_mod.load(sc)
    configs = service_configs(sc, "asv1", "tcp/127.0.0.1:0", 1.0, Path("."), recording_id="inproc")
    bus = MemoryTransport(timing or DEFAULT_TIMING, measure=measure)
    for name in ("plant", *CONTROL_SERVICES):
        bus.add(service_class(name), configs[name].params, sim_clock=name != "plant")
    ev = Evaluation(vehicle_radius_m=sc.vehicle.radius_m)
    paths: list = []
    observers: dict[str, list[Callable[[Any], None]]] = {
        "sim/truth": [ev.on_truth], "planning/path": [ev.on_path, paths.append],
        "control/guidance": [ev.on_guidance], "perception/tracks": [ev.tracks.on_tracks],
        "nav/pose": [lambda msg: setattr(ev, "estimate", (msg.x_m, msg.y_m))]}
    for suffix, fn in (taps or {}).items():
        observers.setdefault(suffix, []).append(fn)
    for suffix, fns in observers.items():
        def observe(payload, fns=fns, message=K.TOPICS[suffix].message):
            msg = decode(message, payload)
            for fn in fns:
                fn(msg)
        bus.taps[suffix] = [observe]

    plant = bus.service("plant")
    dt = plant.params.dt_s
    limit = time_limit_s if time_limit_s is not None else sc.time_limit_s
    bus.inject("mission/current", sc.mission_message("inproc"), at_s=0.0)
    plant.started = True
    outcome = "time_limit"
    steps = 0
    while True:
        steps += 1
        bus.run_until(steps * dt)
        t = plant.world.t
        if on_progress and steps % 500 == 0:
            on_progress(t)
        if ev.arrived_at_s is not None and t >= ev.arrived_at_s + SETTLE_S:
            outcome = "arrived"
            break
        if ev.unreachable_at_s is not None and t >= ev.unreachable_at_s + SETTLE_S:
            outcome = "goal_unreachable"
            break
        if steps * dt >= limit - 1e-9 or (stop_when is not None and stop_when()):
            break
    result = _summarise(sc, ev, outcome, wall_run_s=math.nan)
    result["scenario"] = sc.name
    return InprocRun(sc, ev, result, paths, {name: slot.work_wall_s for name, slot in bus.slots.items()})
