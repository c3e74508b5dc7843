"""`sonarnav service`: one service, as a systemd unit runs it."""

from __future__ import annotations

NAMES = ("service",)


def add(sub) -> None:
    from ...services.shell.registry import SERVICES

    sv = sub.add_parser("service", help="run one service (what a systemd unit runs)",
                        description="Runs one service until SIGTERM/SIGINT.")
    sv.add_argument("name", choices=sorted(SERVICES), metavar="NAME", help=", ".join(sorted(SERVICES)))
    sv.add_argument("--config", help="TOML configuration file (see --example); defaults apply without one")
    sv.add_argument("--example", action="store_true", help="print an example configuration and exit")
    sv.add_argument("--interface", action="store_true", help="print the keys it subscribes and publishes and exit")
    sv.add_argument("--vehicle", help="override runtime.vehicle")


def run(args) -> int:
    from ...services.shell import runtime
    from ...services.shell.registry import service_class

    cls = service_class(args.name)
    if args.example:
        print(runtime.example_config(cls), end="")
        return 0
    if args.interface:
        print(runtime.interface(cls, args.vehicle or "<vehicle>"))
        return 0
    return runtime.main_for(cls, args.config, {"runtime": {"vehicle": args.vehicle}} if args.vehicle else None)
