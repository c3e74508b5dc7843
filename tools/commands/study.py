"""`sonarnav study`: the paper's sweeps, the Monte Carlo safety study, the clutter study."""

from __future__ import annotations

import sys
from pathlib import Path

from .options import COUNT

NAMES = ("study",)


def add(sub) -> None:
    st = sub.add_parser("study", help="sweeps of the paper's experiments, in parallel, with plots and a report",
                        description="Runs a study on the deterministic in-process runner (the same service cores), the "
                        "runs in parallel on Dask (a local cluster, or a running scheduler's workers with --cluster), "
                        "and writes OUT/results.csv, results.json, report.md, recording.rrd and PNG plots. "
                        "radius: Fig. 7a; speed: Fig. 7b; geometry: 4- vs 8-geometry and line-of-sight smoothing; "
                        "replan: 1.6 s vs every ping; paper: every built-in scenario and the comparison with the paper; "
                        "montecarlo: a safety study on random harbour scenarios (--runs, --seed, --classes), which "
                        "keeps each run in OUT/done.jsonl as it ends (--resume goes on from there) and writes "
                        "OUT/runs.csv, runs.json, summary.json, report.md, plots and every run's scenario file "
                        "(replay one with sonarnav sim FILE); clutter: the harbour-clutter scenario run with three seeds, exported as "
                        "labelled frames and scored with and without the contrast test and the persistence filter "
                        "(OUT/study.md); agreement: Monte Carlo draws run both in process and over Zenoh (every service its own "
                        "process, a router between them), one after another, and how often the two end alike "
                        "(OUT/report.md, summary.json, rows.jsonl); imazu: the 22 Imazu encounter problems (one to three "
                        "vessels), scaled to the boat, with and without AIS, each checked: arrives, no collision, "
                        "closest range in a band, the rules' passing side, no road-test penalty (exit status 1 when "
                        "one fails).")
    st.add_argument("study", choices=["radius", "speed", "geometry", "replan", "moving", "paper", "montecarlo", "clutter",
                                           "agreement", "imazu"])
    st.add_argument("--out", required=True, help="output directory")
    st.add_argument("--workers", type=COUNT, default=None,
                    help="parallel runs on this machine (default: the number of cores); not with --cluster")
    st.add_argument("--cluster", metavar="ADDRESS",
                    help="run on the Dask scheduler at ADDRESS (e.g. tcp://10.0.0.5:8786) and its workers, on any "
                         "number of machines, each with sonarnav installed from the same requirements.lock "
                         "(docs/studies.md: a study on a cluster)")
    st.add_argument("--resume", action="store_true",
                    help="montecarlo: continue the study OUT holds (its seed, classes, scenario and AIS): only the "
                         "runs it has no row for run; a larger --runs extends it")
    st.add_argument("--quick", action="store_true", help="a reduced sweep (two runs), for a quick look and the tests")
    st.add_argument("--runs", type=COUNT, default=None,
                    help="montecarlo: how many random runs (default 100); clutter: how many runs of harbour-clutter, "
                         "each with its next seed (default 3); agreement: how many drawn scenarios (default 40)")
    st.add_argument("--seed", type=int, default=1, help="montecarlo, agreement: the same seed draws the same scenarios")
    st.add_argument("--classes", default="",
                    help="montecarlo: comma-separated classes to draw from (default all: scattered, channel, "
                         "quay_wall, berth, head_on, crossing, overtaking, unreachable); or space, alone: every run "
                         "drawn from the whole space of encounters (any bearing of goal and vessels, one to three "
                         "vessels, clean water or clutter, AIS in half the runs), reported by situation")
    st.add_argument("--scenario", metavar="NAME",
                    help="montecarlo: the scenario whose sonar, segmentation and planner every run takes (default "
                         "harbour-shallow; harbour-seabed: a sonar tilted at a textured seabed); clutter: the scenario "
                         "run (default harbour-clutter)")
    st.add_argument("--draw-only", action="store_true",
                    help="montecarlo: write the runs' scenario files (OUT/scenarios/) and run none: a published "
                         "study's runs, drawn again from its --runs, --seed, --classes and --scenario")
    st.add_argument("--speed", type=float, default=None,
                    help="agreement: the Zenoh runs' simulated seconds per wall second (default 2)")
    st.add_argument("--no-ais", action="store_true",
                    help="montecarlo, agreement: the vessels carry no AIS transponder (by default they report "
                         "themselves, class A); the sonar alone must find them; imazu: only the cases without AIS "
                         "(by default each problem runs with and without)")


def run(args) -> int:
    from ...services.shell.config import ConfigError
    from ..studies.engine import NoCluster
    from ..studies.stream import StudyMismatch

    if args.cluster and args.workers:
        print("sonarnav study: --workers is for this machine; a cluster's workers are those its scheduler has",
              file=sys.stderr)
        return 2
    if args.cluster and args.study in ("clutter", "agreement"):
        print(f"sonarnav study {args.study}: its runs take this machine, one after another; "
              "--cluster is for the other studies", file=sys.stderr)
        return 2
    if args.study == "imazu":
        from ..studies import imazu

        modes = (False,) if args.no_ais else (True, False)
        try:
            done = imazu.run_study(args.out, workers=args.workers, cluster=args.cluster, ais_modes=modes)
        except NoCluster as exc:
            print(f"sonarnav study imazu: {exc}", file=sys.stderr)
            return 2
        return 1 if done["failed"] else 0
    if args.study == "agreement":
        from ..studies import agreement

        classes = tuple(c.strip() for c in args.classes.split(",") if c.strip()) or agreement.montecarlo.CLASSES
        try:
            agreement.run_study(args.out, args.runs or 40, seed=args.seed, classes=classes,
                                speed=args.speed or agreement.DEFAULT_SPEED, ais=not args.no_ais)
        except ValueError as exc:
            print(f"sonarnav study agreement: {exc}", file=sys.stderr)
            return 2
        return 0

    if args.study == "montecarlo":
        from ..studies import montecarlo

        classes = tuple(c.strip() for c in args.classes.split(",") if c.strip()) or montecarlo.CLASSES
        try:
            montecarlo.run_study(args.out, args.runs or 100, seed=args.seed, classes=classes, workers=args.workers,
                                 ais=not args.no_ais, base=args.scenario or montecarlo.BASE,
                                 draw_only=args.draw_only, cluster=args.cluster, resume=args.resume)
        except (ValueError, ConfigError, NoCluster, StudyMismatch) as exc:
            print(f"sonarnav study montecarlo: {exc}", file=sys.stderr)
            return 2
        return 0
    if args.study == "clutter":
        from ..evaluation import labelled

        try:
            labelled.clutter_study(args.out, scenario=args.scenario or "harbour-clutter",
                                   max_frames=40 if args.quick else 300, runs=args.runs or (1 if args.quick else 3),
                                   say=lambda text: print(text, file=sys.stderr))
        except ConfigError as exc:
            print(f"sonarnav study clutter: {exc}", file=sys.stderr)
            return 2
        print(f"wrote {Path(args.out) / 'study.md'}, study.json, report.md, examples/")
        return 0
    from ..studies import study

    try:
        study.run_study(args.study, args.out, workers=args.workers, quick=args.quick, cluster=args.cluster)
    except NoCluster as exc:
        print(f"sonarnav study {args.study}: {exc}", file=sys.stderr)
        return 2
    return 0
