"""The shore's viewer: the systemd unit's own command serves Rerun's web viewer, the monitor
streams to it, and headless Chromium (where it is installed) shows the recording; a finished
recording is served as a file by `sonarnav viewer`; each stops on SIGTERM within 2 s."""

import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from sonarnav.schemas import messages as m
from sonarnav.services.monitor import layout
from sonarnav.services.monitor import service as monitor_mod
from helpers import NoBus, linked
from sonarnav.tools.running import viewer

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
QUAY, ZONE = layout.rgb_of(layout.LAND), layout.rgb_of(layout.PROTECTION)  # as a screenshot holds them
BIN = Path(sys.executable).parent

try:
    import playwright.sync_api  # noqa: F401
    NO_BROWSER = None if viewer.chromium() else "no Chromium on this machine (Debian: apt-get install chromium)"
except ImportError:
    NO_BROWSER = "playwright is not installed"




def page_answers(url: str) -> int:
    try:
        with urllib.request.urlopen(url, timeout=3) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code
    except OSError:
        return 0


def wait_for(url: str, timeout_s: float = 30.0) -> int:
    deadline = time.monotonic() + timeout_s
    while (status := page_answers(url)) == 0 and time.monotonic() < deadline:
        time.sleep(0.2)
    return status


def alive(marker: str) -> list[int]:
    """The processes whose command line holds `marker`."""
    found = []
    for d in Path("/proc").iterdir():
        try:
            if d.name.isdigit() and marker in (d / "cmdline").read_bytes().replace(b"\0", b" ").decode():
                found.append(int(d.name))
        except OSError:
            pass
    return found


def stop(proc: subprocess.Popen, marker: str, group: bool = False) -> float:
    """SIGTERM to the process, or to its whole group as systemd stops a unit (every process of
    its cgroup): the seconds until none of them (their command lines holding `marker`) is left."""
    t0 = time.monotonic()
    if group:
        os.killpg(proc.pid, signal.SIGTERM)
    else:
        proc.send_signal(signal.SIGTERM)
    while alive(marker) and time.monotonic() - t0 < 5:
        time.sleep(0.05)
    took = time.monotonic() - t0
    for pid in alive(marker):  # (then the test fails on the time; nothing is left behind)
        os.kill(pid, signal.SIGKILL)
    proc.wait(timeout=5)
    return took


def a_recording(monitor) -> None:
    """A mission beside a quay, a ping's obstacles and plan, truths and plots: enough for
    every panel to draw something in the monitor's colours."""
    monitor.on_message("mission/current", m.Mission(mission_id="t", start_m=(0.0, 0.0), goal_m=(3.5, 22.0),
                                                    origin_lat_deg=43.0, origin_lon_deg=5.0), 0.0)
    quay = m.TruthWall(points_m=np.array([[-2.0, -10.0], [-2.0, 34.0]]), thickness_m=1.0)
    pile = m.TruthObstacle(x_m=1.0, y_m=9.0, radius_m=0.8)
    for i in range(20):
        t = 0.5 * i
        monitor.on_message("sim/truth", m.Truth(stamp_s=t, x_m=0.05 * i, y_m=0.4 * i, heading_rad=0.1,
                                                surge_m_s=0.5, yaw_rate_rad_s=0.0, vehicle_radius_m=0.3,
                                                obstacles=[pile], walls=[quay]), 0.0)
        monitor.on_message("perception/obstacles", m.Obstacles(stamp_s=t, ping_number=i, process_time_ms=3.0, obstacles=[
            m.Obstacle(shape="circle", center_m=(1.0, 9.0 - 0.4 * i), semi_axes_m=(0.8, 0.8),
                       protection_semi_axes_m=(3.0, 3.0))]), 0.0)
        monitor.on_message("planning/path", m.Path(
            stamp_s=t, ping_number=i, plan_id=i, path_found=True, plan_time_ms=5.0, path_length_m=20.0,
            sonar_path_px=np.array([[499, 433], [300, 300], [100, 433]], dtype=np.int32),
            waypoints_world_m=np.array([[0.0, 1.3], [-1.0, 6.0]]), goal_view_px=(150, 433)), 0.0)
        monitor.on_message("control/thrust", m.ThrustCommand(stamp_s=t, left=150 + i, right=140), 0.0)
    monitor.shutdown(0.0)


def shore_env(tmp_path: Path) -> dict:
    """The environment the shore's units give: Rerun's settings from a copy of deploy/shore/xdg
    (whatever writes its settings there writes them in the copy, not in the repository)."""
    shutil.copytree(DEPLOY / "shore" / "xdg", tmp_path / "xdg")
    return {**os.environ, "XDG_CONFIG_HOME": str(tmp_path / "xdg"), "HOME": str(tmp_path)}


