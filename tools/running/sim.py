"""`sonarnav sim`: a Zenoh router on loopback and every service as its own process, a
scenario run to its end, everything stopped, a summary, result.json and recording.rrd.

The launcher itself is a bus client like a shore station: it publishes the mission,
starts the simulated clock and evaluates the run from the simulator's truth stream.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from ...schemas import DecodeError, decode, encode
from ...schemas import keys as K
from ...schemas import messages as m
from ...services.shell.config import ConfigError, to_dict, to_toml
from ...services.plant.faults import Fault
from ...services.shared.evaluation import EncounterLog, TrackAudit, WallClearance, inoffensive_distance
from ...services.shell.registry import service_class
from ...services.shell.runtime import RuntimeConfig, ZenohConfig, config_class, zenoh_config
from . import scenario as scenario_mod
from ..field import hil

MISSION_SERVICES = ("segmentation", "planner", "guidance", "estimator")
STOP_TIMEOUT_S = 2.0
# The restart policy of the systemd units (deploy/): Restart=on-failure, RestartSec=0.5,
# StartLimitBurst=5 within StartLimitIntervalSec=60.
RESTART_SEC = 0.5
START_LIMIT_BURST = 5
START_LIMIT_INTERVAL_S = 60.0
NOT_RESTARTED = ("plant",)  # the simulated world itself: restarting it would reset the world
SETTLE_S = 3.0  # simulated seconds run on after arrival, so the recording shows the vehicle at rest
# A service acting on inputs older than this (simulated seconds: five pings) has fallen behind
# the simulated clock: the machine does not keep up with the run's --speed.
BEHIND_S = 0.5
# Wall seconds the monitor may take, once a run is over, to record what it has queued.
RECORDING_CATCH_UP_S = 30.0
PING_KEYS = ("sensors/sonar/ping", "perception/obstacles")  # one per ping, for segmentation and the planner


class SimError(RuntimeError):
    pass


def free_port(kind: str = "tcp", host: str = "127.0.0.1") -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM if kind == "udp" else socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def service_configs(sc: scenario_mod.Scenario, vehicle: str, endpoint: str, speed: float, out: Path,
                    recording_id: str, viewer_url: str = "") -> dict[str, Any]:
    """The configuration of every service for a scenario, as `sonarnav service` reads it."""
    from ...services.actuator.service import ActuatorServiceParams
    from ...services.monitor.service import MonitorParams
    from ...services.plant.service import PlantParams
    from ...services.segmentation.service import SegmentationServiceParams
    from ...services.sonar.service import SonarServiceParams

    params = {
        "plant": PlantParams(speed=speed, start_m=sc.mission.start_m, start_heading_deg=sc.start_heading_deg,
                             seed=sc.seed, vehicle=sc.vehicle, sensors=sc.sensors_with_origin(),
                             obstacles=sc.obstacles, walls=sc.walls),
        "sonar": SonarServiceParams(rate_hz=sc.sonar_rate_hz, seed=sc.seed + 1000, sonar=sc.sonar),
        "segmentation": SegmentationServiceParams(default_protection_radius_m=sc.mission.protection_radius_m,
                                                  segmentation=sc.segmentation),
        "planner": sc.planner,
        "guidance": sc.guidance,
        "actuator": ActuatorServiceParams(actuator=sc.actuator),
        "estimator": sc.estimator,
        "monitor": MonitorParams(recording_path=str(out / "recording.rrd"), recording_id=recording_id,
                                 viewer_url=viewer_url),
    }
    configs = {}
    for name, p in params.items():
        cls = config_class(service_class(name))
        rt = {"vehicle": vehicle, "clock": "wall" if name in ("plant", "monitor") else "sim",
              "state_dir": str(out / "state")}  # what a restarted service takes back
        configs[name] = cls(zenoh=ZenohConfig(connect=(endpoint,)), runtime=RuntimeConfig(**rt), params=p)
    return configs


@dataclass
class Evaluation:
    """What the launcher learns from the bus while the scenario runs."""

    vehicle_radius_m: float = 0.5
    sim_time_s: float = 0.0
    running: bool = False  # the plant has started: it sends the truth only then
    position: tuple[float, float] = (0.0, 0.0)
    heading_rad: float = 0.0
    min_id_m: float = math.inf
    min_id_time_s: float = -1.0
    collided: bool = False
    collision_time_s: float = -1.0
    max_abs_heading_deg: float = 0.0
    replans: int = 0
    no_path_replans: int = 0
    no_path_reasons: dict[str, int] = field(default_factory=dict)
    plan_reasons: dict[str, int] = field(default_factory=dict)  # every plan's Path.reason ("" a plan to the goal)
    # when the plans' reason changed, [simulated s, reason]: how a run that ended badly got there
    plan_reason_changes: list[list] = field(default_factory=list)
    first_no_path_s: float = -1.0
    arrived_at_s: float | None = None
    arrivals_undone: int = 0  # arrivals guidance left again, to get out of a vessel's way
    guidance_state: str = ""
    guidance_states: set[str] = field(default_factory=set)  # every state guidance was in
    slowed_for: dict[str, int] = field(default_factory=dict)  # guidance commands per reason the surge was cut
    arrived_by: str = ""
    unreachable_at_s: float | None = None  # when guidance held with the goal declared unreachable
    estimated_distance_at_arrival_m: float = -1.0
    max_picture_age_s: float = 0.0
    estimate: tuple[float, float] | None = None
    statuses: dict[str, m.Status] = field(default_factory=dict)
    behind_windows: dict[str, int] = field(default_factory=dict)  # statuses in a row over BEHIND_S, by service
    behind_s: dict[str, float] = field(default_factory=dict)  # the oldest input while behind, by service
    behind_from_s: dict[str, float] = field(default_factory=dict)  # when each was first found behind (simulated)
    # each service's (wall time, CPU seconds) from its first status under way and its latest
    first_cpu: dict[str, tuple[float, float]] = field(default_factory=dict)
    last_cpu: dict[str, tuple[float, float]] = field(default_factory=dict)

    def on_status(self, st: m.Status) -> None:
        """Behind is sustained: two statuses in a row (a second each) over BEHIND_S. One alone
        is a hiccup, such as the first ping of a run while every process starts at once."""
        name = st.instance or st.service
        self.statuses[name] = st
        if st.stamp_s > 0 and "cpu_s" in st.detail:
            self.last_cpu[name] = (time.monotonic(), st.detail["cpu_s"])
            self.first_cpu.setdefault(name, self.last_cpu[name])
        if lag_of(st) > BEHIND_S:
            self.behind_windows[name] = self.behind_windows.get(name, 0) + 1
            if self.behind_windows[name] >= 2:
                self.behind_s[name] = max(self.behind_s.get(name, 0.0), lag_of(st))
                self.behind_from_s.setdefault(name, st.stamp_s)
        else:
            self.behind_windows[name] = 0
    trace: list[tuple] = field(default_factory=list)
    last_trace_s: float = -math.inf
    encounters: EncounterLog | None = None
    wall_clearance: WallClearance = field(default_factory=WallClearance)
    tracks: TrackAudit = field(default_factory=TrackAudit)  # what the planner took for moving

    def __post_init__(self):
        self.encounters = EncounterLog(self.vehicle_radius_m)

    def on_truth(self, t: m.Truth) -> None:
        self.running = True
        self.sim_time_s = max(self.sim_time_s, t.stamp_s)
        self.position = (t.x_m, t.y_m)
        self.heading_rad = t.heading_rad
        self.max_abs_heading_deg = max(self.max_abs_heading_deg, abs(math.degrees(t.heading_rad)))
        ids = [inoffensive_distance(self.position, t.vehicle_radius_m, (o.x_m, o.y_m), o.radius_m)
               for o in t.obstacles]
        d = min(ids + [self.wall_clearance(t)])
        if d < self.min_id_m:
            self.min_id_m, self.min_id_time_s = d, t.stamp_s
        if d < 0 and not self.collided:
            self.collided, self.collision_time_s = True, t.stamp_s
        self.encounters.update(t.stamp_s, t.x_m, t.y_m, t.heading_rad, t.surge_m_s, t.obstacles)
        self.tracks.on_truth(t)
        if t.stamp_s - self.last_trace_s >= 0.1 - 1e-9:
            self.last_trace_s = t.stamp_s
            est = self.estimate or (math.nan, math.nan)
            self.trace.append((round(t.stamp_s, 3), t.x_m, t.y_m, math.degrees(t.heading_rad), est[0], est[1],
                               d if math.isfinite(d) else math.nan, t.thrust_left, t.thrust_right))

    def on_path(self, p: m.Path) -> None:
        self.replans += 1
        self.plan_reasons[p.reason] = self.plan_reasons.get(p.reason, 0) + 1
        if not self.plan_reason_changes or self.plan_reason_changes[-1][1] != p.reason:
            self.plan_reason_changes.append([round(p.stamp_s, 2), p.reason])
        if not p.path_found:
            self.no_path_replans += 1
            self.no_path_reasons[p.reason] = self.no_path_reasons.get(p.reason, 0) + 1
            if self.first_no_path_s < 0:
                self.first_no_path_s = p.stamp_s

    def on_guidance(self, g: m.GuidanceCommand) -> None:
        self.guidance_state = g.state
        self.guidance_states.add(g.state)
        if g.slowed_for:
            self.slowed_for[g.slowed_for] = self.slowed_for.get(g.slowed_for, 0) + 1
        self.max_picture_age_s = max(self.max_picture_age_s, g.picture_age_s)
        if g.state == "goal_unreachable" and self.unreachable_at_s is None:
            self.unreachable_at_s = g.stamp_s
        if g.state == "tracking" and self.arrived_at_s is not None:
            self.arrived_at_s = None  # an arrival undone (out of a vessel's way) is no arrival yet
            self.arrivals_undone += 1
        if g.state == "arrived" and self.arrived_at_s is None:
            self.arrived_at_s = g.stamp_s
            self.arrived_by = g.arrived_by
            self.estimated_distance_at_arrival_m = g.distance_to_goal_m


class Launcher:
    """Starts and stops the processes of one run."""

    def __init__(self, out: Path):
        self.out = out
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Any] = {}
        self.args: dict[str, list[str]] = {}
        self.restarts: dict[str, list[float]] = {}
        self.pending: dict[str, float] = {}  # name -> when to restart
        self.stopped: dict[str, dict] = {}  # name -> how it ended
        (out / "logs").mkdir(parents=True, exist_ok=True)
        (out / "config").mkdir(parents=True, exist_ok=True)

    def _spawn(self, name: str, args: list[str]) -> None:
        self.args[name] = args
        log = open(self.out / "logs" / f"{name}.log", "ab")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.procs[name] = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", *args], stdout=log,
                                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env)
        self.logs[name] = log

    def start_router(self, endpoint: str, extra_listen: tuple[str, ...] = ()) -> None:
        args = ["router", "--listen", endpoint]
        for ep in extra_listen:
            args += ["--listen", ep]
        if extra_listen:  # a shore may connect: every interface but loopback is the radio
            for dev in sorted(p.name for p in Path("/sys/class/net").iterdir() if p.name != "lo"):
                args += ["--radio-interface", dev]
        self._spawn("router", args)
        host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            if self.procs["router"].poll() is not None:
                raise SimError(f"the router exited at start; see {self.out / 'logs' / 'router.log'}")
            try:
                with socket.create_connection((host, int(port)), timeout=0.2):
                    return
            except OSError:
                time.sleep(0.05)
        raise SimError(f"the router did not listen on {endpoint} within 20 s")

    def start_service(self, name: str, cfg: Any, service: str | None = None) -> None:
        """Process `name` runs `service` (by default the service of that name)."""
        path = self.out / "config" / f"{name}.toml"
        path.write_text("# written by sonarnav sim\n" + to_toml(to_dict(cfg)))
        self._spawn(name, ["service", service or name, "--config", str(path)])

    def dead(self) -> dict[str, int]:
        return {n: p.returncode for n, p in self.procs.items() if p.poll() is not None and n not in self.pending}

    def supervise(self, say) -> None:
        """Restart what failed, as systemd would (Restart=on-failure); raises SimError when a
        process may not be restarted or has failed too often."""
        now = time.monotonic()
        for name, code in self.dead().items():
            if code == 0 or name in NOT_RESTARTED:
                raise SimError(_died(self, self.out))
            recent = [t for t in self.restarts.get(name, []) if now - t < START_LIMIT_INTERVAL_S]
            if len(recent) >= START_LIMIT_BURST:
                raise SimError(f"{name} failed {len(recent)} times within {START_LIMIT_INTERVAL_S:.0f} s; "
                               + _died(self, self.out))
            self.logs[name].close()
            self.pending[name] = now + RESTART_SEC
            say(f"  {name} exited with code {code}; restarting in {RESTART_SEC} s")
        for name, when in list(self.pending.items()):
            if now >= when:
                del self.pending[name]
                self.restarts.setdefault(name, []).append(now)
                self._spawn(name, self.args[name])

    def kill(self, name: str) -> int:
        p = self.procs[name]
        p.send_signal(signal.SIGKILL)
        return p.pid
    def stop(self, names: list[str]) -> dict[str, dict]:
        """SIGTERM, then SIGKILL after STOP_TIMEOUT_S; reports how each one ended (one stopped
        before, as it ended then)."""
        names = [n for n in names if n in self.procs]
        report = {n: self.stopped[n] for n in names if n in self.stopped}
        names = [n for n in names if n not in self.stopped]
        t0 = time.monotonic()
        for n in names:
            p = self.procs[n]
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for n in names:
            p = self.procs[n]
            clean = True
            try:
                p.wait(timeout=max(0.05, STOP_TIMEOUT_S - (time.monotonic() - t0)))
            except subprocess.TimeoutExpired:
                clean = False
                p.kill()
                p.wait()
            report[n] = self.stopped[n] = {"exit_code": p.returncode,
                                           "stopped_within_s": round(time.monotonic() - t0, 3), "clean": clean}
            self.logs[n].close()
        return report

    def stop_services(self) -> dict[str, dict]:
        """Every process but the monitor and the router."""
        return self.stop([n for n in self.procs if n not in ("router", "monitor")])

    def stop_all(self) -> dict[str, dict]:
        """The services, the monitor once they have stopped (it records what they sent last),
        and the router."""
        report = self.stop_services()
        report.update(self.stop(["monitor"]))
        report.update(self.stop(["router"]))
        return report


def _say(quiet: bool, text: str) -> None:
    if not quiet:
        print(text, file=sys.stderr, flush=True)


def run(scenario_name: str, out_dir: str, speed: float = 5.0, vehicle: str = "asv1", quiet: bool = False,
        startup_timeout_s: float = 120.0, viewer_url: str = "", faults: list[tuple[str, float]] = (),
        link: tuple[str, ...] = (), sonar_83b: bool = False, instruments: tuple[str, ...] = (),
        instrument_faults: tuple[str, ...] = (), sonar_oculus: bool = False, sonar_file: str = "",
        record: bool = True) -> dict:
    """Run a scenario; `faults` are (service, simulated time) pairs: that service gets a
    SIGKILL then (a fault drill: the launcher restarts it as systemd would). `link`: more
    endpoints for the router to listen on, for a shore station to connect to. `sonar_83b`:
    the simulated head ("sonar-head") sends its pings as 83B datagrams over UDP, as
    DeltaT.exe does, and the sonar service publishes what it receives. `sonar_oculus`: the
    head is an Oculus M-series on TCP (its status broadcast on UDP), the sonar service its
    client. `sonar_file`: the sonar service plays a recording (83B, ARIS, an Oculus stream) as
    the boat's sonar, over and over, while the world and the boat are simulated. `instruments`
    (tools/field/hil.py): the GPS, heading and thrusters speak their real protocols, and
    their adapters run with deploy/boat's configuration files; `instrument_faults` make them
    misbehave ("KIND@T0-T1", simulated seconds; services/plant/faults.py). `record` False: no
    monitor and no recording, as on a boat whose monitor is ashore (studies that compare runs)."""
    import zenoh

    sc = scenario_mod.load(scenario_name)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mission = sc.mission_message()
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    configs = service_configs(sc, vehicle, endpoint, speed, out, recording_id=mission.mission_id,
                              viewer_url=viewer_url)
    if not record:
        del configs["monitor"]
    if sonar_83b:
        udp = f"127.0.0.1:{free_port('udp')}"
        head = configs["sonar"]
        configs["sonar-head"] = replace(head, params=replace(head.params, emit_83b=udp, publish=False),
                                        runtime=replace(head.runtime, instance="sonar-head"))
        configs["sonar"] = replace(head, params=replace(head.params, source="udp", listen=udp))
    if sonar_oculus:
        if sonar_83b:
            raise ConfigError("--sonar-83b and --sonar-oculus: one sonar link at a time")
        tcp, udp = free_port(), free_port("udp")
        head = configs["sonar"]
        served = replace(head.params.oculus, serve=f"127.0.0.1:{tcp}", status_to=f"127.0.0.1:{udp}")
        configs["sonar-head"] = replace(head, params=replace(head.params, oculus=served, publish=False),
                                        runtime=replace(head.runtime, instance="sonar-head"))
        client = replace(head.params.oculus, address="auto", status_listen=f"127.0.0.1:{udp}", tcp_port=tcp)
        configs["sonar"] = replace(head, params=replace(head.params, source="oculus", oculus=client))
    if sonar_file:
        if sonar_83b or sonar_oculus:
            raise ConfigError("--sonar-file and --sonar-83b or --sonar-oculus: one sonar at a time")
        head, path = configs["sonar"], str(Path(sonar_file).resolve())
        try:
            configs["sonar"] = replace(head, params=replace(head.params, source="file", path=path, loop=True))
        except ValueError as exc:
            raise ConfigError(f"--sonar-file: {exc}") from None
    if instrument_faults and not instruments:
        raise ConfigError("--instrument-fault needs --instruments (the instruments that misbehave)")
    for text in instrument_faults:
        try:
            Fault.parse(text)
        except ValueError as exc:
            raise ConfigError(str(exc).replace("--fault", "--instrument-fault")) from None
    if instruments:
        boat, simulated = hil.boat_configs(tuple(instruments), out, endpoint, vehicle, free_port,
                                           faults=tuple(instrument_faults))
        plant = configs["plant"]
        configs["plant"] = replace(plant, params=replace(plant.params, instruments=simulated))
        configs.update(boat)
    launcher = Launcher(out)
    ev = Evaluation(vehicle_radius_m=sc.vehicle.radius_m)
    lock = threading.Lock()
    alive: set[str] = set()
    wall0 = time.monotonic()
    result: dict[str, Any] = {"scenario": sc.name, "mission_id": mission.mission_id, "speed": speed,
                              "instruments": list(instruments)}
    adapters = [n for n in ("gps", "heading", "ais", "actuator") if instruments and n in configs
                and (n != "actuator" or configs[n].params.driver != "sim")]
    error = ""
    try:
        _say(quiet, f"sonarnav sim {sc.name}: router on {endpoint}, {len(configs)} services, speed ×{speed:g}")
        launcher.start_router(endpoint, tuple(link))
        for name, cfg in configs.items():
            launcher.start_service(name, cfg, service="sonar" if name == "sonar-head" else name)
        with zenoh.open(zenoh_config(ZenohConfig(connect=(endpoint,)))) as session:
            def sub(suffix, handler):
                cls = K.TOPICS[suffix].message

                def cb(sample):
                    try:
                        msg = decode(cls, sample.payload.to_bytes())
                    except DecodeError:
                        return
                    with lock:
                        handler(msg)

                return session.declare_subscriber(K.key(vehicle, suffix), cb)

            def on_status(sample):
                try:
                    st = decode(m.Status, sample.payload.to_bytes())
                except DecodeError:
                    return
                with lock:
                    ev.on_status(st)

            def on_alive(sample):
                name = str(sample.key_expr).rsplit("/", 1)[-1]
                with lock:
                    (alive.add if sample.kind == zenoh.SampleKind.PUT else alive.discard)(name)

            def on_pose(msg):
                ev.estimate = (msg.x_m, msg.y_m)

            subs = [sub("sim/truth", ev.on_truth), sub("planning/path", ev.on_path),
                    sub("perception/tracks", ev.tracks.on_tracks),
                    sub("control/guidance", ev.on_guidance), sub("nav/pose", on_pose),
                    session.declare_subscriber(f"{K.PREFIX}/{vehicle}/{K.STATUS}/*", on_status),
                    session.liveliness().declare_subscriber(f"{K.PREFIX}/{vehicle}/{K.ALIVE}/*", on_alive,
                                                            history=True)]
            mission_pub = session.declare_publisher(K.key(vehicle, "mission/current"),
                                                    congestion_control=zenoh.CongestionControl.BLOCK)
            control_pub = session.declare_publisher(K.key(vehicle, "sim/control"),
                                                    congestion_control=zenoh.CongestionControl.BLOCK)

            # 1. every service up (liveliness), 2. every one has the mission, 3. start the clock.
            deadline = time.monotonic() + startup_timeout_s
            while True:
                with lock:
                    missing = sorted(set(configs) - alive)
                if not missing:
                    break
                if launcher.dead():
                    raise SimError(_died(launcher, out))
                if time.monotonic() > deadline:
                    raise SimError(f"services not up after {startup_timeout_s:.0f} s: {', '.join(missing)}")
                time.sleep(0.05)
            _say(quiet, f"  all services up after {time.monotonic() - wall0:.1f} s; sending the mission")
            payload = encode(mission)
            while True:
                mission_pub.put(payload)
                with lock:
                    waiting = [s for s in MISSION_SERVICES
                               if s not in ev.statuses or ev.statuses[s].mission_id != mission.mission_id]
                    waiting += [f"{s} (its instrument)" for s in adapters
                                if s not in ev.statuses or not hil.linked(ev.statuses[s])]
                if not waiting:
                    break
                if launcher.dead():
                    raise SimError(_died(launcher, out))
                if time.monotonic() > deadline:
                    raise SimError(f"services did not take the mission: {', '.join(waiting)}")
                time.sleep(0.2)
            start_wall = time.monotonic()
            next_mission = next_progress = start_wall
            warned: dict[str, float] = {}
            wall_limit = start_wall + sc.time_limit_s / speed * 4 + 60
            outcome = "time_limit"
            todo_faults = sorted(faults, key=lambda f: f[1])
            fault_log = []
            while True:
                now = time.monotonic()
                with lock:
                    running, t, arrived, unreachable = ev.running, ev.sim_time_s, ev.arrived_at_s, ev.unreachable_at_s
                    snapshot = (ev.position, ev.replans, ev.no_path_replans, ev.min_id_m)
                if not running:
                    control_pub.put(encode(m.SimControl(command="start", mission_id=mission.mission_id)))
                if now >= next_mission:  # re-sent for services that restart mid-run
                    mission_pub.put(payload)
                    next_mission = now + 1.0
                if now >= next_progress:
                    pos, replans, no_path, min_id = snapshot
                    gx, gy = sc.mission.goal_m
                    _say(quiet, f"  t = {t:6.1f} s  position ({pos[0]:6.2f}, {pos[1]:6.2f}) m  "
                                f"to goal {math.hypot(gx - pos[0], gy - pos[1]):5.2f} m  "
                                f"replans {replans} (no path {no_path})  min ID {min_id:.2f} m")
                    next_progress = now + 2.0
                if arrived is not None and t >= arrived + SETTLE_S:
                    outcome = "arrived"
                    break
                if unreachable is not None and t >= unreachable + SETTLE_S:
                    outcome = "goal_unreachable"  # held at a safe place, the shore told
                    break
                if t >= sc.time_limit_s:
                    break
                with lock:
                    behind = {n: ev.statuses[n] for n, k in ev.behind_windows.items() if k >= 2}
                for name, st in sorted(behind.items()):
                    if now >= warned.get(name, 0.0):
                        how = (f"acts on inputs {st.input_age_s:.2f} s old" if st.input_age_s >= st.tick_late_s else
                               f"ticks {st.tick_late_s:.2f} s late")
                        _say(quiet, f"  BEHIND at t = {t:.1f} s: {name} {how} (simulated): this "
                                    f"machine does not keep up with --speed {speed:g}")
                        warned[name] = now + 5.0
                while todo_faults and t >= todo_faults[0][1]:
                    name, _ = todo_faults.pop(0)
                    pid = launcher.kill(name)
                    fault_log.append({"service": name, "sim_time_s": round(t, 2), "pid": pid, "signal": "SIGKILL"})
                    _say(quiet, f"  fault drill: SIGKILL to {name} (pid {pid}) at t = {t:.1f} s")
                launcher.supervise(lambda text: _say(quiet, text))
                if now > wall_limit:
                    raise SimError(f"the simulation stalled: {t:.1f} s simulated after "
                                   f"{now - start_wall:.0f} s of wall time")
                time.sleep(0.05)
            wall_run = time.monotonic() - start_wall
            with lock:
                statuses = dict(ev.statuses)
                first_cpu, last_cpu = dict(ev.first_cpu), dict(ev.last_cpu)
                result.update(_summarise(sc, ev, outcome, wall_run))
            result["faults"] = fault_log
            result["restarts"] = {n: len(ts) for n, ts in launcher.restarts.items()}
            if "monitor" in launcher.procs:
                result.update(_let_the_recording_catch_up(launcher, ev, lock, lambda text: _say(quiet, text)))
            for s in subs:
                s.undeclare()
        result["rejected_messages"] = {n: sum(s.rejected.values()) for n, s in statuses.items()}
        result.update(lag_summary(statuses, ev.behind_s, ev.behind_from_s))
        result["cpu_cores"] = cpu_cores(first_cpu, last_cpu)
        if adapters:
            result["instrument_status"] = {n: statuses[n].detail for n in adapters if n in statuses}
    except SimError as exc:
        error = str(exc)
    finally:
        result["shutdown"] = launcher.stop_all()
    result["wall_time_total_s"] = round(time.monotonic() - wall0, 2)
    result["error"] = error
    if record:
        result["recording"] = str(out / "recording.rrd")
    (out / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    if ev.trace:
        with open(out / "trajectory.csv", "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["t_s", "x_m", "y_m", "heading_deg", "est_x_m", "est_y_m", "min_id_m", "thrust_left",
                        "thrust_right"])
            w.writerows(ev.trace)
    return result


def _died(launcher: Launcher, out: Path) -> str:
    dead = launcher.dead()
    parts = []
    for name, code in dead.items():
        tail = (out / "logs" / f"{name}.log").read_text(errors="replace").strip().splitlines()[-3:]
        parts.append(f"{name} exited with code {code}: " + " | ".join(tail))
    return "; ".join(parts)


def _summarise(sc: scenario_mod.Scenario, ev: Evaluation, outcome: str, wall_run_s: float) -> dict:
    gx, gy = sc.mission.goal_m
    err = math.hypot(ev.position[0] - gx, ev.position[1] - gy)
    heading_26 = next((row[3] for row in ev.trace if row[0] >= 26.0), math.nan)
    est_err = math.dist(ev.estimate, ev.position) if ev.estimate is not None else None
    path_m = sum(math.dist(a[1:3], b[1:3]) for a, b in zip(ev.trace, ev.trace[1:]))
    straight_m = math.dist(sc.mission.start_m, sc.mission.goal_m)
    return {
        "outcome": outcome,
        "reached_goal": outcome == "arrived" and err <= sc.mission.waypoint_radius_m,
        "ended": _ended(sc, ev, outcome, err),
        "arrived_by": ev.arrived_by or None,
        "estimate_error_m": round(est_err, 3) if est_err is not None else None,
        "final_position_m": [round(ev.position[0], 3), round(ev.position[1], 3)],
        "final_position_error_m": round(err, 3),
        "time_to_goal_s": round(ev.arrived_at_s, 2) if ev.arrived_at_s is not None else None,
        # the way sailed (every 0.1 s), and against the straight line from start to goal
        "path_length_m": round(path_m, 2),
        "path_over_straight": round(path_m / straight_m, 3) if straight_m > 0 else None,
        "arrivals_undone": ev.arrivals_undone,
        "goal_unreachable_at_s": round(ev.unreachable_at_s, 2) if ev.unreachable_at_s is not None else None,
        "min_inoffensive_distance_m": round(ev.min_id_m, 3) if math.isfinite(ev.min_id_m) else None,
        "min_inoffensive_distance_time_s": round(ev.min_id_time_s, 2),
        "collided": ev.collided,
        "collision_time_s": ev.collision_time_s if ev.collided else None,
        "sim_time_s": round(ev.sim_time_s, 2),
        "wall_time_s": round(wall_run_s, 2),
        "replans": ev.replans,
        "no_path_replans": ev.no_path_replans,
        "no_path_reasons": ev.no_path_reasons,
        "plan_reasons": dict(sorted(ev.plan_reasons.items())),
        "plan_reason_changes": ev.plan_reason_changes,
        "first_no_path_s": round(ev.first_no_path_s, 2) if ev.first_no_path_s >= 0 else None,
        "max_abs_heading_deg": round(ev.max_abs_heading_deg, 2),
        "heading_at_26s_deg": round(heading_26, 2) if math.isfinite(heading_26) else None,
        "guidance_states": sorted(ev.guidance_states),
        # a computer (or a sonar) that fell behind: guidance slowed down, or stopped, for it
        "slowed_for_lag": ev.slowed_for.get("lag", 0) > 0,
        "slowed_for_lag_commands": ev.slowed_for.get("lag", 0),
        "slowed_for": dict(sorted(ev.slowed_for.items())),
        "max_picture_age_s": round(ev.max_picture_age_s, 2),
        # each moving obstacle: the rules' situation, the closest approach and the side passed on
        "encounters": ev.encounters.summary(),
        # the tracks taken for moving: on a static object (a pile for a vessel), and how far
        # from every object one got (a ghost)
        "tracks": ev.tracks.summary(),
    }


def _ended(sc: scenario_mod.Scenario, ev: Evaluation, outcome: str, err: float) -> str:
    """How the run ended, in words: what result.json's outcome and reached_goal stand for."""
    r = sc.mission.waypoint_radius_m
    if ev.collided:
        return f"collided at {ev.collision_time_s:.1f} s"
    if outcome == "arrived":
        how = ("within the hit radius" if ev.arrived_by == "hit_radius"
               else "by the slip radius (getting farther near the goal)")
        seen = (f"; the estimate put it {ev.estimated_distance_at_arrival_m:.2f} m away"
                if ev.estimated_distance_at_arrival_m >= 0 else "")
        verdict = "inside" if err <= r else "outside"
        return f"guidance arrived {how}; it ended {err:.2f} m from the goal, {verdict} the {r:g} m hit radius{seen}"
    if outcome == "goal_unreachable":
        return (f"the planner found the goal unreachable; guidance held {err:.2f} m from it from "
                f"{ev.unreachable_at_s:.1f} s")
    return f"{outcome.replace('_', ' ')} ({ev.guidance_state or 'no guidance'}), {err:.2f} m from the goal"


