"""What several commands' arguments share: bounded numbers, another sonar's frames, the segmentation's
settings, the protection zones."""

from __future__ import annotations

import argparse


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
    from ...services.segmentation.core import SegmentationParams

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
    from ..evaluation import frames

    return frames.ZoneChoice(args.vehicle_radius_m, args.speed_m_s, args.protection_radius_m)


def frame_layout(args):
    from ..evaluation import frames

    return frames.FrameLayout(sector_deg=args.sector_deg, max_range_m=args.range_m, min_range_m=args.min_range_m,
                              apex_px=tuple(args.apex) if args.apex else None, resolution_m=args.resolution_m,
                              auto=args.auto, polar=getattr(args, "polar", None),
                              beam_angles_deg=frames.read_beam_angles(args.beam_angles)
                              if getattr(args, "beam_angles", None) else None,
                              range_resolution_m=getattr(args, "range_resolution_m", None))
