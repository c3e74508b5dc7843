"""The `sonarnav` command."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
from pathlib import Path

# The matrices here are small (a ping's beams, 2 x 2 and 4 x 4 filters): OpenBLAS's threads
# only spin against each other, the other services and a study's other workers on the same
# cores (beside two Monte Carlo workers on two cores, a ping rendered 13x slower). OpenCV's
# pool is no better on images this size: segmenting a ping took 2.4 ms of CPU on two threads
# against 1.2 ms on one, in no less wall time. A process per service (or a worker per core)
# already spreads the work over the cores: one thread each, unless the environment says
# otherwise. Both libraries read it when first imported, which no module does before this one
# (services and studies are started through it).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OPENCV_FOR_THREADS_NUM", "1")


def _at_least(kind: type, lo: float, hi: float = float("inf"), *, above: bool = False):
    """An argparse type: a `kind` of at least `lo` (above it, with `above`) and at most `hi`;
    argparse says which argument was wrong and why (a bad --speed had ended in a traceback,
    and --runs 0 in a study of the default 100 runs)."""
    def parse(text: str):
        try:
            x = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {'an integer' if kind is int else 'a number'}") from None
        if not (x > lo if above else x >= lo) or not x <= hi:  # (NaN fails both)
            bound = f"{'above' if above else 'at least'} {lo:g}" + (f" and at most {hi:g}" if hi < float("inf") else "")
            raise argparse.ArgumentTypeError(f"must be {bound}, not {text}")
        return x
    return parse


# the plant's MAX_SPEED, written out: importing the plant would cost every command 0.4 s
# (tests/test_cli.py holds the two together)
SPEED_MAX = 1000.0
SPEED = _at_least(float, 0.0, SPEED_MAX, above=True)
COUNT = _at_least(int, 1)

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


def add_frame_options(parser: argparse.ArgumentParser) -> None:
    """How another sonar's frames lie in their images (sonarnav segment, sonarnav eval frames)."""
    parser.add_argument("--sector-deg", type=float, help="the fan's opening angle")
    parser.add_argument("--range-m", type=float, help="the maximum range (the far arc)")
    parser.add_argument("--min-range-m", type=float, default=0.0, help="where the window starts (default 0)")
    parser.add_argument("--apex", type=float, nargs=2, metavar=("ROW", "COL"),
                    help="the sonar's pixel in the image, off the image allowed (default: the fan centred, its "
                    "far arc touching the top edge)")
    parser.add_argument("--resolution-m", type=float,
                    help="metres per pixel (default: the fan's height fills the image; polar: the range sample)")
    parser.add_argument("--auto", action="store_true",
                    help="find the fan (apex, sector, window) from the images' edges and arcs and print it; "
                    "--range-m or --resolution-m gives the scale")
    parser.add_argument("--polar", choices=["beams", "ranges"],
                    help="the frames are polar, their rows the beams (port first) or the range samples (near first)")
    parser.add_argument("--beam-angles", metavar="FILE",
                    help="polar: the beams' bearings in degrees, one per line, port negative (default: even)")
    parser.add_argument("--range-resolution-m", type=float,
                    help="polar: the range sample's size; each frame's range is then its samples times this (a "
                    "recording whose range setting changed has frames of several heights)")


def add_segmentation_options(parser: argparse.ArgumentParser) -> None:
    """The segmentation's settings for recorded frames (sonarnav segment, sonarnav eval frames)."""
    parser.add_argument("--threshold-mode", choices=["adaptive", "fixed"], default="adaptive")
    parser.add_argument("--threshold", type=int, default=100, help="the fixed threshold (0-255)")
    parser.add_argument("--shape", choices=["circle", "ellipse"], default="circle")
    parser.add_argument("--beam-width-deg", type=float, default=1.0, help="the sonar's horizontal beam width")
    parser.add_argument("--contrast-min", type=float, default=0.0,
                        help="judge small blobs by their contrast against their surroundings: this many times "
                        "brighter than the ring around them (default 0: off; 3 suits a textured seabed)")
    parser.add_argument("--extended-piece-m", type=float, default=0.0,
                        help="an echo longer than twice this (a wall, a quay) comes out as circles over pieces this "
                        "size, keeping its extent (default 0: one circle or ellipse per echo)")


