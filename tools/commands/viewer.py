"""`sonarnav viewer`: recordings in a browser, or a PNG of each panel."""

from __future__ import annotations

from .options import _at_least

NAMES = ("viewer",)


def add(sub) -> None:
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


def run(args) -> int:
    from ..running import viewer

    return viewer.main(args.recordings, bind=args.bind, port=args.port, screenshots_dir=args.screenshots,
                       timeout_s=args.timeout)
