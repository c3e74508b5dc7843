"""`sonarnav export frames`: the simulator's pings as a labelled set."""

from __future__ import annotations

import sys

NAMES = ("export",)


def add(sub) -> None:
    ex = sub.add_parser("export", help="write the simulator's pings as a labelled set of frames",
                        description="export frames: runs a scenario in one process and writes every N-th ping as "
                        "a fan image (frames/) with its label mask drawn from the truth (masks/, class 1 obstacle), "
                        "plus geometry.json: the fan, as `sonarnav eval frames` and `sonarnav segment` take it.")
    ex_sub = ex.add_subparsers(dest="what", required=True, metavar="WHAT")
    exf = ex_sub.add_parser("frames", help="fans and label masks of a scenario's pings")
    exf.add_argument("scenario", help="a built-in scenario's name or a scenario file")
    exf.add_argument("--out", required=True, help="output directory")
    exf.add_argument("--every", type=int, default=5, help="every N-th ping (default 5)")
    exf.add_argument("--max-frames", type=int, help="stop writing after this many frames")
    exf.add_argument("--time-limit-s", type=float, help="simulated seconds (default: the scenario's limit)")
    exf.add_argument("--polar", action="store_true",
                     help="write the pings as the sonar made them (beams x samples, a row a beam) with their masks, "
                     "as the segmentation service sees them, instead of fan images")


def run(args) -> int:
    from ..running import scenario
    from ..evaluation import frames, labelled
    from ...services.shell.config import ConfigError

    try:
        sc = scenario.load(args.scenario)
        r = labelled.export_frames(sc, args.out, every=args.every, max_frames=args.max_frames,
                                   time_limit_s=args.time_limit_s, polar=args.polar,
                                   say=lambda text: print(text, file=sys.stderr))
    except (ConfigError, ValueError, OSError) as exc:
        print(f"sonarnav export frames: {exc}", file=sys.stderr)
        return 2
    lay = r["layout"]
    print(f"{r['frames']} frames of {r['pings']} pings, {r['objects']} labelled objects ({r['outcome']}): "
          f"wrote {args.out}/frames, masks, geometry.json")
    print(f"score them: sonarnav eval frames {args.out}/frames --masks {args.out}/masks --out EVAL "
          f"--sector-deg {lay['sector_deg']:g} --range-m {lay['range_m']:g}" + (" --polar beams" if args.polar else ""))
    return 0
