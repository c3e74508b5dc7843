"""`sonarnav router`: a Zenoh router."""

from __future__ import annotations

NAMES = ("router",)


def add(sub) -> None:
    r = sub.add_parser("router", help="run a Zenoh router", description="A Zenoh router in a Python process.")
    r.add_argument("--listen", action="append", default=[], help="endpoint to listen on, e.g. tcp/127.0.0.1:7447")
    r.add_argument("--connect", action="append", default=[], help="endpoint of another router to connect to")
    r.add_argument("--config", default="", help="a Zenoh JSON5 configuration file (TLS, access control)")
    r.add_argument("--radio-interface", action="append", default=[], metavar="DEV",
                   help="a network interface toward the shore: what leaves through it may be dropped under "
                   "congestion instead of holding up the router")


def run(args) -> int:
    from ...services.shell.router import main as router_main

    listen = args.listen or ([] if args.config else ["tcp/127.0.0.1:7447"])  # a config file names its own
    return router_main(listen, args.connect, args.config, args.radio_interface)