def _let_the_recording_catch_up(launcher: Launcher, ev: Evaluation, lock, say) -> dict:
    """Stops every service but the monitor and the router, then waits (up to
    RECORDING_CATCH_UP_S) until the monitor reports nothing queued: at a high --speed it gives
    way to the control services and falls behind. What the recording lacks, for result.json."""
    launcher.stop_services()
    with lock:
        before = ev.statuses.get("monitor")
    deadline = time.monotonic() + RECORDING_CATCH_UP_S
    told = False
    while True:
        with lock:
            st = ev.statuses.get("monitor")
        queued = int(st.detail.get("queued", 0)) if st is not None else 0
        # a status sent since the others stopped (one from before does not count what they sent last)
        if (st is not before and queued == 0) or time.monotonic() > deadline \
                or launcher.procs["monitor"].poll() is not None:
            break
        if not told and queued >= 100:  # (a few, the last pass's, are not worth a line)
            say(f"  the recording is {queued} messages behind the run: waiting for the monitor to write them")
            told = True
        time.sleep(0.1)
    dropped = sum(st.overwritten.values()) if st is not None else 0
    return {"recording_dropped_messages": dropped, "recording_unwritten_messages": queued}


def cpu_cores(first: dict[str, tuple[float, float]], last: dict[str, tuple[float, float]]) -> dict:
    """The cores each service kept busy from its first status under way to its last of the
    run (start-up, the compilation of its kernels, left out): CPU seconds per wall second."""
    return {name: round((last[name][1] - cpu0) / (last[name][0] - t0), 3)
            for name, (t0, cpu0) in sorted(first.items()) if last[name][0] > t0}


