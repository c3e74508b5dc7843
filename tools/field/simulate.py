"""`sonarnav instruments simulate`: the boat's instruments without the boat — a GPS, a
heading sensor, a Maestro and an ArduPilot flight controller speaking their real
protocols on pseudo-terminals and loopback sockets, driven by a simulated hull at rest in
the water (it moves when the simulated thrusters are driven). For trying a deployment on
the dock before the hardware is there, and for the fault tests: `--fault KIND@T0-T1`
makes an instrument misbehave from T0 to T1 seconds after start.

Every change of the thrust the simulated thrusters receive (and the first command after
each plug-in) is printed as a line `received LEFT RIGHT at T s` (0-255, 128 neutral), so a
test or an operator sees what the driver sent.
"""

from __future__ import annotations

import signal
import sys
import threading
import time

import numpy as np

from ...services.actuator.maestro import MaestroParams
from ...services.instruments.links import LinkParams
from ...services.plant.core import SensorParams, VehicleParams, VehicleState, World
from ...services.plant.faults import Fault, active
from ...services.plant.instruments import Faults, InstrumentBench, InstrumentSimParams



def parse_at(text: str, kinds: tuple[str, ...], what: str) -> tuple[str, str]:
    kind, _, at = text.partition(":")
    if kind not in kinds or not at:
        raise ValueError(f"--{what} {text!r}: expected one of {', '.join(k + ':WHERE' for k in kinds)}")
    return kind, at


def run(args) -> int:
    sim: dict = {}
    try:
        if args.gps:
            sim["gps"], sim["gps_at"] = parse_at(args.gps, ("nmea-serial", "nmea-udp", "gpsd"), "gps")
        if args.heading:
            sim["heading"], sim["heading_at"] = parse_at(args.heading, ("nmea-serial", "nmea-udp"), "heading")
            sim["heading_sentence"] = args.heading_sentence
        if args.maestro:
            sim["thrusters"] = "maestro"
            sim["maestro"] = MaestroParams(link=LinkParams(kind="serial", device=args.maestro, baud=115200))
        if args.autopilot:
            sim.update(autopilot_at=args.autopilot, autopilot_mode=args.autopilot_mode,
                       autopilot_armed=not args.disarmed)
        params = InstrumentSimParams(**sim)
        faults = [Fault.parse(f) for f in args.fault]
        lat, _, lon = args.origin.partition(",")
        origin = (float(lat), float(lon))
    except ValueError as exc:
        print(f"sonarnav instruments simulate: {exc}", file=sys.stderr)
        return 2
    if not sim:
        print("sonarnav instruments simulate: nothing to simulate: give --gps, --heading, --maestro or --autopilot",
              file=sys.stderr)
        return 2
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    world = World(VehicleParams(), (), SensorParams(gps_noise_m=args.gps_noise_m, origin_lat_deg=origin[0],
                                                    origin_lon_deg=origin[1]),
                  VehicleState(), rng=np.random.default_rng(args.seed))
    bench = InstrumentBench(world, params, gps_period_s=1.0 / args.gps_rate_hz,
                            heading_period_s=1.0 / args.heading_rate_hz, faults=Faults())
    print(f"simulating: {', '.join(f'{k}={v}' for k, v in sim.items() if k != 'maestro')}"
          + (f", maestro={args.maestro}" if args.maestro else ""), flush=True)
    dt = 0.01
    t0 = time.monotonic()
    last_thrust = None
    bench_faults: set[str] = set()
    try:
        while not stop.is_set():
            t = time.monotonic() - t0
            if args.duration and t >= args.duration:
                break
            kinds = active(faults, t)
            if kinds != bench_faults:
                print(f"faults at {t:.2f} s: {', '.join(sorted(kinds)) or 'none'}", flush=True)
                if "unplug" in bench_faults and "unplug" not in kinds:
                    last_thrust = None  # plugged in again: its first command is printed whatever it is
                bench_faults = kinds
                bench.set_faults(kinds)
            world.step(dt)
            bench.step(time.time())
            while bench.received:
                got = bench.received.popleft()
                if got != last_thrust:
                    print(f"received {got[0]} {got[1]} at {t:.3f} s", flush=True)
                last_thrust = got
            stop.wait(max(0.0, t0 + world.t - time.monotonic()))
    finally:
        bench.close()
        print(f"stopped after {time.monotonic() - t0:.1f} s", flush=True)
    return 0
