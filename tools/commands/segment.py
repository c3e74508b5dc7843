"""`sonarnav segment`: a recording, or another sonar's frames, segmented."""

from __future__ import annotations

import sys

from .options import (add_frame_options, add_segmentation_options, segmentation_params, add_zone_options,
                      zone_choice, frame_layout)

NAMES = ("segment",)


def add(sub) -> None:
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


def run(args) -> int:
    from ..evaluation import frames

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