def busiest(cores: dict[str, float], most: int) -> str:
    """"monitor 0.61, sonar 0.26, …": the services keeping the most cores busy, the busiest first."""
    ranked = sorted(cores.items(), key=lambda kv: -kv[1])
    return ", ".join(f"{n} {c:.2f}" for n, c in ranked[:most]) + (", …" if len(ranked) > most else "")


def lag_of(st: m.Status) -> float:
    """How far a service lagged the simulated clock since its last status: the oldest input it
    acted on, or its latest tick (a periodic service whose inputs are always fresh, the
    sonar on the latest truth, falls behind by ticking late)."""
    return max(st.input_age_s, st.tick_late_s)


def lag_summary(statuses: dict[str, m.Status], behind_s: dict[str, float],
                behind_from_s: dict[str, float]) -> dict:
    """How far each service lagged the simulated clock (the oldest input it acted on, the
    latest tick), which fell behind (over BEHIND_S, sustained), by how much and from when (a
    start that every process makes at once, or all along), the pings skipped for a newer
    one, and the ticks a service passed over for falling far behind."""
    ages = {n: st.max_input_age_s for n, st in sorted(statuses.items()) if st.max_input_age_s >= 0}
    return {"max_input_age_s": ages,
            "max_tick_late_s": {n: st.max_tick_late_s for n, st in sorted(statuses.items()) if st.max_tick_late_s >= 0},
            "skipped_ticks": {n: st.ticks_skipped for n, st in sorted(statuses.items()) if st.ticks_skipped},
            "fell_behind": {n: round(a, 3) for n, a in sorted(behind_s.items())},
            "fell_behind_from_s": {n: round(t, 1) for n, t in sorted(behind_from_s.items())},
            # pings the pipeline skipped for a newer one (latest-only): what falling behind costs
            "skipped_pings": {n: sum(st.overwritten.get(k, 0) for k in PING_KEYS) for n, st in sorted(statuses.items())
                              if any(st.overwritten.get(k, 0) for k in PING_KEYS)}}