def unit_command(unit: Path, grpc_port: int, web_port: int) -> list[str]:
    """The unit's ExecStart, as systemd would run it here: its environment's defaults
    expanded, this checkout's executables, and free ports."""
    text = unit.read_text()
    env = dict(re.findall(r"^Environment=(\w+)=(\S*)$", text, re.M))
    exec_start = re.search(r"^ExecStart=(.+)$", text, re.M).group(1)
    exec_start = re.sub(r"\$\{(\w+)\}", lambda mt: env[mt.group(1)], exec_start)
    argv = shlex.split(exec_start.replace("/opt/sonarnav/.venv/bin/", f"{BIN}/"))
    argv[argv.index("--port") + 1] = str(grpc_port)
    argv[argv.index("--web-viewer-port") + 1] = str(web_port)
    return argv


def test_the_shore_viewer_unit_serves_the_live_run_and_stops_on_sigterm(tmp_path):
    unit = DEPLOY / "shore" / "systemd" / "sonarnav-viewer.service"
    grpc_port, web_port = viewer.free_port(), viewer.free_port()
    argv = unit_command(unit, grpc_port, web_port)
    assert argv[0] == str(BIN / "rerun") and "--serve-web" in argv and argv[argv.index("--bind") + 1] == "127.0.0.1"
    env = shore_env(tmp_path)
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        assert wait_for(f"http://127.0.0.1:{web_port}/") == 200, proc.stderr.read() if proc.poll() is not None else ""
        with urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=5) as r:
            assert "re_viewer" in r.read().decode()  # Rerun's own page, which loads the viewer
        # the shore's monitor streams to it, as deploy/shore/config/monitor.toml says
        params = monitor_mod.MonitorParams(recording_path="", viewer_url=f"rerun+http://127.0.0.1:{grpc_port}/proxy")
        a_recording(monitor_mod.Monitor(params, NoBus()))
        if NO_BROWSER is None:
            png = browse(f"http://127.0.0.1:{web_port}/?url="
                         + urllib.parse.quote(f"rerun+http://127.0.0.1:{grpc_port}/proxy", safe=""))
            assert viewer.loaded(png, [QUAY, ZONE]), "the page never showed the run"
    finally:
        took = stop(proc, f"--web-viewer-port {web_port}", group=True)
    assert took < 2.0 and proc.returncode is not None


def browse(url: str, timeout_s: float = 90.0) -> bytes:
    """A screenshot of `url` in headless Chromium once it shows the quay and a protection zone."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=viewer.chromium(), args=list(viewer.CHROMIUM_FLAGS))
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.goto(url)
            deadline = time.monotonic() + timeout_s
            while True:
                time.sleep(2.0)
                png = page.screenshot(timeout=timeout_s * 1000)
                if viewer.loaded(png, [QUAY]) and viewer.loaded(png, [ZONE]):
                    return png
                if time.monotonic() > deadline:
                    return png
        finally:
            browser.close()


def test_a_finished_recording_is_served_as_a_file_and_nothing_else(tmp_path):
    params = monitor_mod.MonitorParams(recording_path=str(tmp_path / "recording.rrd"))
    a_recording(monitor_mod.Monitor(params, NoBus()))
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "mission.toml").write_text("secret = 1\n")
    (tmp_path / "result.json").write_text("{}")
    port = viewer.free_port()
    proc = subprocess.Popen([str(BIN / "sonarnav"), "viewer", str(tmp_path / "recording.rrd"), "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = ""
        deadline = time.monotonic() + 30
        while "http://" not in line and time.monotonic() < deadline and proc.poll() is None:
            line = proc.stdout.readline()
        url = line.strip()
        assert url.startswith(f"http://127.0.0.1:{port}/?persist=0&url=http"), (line, proc.stderr.read() if proc.poll() else "")
        assert page_answers(f"http://127.0.0.1:{port}/") == 200
        file_url = urllib.parse.unquote(url.split("url=", 1)[1])
        with urllib.request.urlopen(file_url, timeout=5) as r:
            assert r.read() == (tmp_path / "recording.rrd").read_bytes()
            assert r.headers["Access-Control-Allow-Origin"] == "*"  # the page is on the other port
        files = file_url.rsplit("/", 1)[0]
        assert page_answers(f"{files}/result.json") == 404
        assert page_answers(f"{files}/config/mission.toml") == 404
        assert page_answers(f"{files}/") == 404
    finally:
        took = stop(proc, f"--web-viewer-port {port}")  # sonarnav viewer, and the web viewer it started
    assert took < 2.0
    assert proc.returncode == 130  # stopped, as every sonarnav command is, by SIGTERM


@pytest.mark.skipif(NO_BROWSER is not None, reason=NO_BROWSER or "")
def test_screenshots_of_each_panel_in_headless_chromium(tmp_path):
    """`sonarnav viewer --screenshots` loads the recording in Rerun's web viewer in Chromium
    and writes one PNG a panel, each taken once the panel shows the recording's colours."""
    params = monitor_mod.MonitorParams(recording_path=str(tmp_path / "recording.rrd"))
    a_recording(monitor_mod.Monitor(params, NoBus()))
    out = tmp_path / "shots"
    # a temporary folder of its own (short: Chromium's socket path in it must be under 108 bytes)
    scratch = Path(tempfile.mkdtemp(prefix="snv-"))
    try:
        proc = subprocess.run([str(BIN / "sonarnav"), "viewer", str(tmp_path / "recording.rrd"), "--screenshots",
                               str(out)], capture_output=True, text=True, timeout=900,
                              env={**os.environ, "TMPDIR": str(scratch)})
        left = [p.name for p in scratch.iterdir()]
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(f"{n}.png" for n in ("layout", "sonar-view", "world", "chart", "plots", "states"))
    import cv2

    for name in names:
        img = cv2.imread(str(out / name))
        assert img.shape[:2] == (900, 1600), name
    assert viewer.loaded((out / "chart.png").read_bytes(), [QUAY])
    assert viewer.loaded((out / "sonar-view.png").read_bytes(), [ZONE])
    assert not [n for n in left if n.startswith("sonarnav-viewer-")]  # the copies it made for the browser are gone


