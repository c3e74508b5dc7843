"""`sonarnav record` and `sonarnav replay`: sonar pings from the bus to a file, and back."""

from __future__ import annotations

import sys

NAMES = ("record", "replay",)


def add(sub) -> None:
    rec = sub.add_parser("record", help="record sonar pings from the bus to a file (83B or sonarnav's own)",
                         description="Subscribes to sonarnav/VEHICLE/sensors/sonar/ping and writes every ping until "
                         "SIGINT/SIGTERM or --duration. 83B files are what DeltaT.exe writes.")
    rec.add_argument("--out", required=True, help="the file to write")
    rec.add_argument("--format", choices=["83b", "msgpack"], default="83b")
    rec.add_argument("--vehicle", default="asv1")
    rec.add_argument("--connect", action="append", metavar="ENDPOINT",
                     help="the router (default tcp/127.0.0.1:7447)")
    rec.add_argument("--duration", type=float, help="stop after this many seconds")
    rp = sub.add_parser("replay", help="publish a recorded ping file at the pace it was recorded",
                        description="Reads an 83B file (DeltaT.exe's), an ARIS .aris file, a captured Oculus TCP stream "
                        "or a `sonarnav record` file, each with the geometry it carries, and publishes its pings on "
                        "sonarnav/VEHICLE/sensors/sonar/ping at their recorded pace (an Oculus stream of version-1 "
                        "pings, which carry no time in seconds, at 10 a second), stamped with the time they go out.")
    rp.add_argument("file")
    rp.add_argument("--vehicle", default="asv1")
    rp.add_argument("--connect", action="append", metavar="ENDPOINT",
                    help="the router (default tcp/127.0.0.1:7447)")
    rp.add_argument("--speed", type=float, default=1.0, help="times the recorded pace (default 1)")


def run(args) -> int:
    from ..field import recorder
    from ...services.shell import runtime
    from ...services.shell.runtime import StopFlag
    from ...services.sonar.deltat import DeltaTError

    stop = StopFlag()
    stop.install_signal_handlers()
    connect = tuple(args.connect or ["tcp/127.0.0.1:7447"])
    say = lambda text: print(text, file=sys.stderr)  # noqa: E731
    try:
        if args.command == "record":
            n = recorder.record(args.out, args.format, args.vehicle, connect, args.duration, stop, say)
            print(f"recorded {n} pings to {args.out}")
        else:
            n = recorder.replay(args.file, args.vehicle, connect, args.speed, stop, say)
            print(f"replayed {n} pings from {args.file}")
    except (OSError, recorder.RecordingError, DeltaTError) as exc:
        print(f"sonarnav {args.command}: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:
        if not runtime.is_zenoh_error(exc):
            raise
        print(f"sonarnav {args.command}: cannot open a Zenoh session to {', '.join(connect)}: {exc}",
              file=sys.stderr)
        return 3
    return 0
