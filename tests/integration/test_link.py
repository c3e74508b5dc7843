"""The boat and the shore in two network namespaces joined by a veth pair (made here, with
private addresses that exist only inside them). The radio: 5 Mbit/s (tc tbf), 5 % random
loss each way (nftables, where installed), 50 ms of delay each way (a user-space proxy:
this kernel has no tc netem); cut for about 30 s of simulated time mid-run, then back. The
boat carries on to its goal without waiting for the shore, and the shore's recording
resumes when the link returns."""

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from conftest import child_env
from helpers import linked, sh
from sonarnav.services.shell import runtime
from sonarnav.services.shell.config import to_dict, to_toml
from sonarnav.services.shell.registry import service_class

pytestmark = pytest.mark.integration
BOAT_IP, SHORE_IP = "10.77.0.1", "10.77.0.2"


@pytest.fixture
def namespaces():
    with linked("sn", BOAT_IP, SHORE_IP) as (boat, shore, dev_boat, dev_shore):
        # the radio: 5 Mbit/s (tc netem is not in this kernel; tbf is)
        for ns, dev in ((boat, dev_boat), (shore, dev_shore)):
            sh("ip", "netns", "exec", ns, "tc", "qdisc", "add", "dev", dev, "root", "tbf", "rate", "5mbit",
               "burst", "32kbit", "latency", "200ms")
        lossy = shutil.which("nft") is not None
        if lossy:  # 5 % of packets lost each way: meta random is uniform over 32 bits
            sh("ip", "netns", "exec", boat, "nft", "add", "table", "inet", "radio")
            for chain, hook, side in (("in", "input", "iifname"), ("out", "output", "oifname")):
                sh("ip", "netns", "exec", boat, "nft", "add", "chain", "inet", "radio", chain,
                   f"{{ type filter hook {hook} priority 0; }}")
                sh("ip", "netns", "exec", boat, "nft", "add", "rule", "inet", "radio", chain, side, dev_boat, "meta",
                   "random", "<", str(int(0.05 * 2 ** 32)), "drop")
        yield boat, shore, dev_boat, lossy


def test_link_cut_mid_run(namespaces, tmp_path):
    boat, shore, boat_dev, lossy = namespaces
    out = tmp_path / "boat"
    env = child_env(tmp_path)
    proxy = subprocess.Popen(["ip", "netns", "exec", boat, sys.executable, str(Path(__file__).with_name("delay_proxy.py")),
                              f"{BOAT_IP}:7449", f"{BOAT_IP}:7448", "0.05"], env=env)
    sim = subprocess.Popen(["ip", "netns", "exec", boat, sys.executable, "-m", "sonarnav.tools.cli", "sim",
                            "paper-static", "--out", str(out), "--link", f"tcp/{BOAT_IP}:7448", "--speed", "2"],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    cls = runtime.config_class(service_class("monitor"))
    data = to_dict(cls())
    data["zenoh"]["connect"] = [f"tcp/{BOAT_IP}:7449"]  # through the delaying proxy
    data["params"].update(recording_path=str(tmp_path / "shore.rrd"))
    cfg = tmp_path / "shore-monitor.toml"
    cfg.write_text(to_toml(data))
    shore_log = open(tmp_path / "shore-monitor.log", "wb")
    monitor = None
    cut_at = restored_at = None
    lines = []
    try:
        for line in sim.stdout:
            lines.append(line)
            if "all services up" in line and monitor is None:
                monitor = subprocess.Popen(["ip", "netns", "exec", shore, sys.executable, "-m", "sonarnav.tools.cli",
                                            "service", "monitor", "--config", str(cfg)], stdout=shore_log,
                                           stderr=subprocess.STDOUT, env=env)
            if monitor is not None and cut_at is None and "t =   2" in line:  # about 20-30 s simulated
                sh("ip", "-n", boat, "link", "set", boat_dev, "down")
                cut_at = time.monotonic()
            # x2: 30 s simulated, and some 25 s of wall time left after it for the shore's session
            # to come back (it took about 3.5 s here)
            if cut_at is not None and restored_at is None and time.monotonic() - cut_at >= 15.0:
                sh("ip", "-n", boat, "link", "set", boat_dev, "up")
                restored_at = time.monotonic()
        sim.wait(timeout=300)
    finally:
        if sim.poll() is None:
            sim.kill()
        if monitor is not None:
            monitor.terminate()
            monitor.wait(timeout=10)
        proxy.kill()
        proxy.wait()
    text = "".join(lines)
    assert sim.returncode == 0, text
    assert cut_at is not None and restored_at is not None, text
    r = json.loads((out / "result.json").read_text())
    assert r["reached_goal"] and not r["collided"], r
    assert r["restarts"] == {}
    # nothing on the boat waited for the shore: an uncut run reaches the goal at 105-107 s;
    # without the router's radio-may-drop rule this run stalled to 163 s
    assert r["time_to_goal_s"] < 120, f"the boat waited for the shore: goal at {r['time_to_goal_s']} s"
    assert monitor.returncode == 0

    from rerun.chunk import RrdReader
    import pyarrow as pa

    stamps, logged = [], []
    for chunk in RrdReader(tmp_path / "shore.rrd").store().stream():
        if chunk.entity_path == "/world/vehicle/truth":
            batch = chunk.to_record_batch()
            stamps += [ns / 1e9 for ns in batch.column("sim_time").cast(pa.int64()).to_pylist()]  # durations, ns
            logged += [ns / 1e9 for ns in batch.column("log_time").cast(pa.int64()).to_pylist()]  # wall clock, ns
    stamps.sort()
    logged.sort()
    assert stamps, (tmp_path / "shore-monitor.log").read_text()
    gaps = [b - a for a, b in zip(stamps, stamps[1:])]
    wall_gaps = [b - a for a, b in zip(logged, logged[1:])]
    # Truth frames come every 0.1 s simulated (0.05 s of wall time at x2). During the cut (15 s
    # of wall time) the shore logs nothing; when the link returns, what the kernel's socket
    # buffers held may still arrive and fill part or all of the hole in simulated time (seen:
    # holes of 0.1 to 82.5 s), but never the hole in the wall time it was logged at.
    assert max(wall_gaps) >= 10.0, f"the shore logged through the cut (largest wall-time gap {max(wall_gaps):.1f} s)"
    assert stamps[-1] >= r["sim_time_s"] - 10.0, "the shore's recording did not resume after the cut"
    print(f"boat: {r['sim_time_s']} s simulated in {r['wall_time_s']} s, goal at {r['time_to_goal_s']} s; shore: "
          f"largest gap {max(gaps):.1f} s simulated, {max(wall_gaps):.1f} s of wall time, last truth at {stamps[-1]:.1f} s, {len(stamps)} truth frames; "
          f"loss {'5 %' if lossy else 'none (no nft)'}, delay 50 ms")