def segmentation_params(args):
    from ..services.segmentation.core import SegmentationParams

    return SegmentationParams(threshold_mode=args.threshold_mode, threshold=args.threshold, shape=args.shape,
                              beam_width_deg=args.beam_width_deg, contrast_min=args.contrast_min,
                              extended_piece_m=args.extended_piece_m)


def add_zone_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--vehicle-radius-m", type=float, default=0.5,
                        help="the boat the protection zones are drawn for (default 0.5 m)")
    parser.add_argument("--speed-m-s", type=float, default=0.5, help="and its speed (default 0.5 m/s)")
    parser.add_argument("--protection-radius-m", type=float,
                        help="the zone's radius outright (default: from the boat's radius and speed and the "
                        "frames' pixel size; the paper used 3.5 m)")


def zone_choice(args):
    from .evaluation import frames

    return frames.ZoneChoice(args.vehicle_radius_m, args.speed_m_s, args.protection_radius_m)


def frame_layout(args):
    from .evaluation import frames

    return frames.FrameLayout(sector_deg=args.sector_deg, max_range_m=args.range_m, min_range_m=args.min_range_m,
                              apex_px=tuple(args.apex) if args.apex else None, resolution_m=args.resolution_m,
                              auto=args.auto, polar=getattr(args, "polar", None),
                              beam_angles_deg=frames.read_beam_angles(args.beam_angles)
                              if getattr(args, "beam_angles", None) else None,
                              range_resolution_m=getattr(args, "range_resolution_m", None))