def test_no_recording_is_a_clear_error(tmp_path):
    proc = subprocess.run([str(BIN / "sonarnav"), "viewer", str(tmp_path / "missing.rrd")], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and "no such recording" in proc.stderr


SHORE_IP, LAPTOP_IP = "10.78.0.1", "10.78.0.2"


@pytest.fixture
def shore_network():
    """The shore station and a watch officer's laptop, two network namespaces on one link."""
    with linked("vw", SHORE_IP, LAPTOP_IP) as (shore, laptop, _, _):
        yield shore, laptop


IN_NAMESPACE = """
import sys, time, urllib.request
sys.path[:0] = [{here!r}, {tests!r}]
import test_viewer as t
from sonarnav.services.monitor import layout, service as monitor_mod
from sonarnav.tools.running import viewer
what, url = sys.argv[1], sys.argv[2]
if what == "monitor":
    t.a_recording(monitor_mod.Monitor(monitor_mod.MonitorParams(recording_path="", viewer_url=url), t.NoBus()))
elif what == "page":
    print(t.wait_for(url))
else:  # the port the browser reads the run from
    import socket
    host, port = url.rsplit(":", 1)
    with socket.create_connection((host, int(port)), timeout=10):
        print("open")
"""


def test_a_laptop_on_the_shore_network_watches_the_run(shore_network, tmp_path):
    """The unit bound to the shore's address (viewer.env): from another machine of that
    network, the page answers and the port the page reads the run from is open, while the
    shore's monitor streams to that address. (Chromium itself is driven on loopback above:
    inside a network namespace it stalls on the viewer's 43 MB WebAssembly download, which curl
    fetches from the same namespace in 0.2 s.)"""
    shore, laptop = shore_network
    unit = DEPLOY / "shore" / "systemd" / "sonarnav-viewer.service"
    argv = unit_command(unit, 9876, 9090)  # the unit's own ports: the namespace has no others
    argv[argv.index("--bind") + 1] = SHORE_IP  # SONARNAV_VIEWER_ADDRESS from /etc/sonarnav/viewer.env
    env = shore_env(tmp_path)
    script = tmp_path / "in_namespace.py"
    script.write_text(IN_NAMESPACE.format(here=str(Path(__file__).parent), tests=str(Path(__file__).parents[1])))

    def run_in(ns, what, url, timeout):
        return subprocess.run(["ip", "netns", "exec", ns, sys.executable, str(script), what, url], env=env,
                              capture_output=True, text=True, timeout=timeout)

    proc = subprocess.Popen(["ip", "netns", "exec", shore, *argv], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        page = run_in(laptop, "page", f"http://{SHORE_IP}:9090/", 60)
        assert page.stdout.strip() == "200", page.stdout + page.stderr
        streamed = run_in(shore, "monitor", f"rerun+http://{SHORE_IP}:9876/proxy", 120)
        assert streamed.returncode == 0, streamed.stderr
        grpc = run_in(laptop, "grpc", f"{SHORE_IP}:9876", 60)
        assert grpc.stdout.strip() == "open", grpc.stderr
        assert page_answers("http://127.0.0.1:9090/") == 0  # bound to the shore's address only
    finally:
        took = stop(proc, f"--bind {SHORE_IP}", group=True)
    assert took < 2.0
