"""`sonarnav sim`: a scenario, every service its own process over Zenoh."""

from __future__ import annotations

import json
import sys

from .options import SPEED

NAMES = ("sim",)


def add(sub) -> None:
    from ...services.plant.faults import FAULTS

    s = sub.add_parser("sim", help="run a scenario with every service as its own process over Zenoh",
                       description="Starts a Zenoh router on loopback and every service as its own process, runs "
                       "the scenario until the goal is reached or its time limit, stops everything, prints a summary "
                       "and writes OUT/result.json, OUT/recording.rrd (open with: rerun OUT/recording.rrd), "
                       "OUT/trajectory.csv, OUT/logs/ and OUT/config/.")
    s.add_argument("scenario", help="a built-in scenario name (see: sonarnav scenario list) or a scenario file")
    s.add_argument("--out", required=True, help="output directory (created if missing)")
    s.add_argument("--speed", type=SPEED, default=5.0,
                   help="simulated seconds per wall second (default 5; on the 2-core reference machine 5 always kept up, "
                        "8 and 10 mostly: see docs/speed.md)")
    s.add_argument("--vehicle", default="asv1", help="vehicle name in the key expressions (default asv1)")
    s.add_argument("--viewer", default="", metavar="URL",
                   help="also stream to a running Rerun viewer, e.g. rerun+http://127.0.0.1:9876/proxy "
                   "(start one with: rerun --bind 127.0.0.1)")
    s.add_argument("--kill", action="append", default=[], metavar="SERVICE@T",
                   help="fault drill: SIGKILL to SERVICE at simulated time T s (repeatable); the launcher restarts "
                   "it as systemd would")
    s.add_argument("--link", action="append", default=[], metavar="ENDPOINT",
                   help="also let the router listen here, for a shore station (e.g. tcp/10.0.0.1:7448)")
    s.add_argument("--sonar-oculus", action="store_true",
                   help="the simulated sonar head is a Blueprint Subsea Oculus M-series on TCP (its status broadcast "
                   "on UDP) and the sonar service its client, as on a boat carrying one")
    s.add_argument("--sonar-file", metavar="FILE",
                   help="the boat's sonar plays this recording (an 83B file, an ARIS .aris file or a captured Oculus "
                   "stream), over and over, while the world is simulated: a drill of the chain on real pings")
    s.add_argument("--sonar-83b", action="store_true",
                   help="the simulated sonar head sends 83B datagrams over UDP (as DeltaT.exe does) and the sonar "
                   "service publishes what it receives")
    s.add_argument("--instruments", default="", metavar="KINDS",
                   help="hardware in the loop: the simulated GPS, heading and thrusters speak their real protocols "
                   "(pseudo-terminals, UDP, TCP on loopback) and the boat's adapters run with deploy/boat's own "
                   "configuration files; KINDS is a comma-separated choice of nmea (GPS on a serial port, heading "
                   "over UDP), gpsd, maestro (thrusters), mavlink (an ArduPilot flight controller: GPS, heading "
                   "and thrusters) and ais (an AIS receiver's !AIVDM over UDP: the scenario's vessels with "
                   "ais_mmsi), e.g. nmea,maestro")
    s.add_argument("--instrument-fault", action="append", default=[], metavar="KIND@T0-T1",
                   help="with --instruments: an instrument misbehaves from T0 to T1 simulated seconds (repeatable): "
                   + ", ".join(FAULTS))
    s.add_argument("--quiet", action="store_true", help="no progress lines")
    s.add_argument("--json", action="store_true", help="print result.json instead of the summary")


def run(args) -> int:
    from ..running import sim
    from ...services.shell.config import ConfigError

    from ...services.shell.registry import SIM_SERVICES as SERVICES

    faults = []
    for spec in args.kill:
        name, _, at = spec.partition("@")
        try:
            faults.append((name, float(at)))
        except ValueError:
            print(f"sonarnav sim: --kill {spec!r}: expected SERVICE@SECONDS, e.g. planner@30", file=sys.stderr)
            return 2
        if name not in SERVICES:
            print(f"sonarnav sim: --kill {spec!r}: no service {name!r}; the services are {', '.join(SERVICES)}",
                  file=sys.stderr)
            return 2
    try:
        instruments = ()
        if args.instruments:
            from ..field.hil import parse_kinds

            instruments = parse_kinds(args.instruments)
        result = sim.run(args.scenario, args.out, speed=args.speed, vehicle=args.vehicle, quiet=args.quiet,
                         viewer_url=args.viewer, faults=faults, link=tuple(args.link),
                         sonar_83b=args.sonar_83b, sonar_oculus=args.sonar_oculus, instruments=instruments,
                         instrument_faults=tuple(args.instrument_fault), sonar_file=args.sonar_file or "")
    except ConfigError as exc:
        print(f"sonarnav sim: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2) if args.json else sim.summary_text(result))
    return 0 if not result.get("error") and result.get("reached_goal") is not None else 1
