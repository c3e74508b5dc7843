"""`sonarnav eval`: the segmentation scored against the truth or labelled frames; the simulator's
seabed beside a real head's."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

from .options import (add_frame_options, add_segmentation_options, segmentation_params, add_zone_options,
                      zone_choice, frame_layout)

NAMES = ("eval",)


def add(sub) -> None:
    ev = sub.add_parser("eval", help="score the segmentation: against the simulated truth, or labelled frames",
                        description="segmentation: pings of an obstacle rendered at ranges 2-30 m, noise levels, "
                        "water depths and sizes, segmented and scored. frames: a folder of frames with PNG label "
                        "masks (any sonar's, or `sonarnav export frames`), scored object by object.")
    ev_sub = ev.add_subparsers(dest="stage", required=True, metavar="STAGE")
    es = ev_sub.add_parser("segmentation", help="score against the simulated truth (precision, recall, centre and "
                           "size error); writes result.json, report.md and by_range.png")
    es.add_argument("--out", required=True, help="output directory")
    es.add_argument("--scenario", help="take the sonar and segmentation settings from this scenario "
                    "(default: the realistic model with its defaults)")
    es.add_argument("--pings", type=int, default=20, help="pings per scene (default 20)")
    es.add_argument("--seed", type=int, default=7)
    es.add_argument("--quick", action="store_true", help="a few scenes only, to try it out")
    es.add_argument("--domain", choices=["polar", "fan"],
                    help="segment each ping on its beams x bins (polar) or on the whole fan image (fan, the "
                    "paper's way); default: the scenario's, else polar")
    ef = ev_sub.add_parser("frames", help="score against labelled frames (PNG masks, one value per class, 0 the "
                           "background; or YOLO boxes)",
                           description="Segments every frame of FOLDER and scores it against its label in MASKS: a "
                           "mask of the same name, or a YOLO box file of the same stem (class cx cy w h, normalised; "
                           "class c scored as value c + 1). Object-level recall per class and within 10 m (an object "
                           "is found when a detection's centre falls on it, or within --tolerance-m), false alarms "
                           "per frame, detections per found object, precision, and the pixel IoU of the detected "
                           "shapes. Writes result.json, report.md and examples/ (the worst frames drawn). "
                           "MASKS/classes.txt, if there, names the classes: VALUE NAME per line.")
    ef.add_argument("folder")
    ef.add_argument("--masks", required=True, metavar="LABELS",
                    help="the folder of label masks (PNG, named as the frames) or YOLO labels (.txt, the same stems)")
    ef.add_argument("--out", required=True, help="output directory")
    add_frame_options(ef)
    ef.add_argument("--tolerance-m", type=float, default=0.2,
                    help="a detection's centre this close to an object finds it (default 0.2 m)")
    ef.add_argument("--within-m", type=float, help="score only objects and detections within this range")
    add_segmentation_options(ef)
    add_zone_options(ef)
    ef.add_argument("--persistence", metavar="M/N",
                    help="count a detection once its track is seen in M of the last N frames, and what the first "
                    "frame sees at once (the planner's filter; default off)")
    ef.add_argument("--one-ping-within-m", type=float, default=5.0,
                    help="with --persistence: within this range one frame is enough (default 5 m)")
    ef.add_argument("--poses", metavar="CSV", help="with --persistence: each frame's pose (frame, stamp_s, x_m, y_m, "
                    "heading_rad; export frames writes poses.csv), to track in the world frame")
    ef.add_argument("--frame-period-s", type=float, default=0.1,
                    help="with --persistence and no --poses: the time between frames (default 0.1 s)")

    ec = ev_sub.add_parser("calibration", help="the simulator's seabed beside a real head's labelled frames",
                           description="Measures, on a real head's labelled polar frames and on a scenario's simulated "
                           "pings alike, what matters for detection: the seabed's intensity over its level at each "
                           "range (quantiles, coefficient of variation), its texture's correlation length along range "
                           "and across the beams, the share of it over the detector's threshold, an object's echo and "
                           "its shadow against the seabed; and says which are within their bounds. Writes report.md, "
                           "result.json, frames.png and statistics.png.")
    ec.add_argument("folder", help="the real frames (polar PNG)")
    ec.add_argument("--masks", required=True, metavar="LABELS", help="their labels (PNG masks or YOLO .txt)")
    ec.add_argument("--scenario", default="harbour-seabed", help="the simulated scenario (default harbour-seabed)")
    ec.add_argument("--pings", type=int, default=60, help="simulated pings measured (default 60)")
    ec.add_argument("--out", required=True, help="output directory")
    add_frame_options(ec)


def run(args) -> int:
    if args.stage == "calibration":
        return _calibration(args)
    if args.stage == "frames":
        return _frames(args)
    return _segmentation(args)


def _calibration(args) -> int:
    from ..evaluation import calibration, frames
    from ...services.shell.config import ConfigError

    try:
        r = calibration.calibrate(args.folder, args.masks, frame_layout(args), args.scenario, args.out,
                                  sim_pings=args.pings, command="sonarnav eval calibration " + " ".join(
                                      a for a in sys.argv[3:]) if len(sys.argv) > 3 else "",
                                  say=lambda text: print(text, file=sys.stderr))
    except (ValueError, OSError, ConfigError) as exc:
        print(f"sonarnav eval calibration: {exc}", file=sys.stderr)
        return 2
    print(f"{r['within']} of {r['compared']} statistics within their bounds: wrote {Path(args.out) / 'report.md'}")
    return 0


def _frames(args) -> int:
    from ..evaluation import frames, labelled

    try:
        params = segmentation_params(args)
        persistence = None
        if args.persistence:
            try:
                hits, of = (int(v) for v in args.persistence.split("/"))
            except ValueError:
                raise frames.FramesError(f"--persistence takes M/N, as 3/5, not {args.persistence!r}") from None
            if not 1 <= hits <= of <= 32:
                raise frames.FramesError(f"--persistence M/N needs 1 <= M <= N <= 32, not {args.persistence}")
            persistence = labelled.Persistence(hits, of, args.one_ping_within_m, args.frame_period_s)
        poses = labelled.read_poses(args.poses) if args.poses else None
        r = labelled.eval_frames(args.folder, args.masks, frame_layout(args), args.out, params,
                                 tolerance_m=args.tolerance_m, within_m=args.within_m, zones=zone_choice(args),
                                 persistence=persistence, poses=poses,
                                 say=lambda text: print(text, file=sys.stderr))
    except (ValueError, OSError) as exc:
        print(f"sonarnav eval frames: {exc}", file=sys.stderr)
        return 2
    print(f"{r['frames']} frames, {r['objects']} objects: recall {labelled._fmt(r['recall'])} (within 10 m "
          f"{labelled._fmt(r['recall_within_10_m'])}), {r['false_alarms_per_frame']:.3f} false alarms per frame, "
          f"{labelled._fmt(r['detections_per_found_object'], '.2f')} detections per found object, precision "
          f"{labelled._fmt(r['precision'])}, pixel IoU {labelled._fmt(r['pixel_iou'])}")
    print(f"wrote {Path(args.out) / 'report.md'}, result.json, examples/")
    return 0


def _segmentation(args) -> int:
    from ..running import scenario
    from ..evaluation import segeval
    from ...services.shell.config import ConfigError
    from ...services.segmentation.core import SegmentationParams
    from ...services.sonar.core import SonarParams

    sonar, seg = SonarParams(), SegmentationParams()
    if args.scenario:
        try:
            sc = scenario.load(args.scenario)
        except ConfigError as exc:
            print(f"sonarnav eval: {exc}", file=sys.stderr)
            return 2
        sonar, seg = sc.sonar, sc.segmentation
    if args.domain:
        seg = dataclasses.replace(seg, domain=args.domain)

    def progress(i, n, scene, tally):
        s = tally.summary()
        print(f"  [{i}/{n}] range {scene.range_m:4.1f} m  r {scene.radius_m:.2f} m  noise {scene.noise:7s}  "
              f"depth {scene.water_depth_m:3.1f} m: recall {s['recall']:.2f} precision {s['precision']:.2f}",
              file=sys.stderr)

    result = segeval.evaluate(sonar, seg, pings=args.pings, seed=args.seed, quick=args.quick, progress=progress)
    out = Path(args.out)
    segeval.write(result, out)
    t = result["targets"]
    print(f"recall {t['recall']:.3f}  precision {t['precision']:.3f}  median centre error "
          f"{t['centre_error_median_m']:.3f} m ({t['scope']}): targets {'met' if t['met'] else 'NOT met'}")
    print(f"wrote {out / 'report.md'}, result.json, by_range.png")
    return 0
