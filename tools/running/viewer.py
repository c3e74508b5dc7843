"""`sonarnav viewer`: recordings in a browser, for a shore machine without a desktop, and
`sonarnav viewer --screenshots DIR`: what the shore sees, panel by panel, taken in headless
Chromium.

Finished recordings are served as files over HTTP beside Rerun's web viewer, so the viewer
opens them as recordings ("Imported"), not as a live stream with a latency badge. A live run
is watched through `rerun --serve-web` (the shore's sonarnav-viewer unit), which the monitor
streams to."""

from __future__ import annotations

import functools
import http.server
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
import urllib.request
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .sim import free_port

CHROMIUM_FLAGS = ("--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-sync",
                  "--disable-background-networking", "--disable-component-update")


class _Files(http.server.SimpleHTTPRequestHandler):
    """The recordings and layouts (.rrd, .rbl) of a folder, and nothing else of it (a run's
    folder holds its configuration too), readable by the viewer's page on another port."""

    def send_head(self):
        name = urllib.parse.unquote(urllib.parse.urlsplit(self.path).path).lstrip("/")
        if "/" in name or not name.endswith((".rrd", ".rbl")):
            self.send_error(404, "only recordings (.rrd) and layouts (.rbl) are served")
            return None
        return super().send_head()

    def end_headers(self):
        self.send_header("Access-Control-Allow-Origin", "*")
        super().end_headers()

    def log_message(self, format, *args):  # the viewer's many range requests are not news
        pass


@dataclass
class Served:
    """A web viewer and the recordings' folder, both on `bind`; `url(name)` opens one."""

    bind: str
    web_port: int
    files: http.server.ThreadingHTTPServer
    process: subprocess.Popen

    def file_url(self, name: str) -> str:
        return f"http://{self.bind}:{self.files.server_address[1]}/{urllib.parse.quote(name)}"

    def url(self, *names: str) -> str:
        # persist=0: the viewer keeps no state in the browser across visits (a new recording opens
        # with its own layout)
        query = "&".join(["persist=0"] + ["url=" + urllib.parse.quote(self.file_url(n), safe="") for n in names])
        return f"http://{self.bind}:{self.web_port}/?{query}"

    def answers(self) -> bool:
        try:
            with urllib.request.urlopen(f"http://{self.bind}:{self.web_port}/", timeout=2) as r:
                return r.status == 200
        except OSError:
            return False

    def close(self) -> None:
        self.files.shutdown()
        self.files.server_close()
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def rerun_binary() -> str:
    """Rerun's own executable. (The `rerun` script of the venv runs it as a child and, killed,
    leaves it running: systemd stops the whole unit, a Popen would stop the script only.)"""
    import rerun_cli

    return str(Path(rerun_cli.__file__).with_name("rerun"))


def serve(folder: str | Path, bind: str = "127.0.0.1", web_port: int = 9090, files_port: int = 0) -> Served:
    """Rerun's web viewer on `web_port` (its own process, stopped by close()) and `folder`
    over HTTP on `files_port` (0: any free)."""
    files = http.server.ThreadingHTTPServer((bind, files_port), functools.partial(_Files, directory=str(folder)))
    threading.Thread(target=files.serve_forever, name="recordings", daemon=True).start()
    # (its gRPC server, which a live monitor would stream to, is not used: any free port)
    process = subprocess.Popen([rerun_binary(), "--serve-web", "--bind", bind,
                                "--port", str(free_port(host=bind)), "--web-viewer-port", str(web_port)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    served = Served(bind, web_port, files, process)
    deadline = time.monotonic() + 20.0
    while not served.answers():
        if process.poll() is not None or time.monotonic() > deadline:
            served.close()
            raise RuntimeError(f"the Rerun web viewer did not start on {bind}:{web_port}: "
                               f"{(process.stderr.read() if process.poll() is not None else 'no answer in 20 s')[-400:]}")
        time.sleep(0.2)
    return served


# -- screenshots --------------------------------------------------------------------------------

def panels(start_m, goal_m) -> dict:
    """The whole layout, and each of its panels alone (the states with the legend), by name."""
    import rerun.blueprint as rrb

    from ...services.monitor import layout

    v = layout.views(start_m, goal_m)
    alone = {"sonar-view": v["sonar-view"], "world": v["world"], "chart": v["chart"], "plots": v["plots"],
             "states": rrb.Vertical(v["states"], v["legend"], row_shares=[1, 1])}
    return {"layout": layout.blueprint(start_m, goal_m),
            **{name: rrb.Blueprint(view, rrb.TimePanel(state="collapsed", play_state="following"), collapse_panels=True)
               for name, view in alone.items()}}


def chromium() -> str | None:
    """The Chromium to drive, or None (the screenshots then cannot be taken)."""
    return shutil.which("chromium") or shutil.which("chromium-browser")


def loaded(png: bytes, colours: list[tuple[int, int, int]], at_least: int = 30) -> bool:
    """Whether a screenshot shows the recording: `at_least` pixels in one of `colours` (the
    monitor's own, which the viewer's interface does not use). No colours: any page."""
    import cv2

    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)[..., ::-1].astype(int)
    return not colours or any(int((np.abs(img - c).max(axis=-1) <= 12).sum()) >= at_least for c in colours)


def screenshots(recording: str | Path, out: str | Path, start_m=(0.0, 0.0), goal_m=(0.0, 20.0),
                size=(1600, 900), timeout_s: float = 120.0, progress=print) -> list[Path]:
    """One PNG a panel (and the whole layout) of `recording`, as Chromium shows it in Rerun's
    web viewer. Raises RuntimeError when Chromium is missing or a page never shows the
    recording's colours within `timeout_s`."""
    from playwright.sync_api import sync_playwright

    from ...services.monitor import layout

    exe = chromium()
    if exe is None:
        raise RuntimeError("no Chromium on this machine (Debian: apt-get install chromium)")
    recording = Path(recording).resolve()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="sonarnav-viewer-"))
    try:
        # The whole layout is the recording as it opens (its own layout); each panel alone is a
        # copy without the recording's layout, which would otherwise win over the panel's.
        (work / "recording.rrd").symlink_to(recording)
        from rerun.chunk import RrdReader

        RrdReader(str(recording)).store().write_rrd(work / "data.rrd", application_id="sonarnav",
                                                    recording_id="screenshots")
        names = []
        for name, bp in panels(start_m, goal_m).items():
            if name != "layout":
                bp.save("sonarnav", str(work / f"{name}.rbl"))
            names.append(name)
        # what each panel draws in the monitor's colours: the sign that the page shows the recording
        drawn = [layout.VEHICLE, layout.LAND, layout.PROTECTION, layout.OBSTACLE, layout.PATH]
        signs = {"layout": drawn, "sonar-view": [layout.PROTECTION, layout.OBSTACLE, layout.PATH, layout.GOAL],
                 "world": drawn, "chart": drawn, "plots": [s.color for s in layout.SERIES.values()], "states": []}
        hex_rgb = {k: [layout.rgb_of(c) for c in v] for k, v in signs.items()}
        served = serve(work, web_port=free_port())
        written = []
        try:
            with sync_playwright() as p:
                browser = p.chromium.launch(executable_path=exe, args=list(CHROMIUM_FLAGS))
                try:
                    for name in names:
                        url = (served.url("recording.rrd") if name == "layout"
                               else served.url("data.rrd", f"{name}.rbl"))
                        png = shoot(browser, url, hex_rgb[name], size, timeout_s)
                        path = out / f"{name}.png"
                        path.write_bytes(png)
                        if not loaded(png, hex_rgb[name]):
                            raise RuntimeError(f"the web viewer did not show {recording.name} ({name}) within "
                                               f"{timeout_s:.0f} s: {path} is what it showed")
                        written.append(path)
                        progress(f"  {path}")
                finally:
                    browser.close()
        finally:
            served.close()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return written


