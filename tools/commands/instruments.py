"""`sonarnav instruments`: the boat's instruments checked on the dock, or simulated."""

from __future__ import annotations

NAMES = ("instruments",)


def add(sub) -> None:
    from ...services.plant.faults import FAULTS

    ins = sub.add_parser("instruments", help="the boat's instruments: check them on the dock, or simulate them",
                         description="check: open every instrument a deployment configures (GPS, heading, thrusters, "
                         "the sonar's 83B port) and report what arrives and what is missing; the exit status says "
                         "whether the boat is ready. simulate: a GPS, heading sensor, Maestro and ArduPilot speaking "
                         "their protocols on pseudo-terminals and loopback sockets, for a check without hardware.")
    ins_sub = ins.add_subparsers(dest="action", required=True, metavar="ACTION")
    ic = ins_sub.add_parser("check", help="open every instrument of a deployment and report (services stopped)",
                            description="Opens every instrument DIR configures with the services' own adapter and "
                            "driver code and no Zenoh. Stop the boat's services first (a serial port is opened "
                            "exclusively). Exit status 0: ready; 1: something is missing; 2: a broken configuration.")
    ic.add_argument("dir", help="a deployment directory (deploy/boat) or the installed configuration (/etc/sonarnav)")
    ic.add_argument("--duration", type=float, default=5.0, help="seconds to listen to each instrument (default 5)")
    ic.add_argument("--thrusters", action="store_true",
                    help="also a bump test: each thruster, when you say so, gets a low command for 1 s, then neutral")
    isim = ins_sub.add_parser("simulate", help="simulated instruments speaking the real protocols",
                              description="A hull at rest with a GPS, a heading sensor, a Maestro and an ArduPilot "
                              "flight controller as asked, until SIGTERM/SIGINT or --duration. Prints every change of "
                              "the thrust it receives. Faults: " + "; ".join(f"{k}: {v}" for k, v in FAULTS.items()))
    isim.add_argument("--gps", metavar="KIND:WHERE",
                      help="nmea-serial:PATH (a pseudo-terminal reached at PATH), nmea-udp:HOST:PORT, gpsd:HOST:PORT")
    isim.add_argument("--heading", metavar="KIND:WHERE", help="nmea-serial:PATH or nmea-udp:HOST:PORT")
    isim.add_argument("--heading-sentence", choices=["HDT", "HDG", "THS"], default="HDT")
    isim.add_argument("--maestro", metavar="PATH", help="a Maestro on a pseudo-terminal reached at PATH")
    isim.add_argument("--autopilot", metavar="HOST:PORT", help="an ArduPilot Rover sending MAVLink to HOST:PORT")
    isim.add_argument("--autopilot-mode", choices=["GUIDED", "MANUAL", "HOLD", "AUTO"], default="GUIDED")
    isim.add_argument("--disarmed", action="store_true", help="the flight controller is disarmed")
    isim.add_argument("--origin", default="43.2965,5.3698", metavar="LAT,LON", help="where the hull floats")
    isim.add_argument("--gps-noise-m", type=float, default=0.3)
    isim.add_argument("--gps-rate-hz", type=float, default=5.0)
    isim.add_argument("--heading-rate-hz", type=float, default=10.0)
    isim.add_argument("--seed", type=int, default=1)
    isim.add_argument("--fault", action="append", default=[], metavar="KIND@T0-T1",
                      help="a fault from T0 to T1 seconds after start (repeatable), e.g. unplug@5-8")
    isim.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (default: never)")


def run(args) -> int:
    if args.action == "check":
        from ..field import check

        return check.main(args)
    from ..field import simulate

    return simulate.run(args)
