"""`sonarnav scenario`: the built-in scenarios, and checking a scenario file."""

from __future__ import annotations

import sys

NAMES = ("scenario",)


def add(sub) -> None:
    scn = sub.add_parser("scenario", help="list or show the built-in scenarios")
    scn_sub = scn.add_subparsers(dest="action", required=True, metavar="ACTION")
    scn_sub.add_parser("list", help="the built-in scenarios")
    show = scn_sub.add_parser("show", help="print a built-in scenario file")
    show.add_argument("name")
    check = scn_sub.add_parser("check", help="validate a scenario file")
    check.add_argument("path")


def run(args) -> int:
    from ..running import scenario
    from ...services.shell.config import ConfigError

    if args.action == "list":
        for name in scenario.builtin_names():
            print(f"{name:24s} {scenario.load(name).description}")
        return 0
    if args.action == "show":
        if args.name not in scenario.builtin_names():
            print(f"sonarnav scenario: no built-in scenario {args.name!r}; built-in: "
                  f"{', '.join(scenario.builtin_names())}", file=sys.stderr)
            return 2
        print(scenario.builtin_text(args.name), end="")
        return 0
    try:
        sc = scenario.load(args.path)
    except ConfigError as exc:
        print(f"sonarnav scenario: {exc}", file=sys.stderr)
        return 2
    print(f"{args.path}: valid scenario {sc.name!r}")
    return 0
