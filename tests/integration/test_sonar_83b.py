"""The DeltaT's 83B output into the pipeline: a sonar service receiving datagrams over UDP
(bad ones rejected and counted, the service carrying on), replaying a recorded .83B file,
and a whole scenario run from 83B datagrams."""

import datetime as dt
import json
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import VEHICLE, Listener, child_env, free_port, status_of, wait_alive
from helpers import udp_port
from sonarnav.schemas import encode
from sonarnav.schemas import keys as K
from sonarnav.schemas import messages as m
from sonarnav.services.sonar import deltat
from sonarnav.services.sonar.core import SonarParams, render_ping

pytestmark = pytest.mark.integration
SONAR = SonarParams()


def datagram(n, when=dt.datetime(2026, 12, 14, 12, 0, 0)):
    image = render_ping(SONAR, np.zeros(2), 0.0, [(0.0, 10.0, 0.5)], np.random.default_rng(n))
    return image, deltat.encode(n, when, image, SONAR.beam_angles_rad, SONAR.range_resolution_m,
                                SONAR.max_range_m, 1500.0, SONAR.frequency_hz)



def test_udp_source_publishes_valid_datagrams_and_rejects_bad_ones(cluster):
    port = udp_port()
    cluster.start_service("sonar", {"source": "udp", "listen": f"127.0.0.1:{port}"})
    with cluster.session() as s:
        wait_alive(s, {"sonar"})
        pings = Listener(s, "sensors/sonar/ping")
        image, good = datagram(41)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(b"83P" + good[3:], ("127.0.0.1", port))  # wrong magic
            tx.sendto(good[:-100], ("127.0.0.1", port))  # cut short
            tx.sendto(good, ("127.0.0.1", port))
        _, ping = pings.wait_for(lambda p: p.ping_number == 41)
        assert np.array_equal(ping.intensities, image)
        np.testing.assert_allclose(ping.beam_angles_rad, SONAR.beam_angles_rad, atol=1e-4)
        assert len(pings.all()) == 1
        deadline = time.monotonic() + 5
        while status_of(s, "sonar").detail.get("rejected_83b") != 2 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert status_of(s, "sonar").detail["rejected_83b"] == 2
    log = cluster.log("sonar")
    assert "magic b'83P' is not b'83B'" in log and "60156 bytes, but 120 beams" in log


def test_file_source_replays_at_the_recorded_pace(cluster, tmp_path):
    path = tmp_path / "field.83B"
    t0 = dt.datetime(2026, 12, 14, 12, 0, 0)
    path.write_bytes(b"".join(datagram(i, t0 + dt.timedelta(seconds=0.5 * i))[1] for i in range(5)))
    cluster.start_service("sonar", {"source": "file", "path": str(path)})
    with cluster.session() as s:
        pings = Listener(s, "sensors/sonar/ping")
        wait_alive(s, {"sonar"})
        pings.wait_for(lambda p: p.ping_number == 4, timeout=10)
        times = {p.ping_number: t for t, p in pings.all()}
    if 0 in times:  # the first may go out before the listener is up
        assert times[4] - times[0] == pytest.approx(2.0, abs=0.25)
    assert times[4] - times[2] == pytest.approx(1.0, abs=0.2)


def test_a_bad_file_is_a_configuration_error(tmp_path):
    path = tmp_path / "bad.83B"
    path.write_bytes(b"not a sonar file" * 20)
    cfg = tmp_path / "sonar.toml"
    cfg.write_text(f'[zenoh]\nconnect = ["tcp/127.0.0.1:{free_port()}"]\n[params]\nsource = "file"\npath = "{path}"\n')
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "service", "sonar", "--config", str(cfg)],
                          capture_output=True, text=True, timeout=60, env=child_env(tmp_path))
    assert proc.returncode == 2, proc.stderr
    assert "cannot replay" in proc.stderr and "not a sonar recording" in proc.stderr


def test_whole_scenario_from_83b_datagrams(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "sim", "paper-static", "--out", str(out),
                           "--sonar-83b", "--quiet"], capture_output=True, text=True, timeout=400,
                          env=child_env(out))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r = json.loads((out / "result.json").read_text())
    # the head publishes nothing itself: the obstacle is seen only through the datagrams
    head = (out / "config" / "sonar-head.toml").read_text()
    assert "publish = false" in head and "emit_83b" in head
    assert "receiving 83B" in (out / "logs" / "sonar.log").read_text()
    assert r["reached_goal"] and not r["collided"] and r["min_inoffensive_distance_m"] > 1.5, r
    assert {"sonar", "sonar-head"} <= set(r["rejected_messages"])  # two sonar processes, each its own status
    assert r["rejected_messages"]["sonar"] == 0


@pytest.mark.parametrize("fmt", ["83b", "msgpack"])
def test_record_then_replay_at_the_original_pace(cluster, tmp_path, fmt):
    path = tmp_path / f"pings.{fmt}"
    rec = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", "record", "--out", str(path), "--format", fmt,
                            "--vehicle", VEHICLE, "--connect", cluster.endpoint],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env(tmp_path))
    images = {}
    try:
        with cluster.session() as s:
            pub = s.declare_publisher(K.key(VEHICLE, "sensors/sonar/ping"))
            deadline = time.monotonic() + 30
            while not pub.matching_status.matching:  # until the recorder has subscribed
                assert rec.poll() is None and time.monotonic() < deadline, rec.communicate()
                time.sleep(0.05)
            for i in range(4):
                image = render_ping(SONAR, np.zeros(2), 0.0, [(0.0, 8.0 + i, 0.5)], np.random.default_rng(i))
                images[i] = image
                pub.put(encode(m.SonarPing(stamp_s=100.0 + i, ping_number=i, intensities=image,
                                           beam_angles_rad=SONAR.beam_angles_rad,
                                           range_resolution_m=SONAR.range_resolution_m, sound_speed_m_s=1500.0)))
                time.sleep(0.4)
            time.sleep(0.5)
    finally:
        rec.send_signal(signal.SIGTERM)
        out, err = rec.communicate(timeout=10)
    assert rec.returncode == 0, err
    assert "recorded 4 pings" in out
    if fmt == "83b":
        assert [r.ping_number for r in deltat.read_file(path)] == [0, 1, 2, 3]

    with cluster.session() as s:
        pings = Listener(s, "sensors/sonar/ping")
        t0 = time.time()
        proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "replay", str(path), "--vehicle", VEHICLE,
                               "--connect", cluster.endpoint], capture_output=True, text=True, timeout=60,
                              env=child_env(tmp_path))
        assert proc.returncode == 0, proc.stderr
        assert "replayed 4 pings" in proc.stdout
        pings.wait_for(lambda p: p.ping_number == 3)
        got = {p.ping_number: (t, p) for t, p in pings.all()}
    assert sorted(got) == [0, 1, 2, 3]
    for i, (_, p) in got.items():
        assert np.array_equal(p.intensities, images[i]) and p.stamp_s >= t0  # restamped as replayed
    assert got[3][0] - got[0][0] == pytest.approx(1.2, abs=0.25)  # recorded 0.4 s apart


def test_replay_refuses_a_file_that_is_not_pings(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    proc = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "replay", str(path),
                           "--connect", f"tcp/127.0.0.1:{free_port()}"], capture_output=True, text=True,
                          timeout=60, env=child_env(tmp_path))
    assert proc.returncode == 2, proc.stderr
    assert "not a sonar recording sonarnav reads" in proc.stderr and "nor a sonarnav recording" in proc.stderr