def _parser() -> argparse.ArgumentParser:
    from ..services.registry import SERVICES
    from ..services.plant.faults import FAULTS

    p = argparse.ArgumentParser(prog="sonarnav", description="Forward-looking-sonar obstacle avoidance for an "
                                "autonomous surface vehicle: services over Eclipse Zenoh, Rerun for debugging.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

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

    sv = sub.add_parser("service", help="run one service (what a systemd unit runs)",
                        description="Runs one service until SIGTERM/SIGINT.")
    sv.add_argument("name", choices=sorted(SERVICES), metavar="NAME", help=", ".join(sorted(SERVICES)))
    sv.add_argument("--config", help="TOML configuration file (see --example); defaults apply without one")
    sv.add_argument("--example", action="store_true", help="print an example configuration and exit")
    sv.add_argument("--interface", action="store_true", help="print the keys it subscribes and publishes and exit")
    sv.add_argument("--vehicle", help="override runtime.vehicle")

    r = sub.add_parser("router", help="run a Zenoh router", description="A Zenoh router in a Python process.")
    r.add_argument("--listen", action="append", default=[], help="endpoint to listen on, e.g. tcp/127.0.0.1:7447")
    r.add_argument("--connect", action="append", default=[], help="endpoint of another router to connect to")
    r.add_argument("--config", default="", help="a Zenoh JSON5 configuration file (TLS, access control)")
    r.add_argument("--radio-interface", action="append", default=[], metavar="DEV",
                   help="a network interface toward the shore: what leaves through it may be dropped under "
                   "congestion instead of holding up the router")

    scn = sub.add_parser("scenario", help="list or show the built-in scenarios")
    scn_sub = scn.add_subparsers(dest="action", required=True, metavar="ACTION")
    scn_sub.add_parser("list", help="the built-in scenarios")
    show = scn_sub.add_parser("show", help="print a built-in scenario file")
    show.add_argument("name")
    check = scn_sub.add_parser("check", help="validate a scenario file")
    check.add_argument("path")

    st = sub.add_parser("study", help="sweeps of the paper's experiments, in parallel, with plots and a report",
                        description="Runs a study on the deterministic in-process runner (the same service cores) in "
                        "parallel, and writes OUT/results.csv, results.json, report.md, recording.rrd and PNG plots. "
                        "radius: Fig. 7a; speed: Fig. 7b; geometry: 4- vs 8-geometry and line-of-sight smoothing; "
                        "replan: 1.6 s vs every ping; paper: every built-in scenario and the comparison with the paper; "
                        "montecarlo: a safety study on random harbour scenarios (--runs, --seed, --classes), which "
                        "writes OUT/runs.csv, runs.json, summary.json, report.md, plots and every run's scenario file "
                        "(replay one with sonarnav sim FILE); clutter: the harbour-clutter scenario run with three seeds, exported as "
                        "labelled frames and scored with and without the contrast test and the persistence filter "
                        "(OUT/study.md).")
    st.add_argument("study", choices=["radius", "speed", "geometry", "replan", "moving", "paper", "montecarlo", "clutter"])
    st.add_argument("--out", required=True, help="output directory")
    st.add_argument("--workers", type=COUNT, default=None, help="parallel runs (default: the number of cores)")
    st.add_argument("--quick", action="store_true", help="a reduced sweep (two runs), for a quick look and the tests")
    st.add_argument("--runs", type=COUNT, default=None,
                    help="montecarlo: how many random runs (default 100); clutter: how many runs of harbour-clutter, "
                         "each with its next seed (default 3)")
    st.add_argument("--seed", type=int, default=1, help="montecarlo: the same seed draws the same scenarios")
    st.add_argument("--classes", default="",
                    help="montecarlo: comma-separated classes to draw from (default all: scattered, channel, "
                         "quay_wall, berth, head_on, crossing, overtaking, unreachable)")
    st.add_argument("--scenario", metavar="NAME",
                    help="montecarlo: the scenario whose sonar, segmentation and planner every run takes (default "
                         "harbour-shallow; harbour-seabed: a sonar tilted at a textured seabed); clutter: the scenario "
                         "run (default harbour-clutter)")
    st.add_argument("--draw-only", action="store_true",
                    help="montecarlo: write the runs' scenario files (OUT/scenarios/) and run none: a published "
                         "study's runs, drawn again from its --runs, --seed, --classes and --scenario")
    st.add_argument("--no-ais", action="store_true",
                    help="montecarlo: the vessels carry no AIS transponder (by default they report themselves, "
                         "class A); the sonar alone must find them")

    dp = sub.add_parser("deploy", help="boat and shore installations: make their keys, check their files")
    dp_sub = dp.add_subparsers(dest="action", required=True, metavar="ACTION")
    di = dp_sub.add_parser("init", help="certificates, credentials and router configs for a new installation",
                           description="Writes DIR/certs/ (CA, boat, shore), DIR/users.txt, "
                           "DIR/boat-services.password, DIR/boat-router.json5 and DIR/shore-router.json5, rendered "
                           "from deploy/boat and deploy/shore. Copy them to /etc/sonarnav/ on each machine.")
    di.add_argument("dir")
    di.add_argument("--boat-address", required=True, help="the boat's address (or name) on the radio link")
    dc = dp_sub.add_parser("check", help="validate a deployment directory (deploy/boat, deploy/shore)",
                           description="Every service's config parses, the keys they subscribe are published "
                           "(or declared external), the systemd target runs them, and the boat router's access "
                           "control covers them.")
    dc.add_argument("dir")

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

    sg = sub.add_parser("segment", help="segment a sonar recording, or a folder of recorded frames (PNG), from any "
                        "sonar",
                        description="Runs sonarnav's segmentation on a sonar recording (an 83B file, an ARIS .aris "
                        "file, a captured Oculus TCP stream or sonarnav's own recording: the geometry is read from the "
                        "file) or on another sonar's frames, as published FLS data sets are distributed: grey-level "
                        "PNG Cartesian fans (the apex on or below the image) or polar frames (--polar). For frames, "
                        "give the fan's geometry, or --auto to find it from the images; frames of different sizes "
                        "each get their own. Writes detections.csv (metres in the sonar's frame, and the frame's own "
                        "pixels) and, with --overlays, the frames with their detections drawn.")
    sg.add_argument("folder", metavar="FILE_OR_FOLDER")
    add_frame_options(sg)
    sg.add_argument("--out", required=True)
    add_segmentation_options(sg)
    add_zone_options(sg)
    sg.add_argument("--overlays", action="store_true", help="also write each frame with its detections drawn")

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

    vw = sub.add_parser("viewer", help="open recordings in a browser (Rerun's web viewer), or take screenshots of "
                        "each panel", description="Serves Rerun's web viewer and the recordings' folder over HTTP "
                        "on --bind, and prints the address to open in a browser on the shore network (a live run "
                        "is watched through the shore's sonarnav-viewer unit instead: docs/deployment.md). With "
                        "--screenshots, takes one PNG a panel in headless Chromium and exits.")
    vw.add_argument("recordings", nargs="+", metavar="RECORDING", help=".rrd files (sonarnav sim's recording.rrd)")
    vw.add_argument("--bind", default="127.0.0.1", help="the address to serve on (default 127.0.0.1; the shore's "
                    "own address to be reached from a laptop)")
    vw.add_argument("--port", type=_at_least(int, 1, 65535), default=9090,
                    help="the web viewer's port (default 9090); the recordings are served on the next one")
    vw.add_argument("--screenshots", metavar="DIR", help="write layout.png and one PNG a panel of the first "
                    "recording to DIR (needs Chromium), then exit")
    vw.add_argument("--timeout", type=_at_least(float, 1.0), default=600.0, metavar="S",
                    help="how long a screenshot may wait for the recording to load (default 600 s: Chromium "
                         "draws without a GPU, some two minutes for a 60 MB recording on two cores)")

    b = sub.add_parser("bench", help="benchmarks: message codec, A*, the planner's ping, no-path answers, sonar "
                       "rendering, segmentation, in-process speed, pipeline latency (10 and 25 Hz), keeping up "
                       "at --speed 10, memory, instrument adapters",
                       description="Prints medians and p95 of each benchmark, with a reference measured in the same "
                       "run, and their ratio.")
    b.add_argument("--json", metavar="FILE", help="also write the figures as JSON")
    b.add_argument("--table", metavar="FILE", help="run nothing: print the figures of FILE (written by --json) as "
                                                     "Markdown tables")
    b.add_argument("--into", metavar="DOC", help="with --table: write the tables into DOC between its markers "
                                                   "(docs/speed.md)")
    b.add_argument("--repeat", type=COUNT, default=50, help="repetitions of the planner benchmarks (default 50)")
    b.add_argument("--pings", type=COUNT, default=200, help="pings sent in the latency benchmark (default 200)")
    b.add_argument("--minutes", type=_at_least(float, 0.0, above=True), default=10.0,
                   help="length of the memory benchmark's 25 Hz run (default 10; run it with --only memory)")
    b.add_argument("--keep-up-runs", type=COUNT, default=3, metavar="N",
                   help="runs of the keep-up benchmark at its speed (default 3); near the machine's limit whether "
                        "a run keeps up is chance, and more runs give the rate")
    b.add_argument("--keep-up-speed", type=SPEED, default=10.0, metavar="X",
                   help="the keep-up benchmark's --speed (default 10, the target's)")
    b.add_argument("--only", choices=["codec", "astar", "planner", "no-path", "sonar", "segmentation", "speed",
                                      "study-workers", "latency", "latency-25hz", "keep-up", "memory",
                                      "instruments"],
                   action="append",
                   help="run only this benchmark; repeat it for more (--only sonar --only segmentation)")
    return p


def _interrupt(signum, frame):
    """SIGTERM as Ctrl-C: the command's own clean-up runs (a run stops the processes it started)."""
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # (once: a second must not cut that short)
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command not in ("service", "router"):  # (which stop on their own, as systemd expects)
        signal.signal(signal.SIGTERM, _interrupt)  # (the recorder and the simulated instruments set their own)
    try:
        return _command(args)
    except KeyboardInterrupt:
        print(f"sonarnav {args.command}: stopped before its end; every process it started has stopped",
              file=sys.stderr)
        return 130


def _command(args: argparse.Namespace) -> int:
    if args.command == "sim":
        from .running import sim
        from ..services.config import ConfigError

        from ..services.registry import SIM_SERVICES as SERVICES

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
                from .field.hil import parse_kinds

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
    if args.command == "service":
        from ..services import runtime
        from ..services.registry import service_class

        cls = service_class(args.name)
        if args.example:
            print(runtime.example_config(cls), end="")
            return 0
        if args.interface:
            print(runtime.interface(cls, args.vehicle or "<vehicle>"))
            return 0
        return runtime.main_for(cls, args.config, {"runtime": {"vehicle": args.vehicle}} if args.vehicle else None)
    if args.command == "router":
        from ..services.router import main as router_main

        listen = args.listen or ([] if args.config else ["tcp/127.0.0.1:7447"])  # a config file names its own
        return router_main(listen, args.connect, args.config, args.radio_interface)
    if args.command == "scenario":
        from .running import scenario
        from ..services.config import ConfigError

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
    if args.command == "study":
        from ..services.config import ConfigError

        if args.study == "montecarlo":
            from .studies import montecarlo

            classes = tuple(c.strip() for c in args.classes.split(",") if c.strip()) or montecarlo.CLASSES
            try:
                montecarlo.run_study(args.out, args.runs or 100, seed=args.seed, classes=classes, workers=args.workers,
                                     ais=not args.no_ais, base=args.scenario or montecarlo.BASE,
                                     draw_only=args.draw_only)
            except (ValueError, ConfigError) as exc:
                print(f"sonarnav study montecarlo: {exc}", file=sys.stderr)
                return 2
            return 0
        if args.study == "clutter":
            from .evaluation import labelled

            try:
                labelled.clutter_study(args.out, scenario=args.scenario or "harbour-clutter",
                                       max_frames=40 if args.quick else 300, runs=args.runs or (1 if args.quick else 3),
                                       say=lambda text: print(text, file=sys.stderr))
            except ConfigError as exc:
                print(f"sonarnav study clutter: {exc}", file=sys.stderr)
                return 2
            print(f"wrote {Path(args.out) / 'study.md'}, study.json, report.md, examples/")
            return 0
        from .studies import study

        study.run_study(args.study, args.out, workers=args.workers, quick=args.quick)
        return 0
    if args.command == "deploy":
        from .field import deploy

        if args.action == "init":
            inst = deploy.init(args.dir, boat_address=args.boat_address)
            print(f"wrote {inst.root}: certs/, users.txt, boat-services.password, boat-router.json5, "
                  f"shore-router.json5\nboat: /etc/sonarnav/ gets certs/ca.pem, certs/boat.*, users.txt, "
                  f"boat-services.password, boat-router.json5\nshore: /etc/sonarnav/ gets certs/ca.pem, "
                  f"certs/shore.*, shore-router.json5")
            return 0
        errors, notes = deploy.check(args.dir)
        for n in notes:
            print(f"note: {n}")
        for e in errors:
            print(f"error: {e}")
        print(f"{args.dir}: {'OK' if not errors else f'{len(errors)} error(s)'}")
        return 0 if not errors else 1
    if args.command in ("record", "replay"):
        from .field import recorder
        from ..services import runtime
        from ..services.runtime import StopFlag
        from ..services.sonar.deltat import DeltaTError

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
    if args.command == "segment":
        from .evaluation import frames

        try:
            params = segmentation_params(args)
            r = frames.segment_folder(args.folder, frame_layout(args), args.out, params, zone_choice(args), args.overlays,
                                      say=lambda text: print(text, file=sys.stderr))
        except (ValueError, OSError) as exc:
            print(f"sonarnav segment: {exc}", file=sys.stderr)
            return 2
        print(f"fan: {r['geometry']}")
        print(r["zone"])
        print(f"{r['frames']} frames, {r['detections']} detections: wrote {r['csv']}")
        return 0
    if args.command == "eval" and args.stage == "calibration":
        from .evaluation import calibration, frames
        from ..services.config import ConfigError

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
    if args.command == "eval" and args.stage == "frames":
        from .evaluation import frames, labelled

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
    if args.command == "export":
        from .running import scenario
        from .evaluation import frames, labelled
        from ..services.config import ConfigError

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
    if args.command == "eval":
        from .running import scenario
        from .evaluation import segeval
        from ..services.config import ConfigError
        from ..services.segmentation.core import SegmentationParams
        from ..services.sonar.core import SonarParams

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
    if args.command == "instruments":
        if args.action == "check":
            from .field import check

            return check.main(args)
        from .field import simulate

        return simulate.run(args)
    if args.command == "viewer":
        from .running import viewer

        return viewer.main(args.recordings, bind=args.bind, port=args.port, screenshots_dir=args.screenshots,
                           timeout_s=args.timeout)
    if args.command == "bench":
        from .evaluation import bench

        return bench.main(args)
    return 2


if __name__ == "__main__":
    sys.exit(main())
