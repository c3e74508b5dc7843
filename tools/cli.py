"""The `sonarnav` command: its parser and dispatch; each command is its own module (tools/commands/)."""

from __future__ import annotations

import argparse
import os
import signal
import sys

from .commands import COMMANDS

EPILOG = """examples:
  sonarnav sim paper-static --out runs/static      run the paper's static-obstacle scenario
  sonarnav study paper --out runs/paper           every scenario, plots and the comparison with the paper
  sonarnav scenario list                          the built-in scenarios
  sonarnav scenario show paper-static             a complete scenario file to start from
  sonarnav service planner --example              an example configuration of a service
  sonarnav service planner --config planner.toml  run one service (as systemd does)
  sonarnav sim harbour-shallow --out runs/h --sonar-83b   the realistic sonar, its pings as DeltaT 83B over UDP
  sonarnav eval segmentation --out runs/seg       segmentation scored against the truth
  sonarnav segment FRAMES --auto --range-m 10 --out runs/seg   another sonar's recorded fans, the fan found
  sonarnav export frames harbour-shallow --out runs/set   the simulator's pings as a labelled set
  sonarnav eval frames runs/set/frames --masks runs/set/masks --sector-deg 120 --range-m 30 --out runs/ev
  sonarnav replay field.83B --connect tcp/127.0.0.1:7447   a DeltaT recording onto the bus
  sonarnav sim paper-static --out runs/hil --instruments nmea,maestro   the boat's instruments in the loop
  sonarnav instruments check /etc/sonarnav --thrusters   on the dock: is every instrument there?
  sonarnav bench --json bench.json                benchmarks
"""


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sonarnav", description="Forward-looking-sonar obstacle avoidance for an "
                                "autonomous surface vehicle: services over Eclipse Zenoh, Rerun for debugging.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add(sub)
    return p


def _one_thread_each() -> None:
    """The matrices here are small (a ping's beams, 2 x 2 and 4 x 4 filters): OpenBLAS's threads
    only spin against each other, the other services and a study's other workers on the same
    cores, and OpenCV's pool is no better on images this size. A process per service (or a
    worker per core) already spreads the work over the cores: one thread each, unless the
    environment says otherwise. Both libraries read it when first imported, which no command
    does before its run (services and studies are started through this command, and their
    children inherit it)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OPENCV_FOR_THREADS_NUM", "1")


def _interrupt(signum, frame):
    """SIGTERM as Ctrl-C: the command's own clean-up runs (a run stops the processes it started)."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # (once: a second must not cut that short)
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    _one_thread_each()
    args = _parser().parse_args(argv)
    if args.command not in ("service", "router"):  # (which stop on their own, as systemd expects)
        signal.signal(signal.SIGTERM, _interrupt)  # (the recorder and the simulated instruments set their own)
    command = next(c for c in COMMANDS if args.command in c.NAMES)
    try:
        return command.run(args)
    except KeyboardInterrupt:
        print(f"sonarnav {args.command}: stopped before its end; every process it started has stopped",
              file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