def shoot(browser, url: str, colours, size, timeout_s: float) -> bytes:
    """A screenshot of `url` once it shows one of `colours` and has settled (alike for three
    screenshots 4 s apart: a recording loads in spurts), or the last one at `timeout_s`."""
    # a context of its own: the viewer keeps its state in the page's storage, which the next
    # page would otherwise open with
    context = browser.new_context(viewport={"width": size[0], "height": size[1]})
    page = context.new_page()
    try:
        page.goto(url)
        deadline = time.monotonic() + timeout_s
        alike, previous = 0, b""
        while True:
            time.sleep(4.0)
            png = page.screenshot(timeout=timeout_s * 1000)
            alike = alike + 1 if png == previous else 0
            if (alike >= 2 and loaded(png, colours)) or time.monotonic() > deadline:
                return png
            previous = png
    finally:
        context.close()


def run_of(recording: str | Path) -> tuple[tuple[float, float], tuple[float, float]]:
    """The start and goal a recording's monitor logged (world/start, world/goal)."""
    from rerun.chunk import RrdReader

    found = {}
    for chunk in RrdReader(str(recording)).store().stream():
        name = str(chunk.entity_path)
        if name in ("/world/start", "/world/goal"):
            batch = chunk.to_record_batch()
            if "Points3D:positions" in batch.schema.names:
                xyz = batch.column("Points3D:positions").to_pylist()[-1][0]
                found[name] = (float(xyz[0]), float(xyz[1]))
    return found.get("/world/start", (0.0, 0.0)), found.get("/world/goal", (0.0, 20.0))


def main(recordings: list[str], bind: str = "127.0.0.1", port: int = 9090, screenshots_dir: str | None = None,
         timeout_s: float = 600.0) -> int:
    """`sonarnav viewer`: serve until stopped (Ctrl-C, SIGTERM), or take the screenshots."""
    paths = [Path(r).resolve() for r in recordings]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        print(f"sonarnav viewer: no such recording: {', '.join(missing)}", file=sys.stderr)
        return 2
    if screenshots_dir:
        start, goal = run_of(paths[0])
        print(f"sonarnav viewer: screenshots of {paths[0]} in headless Chromium")
        from playwright.sync_api import Error as BrowserError

        try:
            screenshots(paths[0], screenshots_dir, start, goal, timeout_s=timeout_s)
        except (RuntimeError, BrowserError) as exc:
            print(f"sonarnav viewer: {exc}", file=sys.stderr)
            return 1
        return 0
    folders = {p.parent for p in paths}
    if len(folders) > 1:
        print("sonarnav viewer: the recordings must be in one folder (it is served as it is)", file=sys.stderr)
        return 2
    try:
        served = serve(folders.pop(), bind=bind, web_port=port, files_port=port + 1)
    except (OSError, RuntimeError) as exc:
        print(f"sonarnav viewer: {exc}", file=sys.stderr)
        return 1
    try:
        print(f"sonarnav viewer: open in a browser (Ctrl-C stops):\n  {served.url(*(p.name for p in paths))}",
              flush=True)
        while served.process.poll() is None:
            time.sleep(0.5)
        print("sonarnav viewer: the web viewer stopped", file=sys.stderr)
        return 1
    finally:
        served.close()