def summary_text(result: dict) -> str:
    if result.get("error") and "outcome" not in result:
        return f"sonarnav sim {result['scenario']}: FAILED: {result['error']}"
    lines = [f"sonarnav sim {result['scenario']}: {result['outcome']}"]
    if result.get("ended"):
        lines.append(f"  ended                  {result['ended']}")
    lines.append(f"  reached goal           {'yes' if result['reached_goal'] else 'NO'}  "
                 f"(final position ({result['final_position_m'][0]:.2f}, {result['final_position_m'][1]:.2f}) m, "
                 f"error {result['final_position_error_m']:.2f} m)")
    if result["time_to_goal_s"] is not None:
        lines.append(f"  time to goal           {result['time_to_goal_s']:.1f} s simulated")
    mid = result["min_inoffensive_distance_m"]
    lines.append(f"  min inoffensive dist.  {'n/a' if mid is None else f'{mid:.2f} m'}"
                 f"{'  COLLISION at %.1f s' % result['collision_time_s'] if result['collided'] else '  no collision'}")
    lines.append(f"  replans                {result['replans']} ({result['no_path_replans']} without a path"
                 + (f", first at {result['first_no_path_s']:.1f} s" if result['first_no_path_s'] is not None else "")
                 + ")")
    lines.append(f"  max |heading|          {result['max_abs_heading_deg']:.1f} deg")
    for e in result.get("encounters", ()):
        lines.append(f"  vessel {e['obstacle']:<16}{(e['situation'] or 'no risk').replace('_', ' ')}: closest "
                     f"{e['cpa_id_m']:.2f} m clear at {e['cpa_time_s']:.1f} s, passed on our {e['passed_on']}")
    if result.get("slowed_for_lag"):
        lines.append(f"  SLOWED FOR LAG         {result['slowed_for_lag_commands']} guidance commands: the plans' pictures "
                     f"were up to {result['max_picture_age_s']:.1f} s old (the computer fell behind)")
    if result.get("fell_behind"):
        worst = max(result["fell_behind"], key=result["fell_behind"].get)
        since = result.get("fell_behind_from_s", {})
        first = f", first at t = {min(since.values()):.1f} s" if since else ""
        # (the inputs' age when they were that old at some time; else the ticks' lateness)
        late = result.get("max_input_age_s", {}).get(worst, -1.0) < result["fell_behind"][worst] - 1e-3
        how = "ticked up to {:.2f} s late" if late else "acted on inputs up to {:.2f} s old"
        lines.append(f"  FELL BEHIND            {', '.join(result['fell_behind'])}: {worst} "
                     f"{how.format(result['fell_behind'][worst])} (simulated){first}; the machine did not keep up "
                     f"with the speed")
    if result.get("skipped_ticks"):
        lines.append("  SKIPPED TICKS          " + ", ".join(f"{n} {k}" for n, k in result["skipped_ticks"].items())
                     + " (passed over for falling more than five periods behind: the sonar's are pings not made, the "
                     "plant's steps not taken, its simulated clock slower than --speed for as long)")
    lines.append(f"  time                   {result['sim_time_s']:.1f} s simulated in {result['wall_time_s']:.1f} s")
    if result.get("cpu_cores"):
        lines.append(f"  cores                  {sum(result['cpu_cores'].values()):.2f} for the services: "
                     + busiest(result["cpu_cores"], 4))
    lost = result.get("recording_dropped_messages", 0) + result.get("recording_unwritten_messages", 0)
    if lost:
        lines.append(f"  RECORDING INCOMPLETE   the monitor fell behind and did not record {lost} messages "
                     f"({result.get('recording_dropped_messages', 0)} dropped from its full queue, "
                     f"{result.get('recording_unwritten_messages', 0)} still queued when it was stopped)")
    unclean = [n for n, r in result.get("shutdown", {}).items() if not r["clean"]]
    if unclean:
        lines.append(f"  UNCLEAN SHUTDOWN       {', '.join(unclean)} needed SIGKILL")
    if result.get("error"):
        lines.append(f"  ERROR                  {result['error']}")
    return "\n".join(lines)
