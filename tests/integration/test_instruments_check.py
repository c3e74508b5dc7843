"""`sonarnav instruments check DIR` on the dock: a healthy set-up (simulated instruments in
their own process, 83B datagrams on the sonar's port) is reported ready with what arrives;
a broken one says what is missing, and the exit status tells them apart."""

import datetime as dt
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import child_env
from helpers import udp_port
from sonarnav.services.plant.instruments import ais_sentences
from sonarnav.services.sonar import deltat
from sonarnav.services.sonar.core import SonarParams, render_ping
from sonarnav.tools.field.deploy import deploy_dir

pytestmark = pytest.mark.integration



def dock(tmp_path) -> tuple[Path, dict]:
    """deploy/boat with its devices at places this test can simulate."""
    d = tmp_path / "boat"
    shutil.copytree(deploy_dir() / "boat", d)
    where = {"gps": str(tmp_path / "gps"), "maestro": str(tmp_path / "maestro"), "heading": udp_port(),
             "sonar": udp_port(), "ais": udp_port()}
    for name, old, new in (("gps", "/dev/sonarnav-gps", where["gps"]),
                           ("actuator", '"/dev/sonarnav-maestro"', f'"{where["maestro"]}"'),
                           ("heading", "0.0.0.0:10111", f"127.0.0.1:{where['heading']}"),
                           ("sonar", "0.0.0.0:4040", f"127.0.0.1:{where['sonar']}"),
                           ("ais", "0.0.0.0:10110", f"127.0.0.1:{where['ais']}")):
        f = d / "config" / f"{name}.toml"
        assert old in f.read_text()
        f.write_text(f.read_text().replace(old, new))
    return d, where


def check(d, tmp_path, *extra, stdin=""):
    return subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "instruments", "check", str(d),
                           "--duration", "2", *extra], capture_output=True, text=True, timeout=60,
                          input=stdin, env=child_env(tmp_path))


def test_a_healthy_boat_is_ready_and_the_bump_test_drives_each_thruster(tmp_path):
    d, where = dock(tmp_path)
    sim = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", "instruments", "simulate",
                            "--gps", f"nmea-serial:{where['gps']}", "--heading", f"nmea-udp:127.0.0.1:{where['heading']}",
                            "--maestro", where["maestro"], "--duration", "60"],
                           stdout=open(tmp_path / "sim.log", "w"), stderr=subprocess.STDOUT, env=child_env(tmp_path))
    stop = threading.Event()

    def head():  # a DeltaT sending 83B at 10 Hz, and an AIS receiver hearing one vessel
        sp = SonarParams()
        image = render_ping(sp, np.zeros(2), 0.0, [(0.0, 10.0, 0.5)], np.random.default_rng(1))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            n = 0
            while not stop.is_set():
                tx.sendto(deltat.encode(n, dt.datetime(2026, 12, 14), image, sp.beam_angles_rad,
                                        sp.range_resolution_m, sp.max_range_m, 1500.0, sp.frequency_hz),
                          ("127.0.0.1", where["sonar"]))
                if n % 5 == 0:
                    tx.sendto(ais_sentences(227000123, 43.2962, 5.3648, 1.5, 200.0, 8.0, 3.0),
                              ("127.0.0.1", where["ais"]))
                n += 1
                time.sleep(0.1)

    t = threading.Thread(target=head, daemon=True)
    t.start()
    try:
        deadline = time.monotonic() + 20
        while not Path(where["maestro"]).exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        out = check(d, tmp_path, "--thrusters", stdin="y\ny\n")
    finally:
        stop.set()
        sim.terminate()
        sim.wait(timeout=5)
    assert out.returncode == 0, out.stdout + out.stderr
    text = out.stdout
    assert text.rstrip().endswith("READY") and "NOT READY" not in text
    assert "quality 1  HDOP 0.9  satellites 10" in text and "refused and errors: none" in text
    assert "last heading:" in text and "pings: " in text and "120 beams x 500 samples" in text
    assert "bump test left: bumped" in text and "bump test right: bumped" in text
    assert "from 1 vessel(s)" in text and "last: MMSI 227000123" in text
    received = (tmp_path / "sim.log").read_text()
    # each bump: 148 on one side for a second, neutral after; neutral first of all
    assert "received 128 128" in received and "received 148 128" in received and "received 128 148" in received
    assert received.rstrip().splitlines()[-2].startswith("received 128 128")


def test_a_broken_boat_says_what_is_missing(tmp_path):
    d, where = dock(tmp_path)
    sim = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", "instruments", "simulate",
                            "--gps", f"nmea-serial:{where['gps']}", "--fault", "gps-no-fix@0", "--duration", "60"],
                           stdout=open(tmp_path / "sim.log", "w"), stderr=subprocess.STDOUT, env=child_env(tmp_path))
    try:
        deadline = time.monotonic() + 20
        while not Path(where["gps"]).exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        stop = threading.Event()

        def not_ais():  # a receiver sending something else, all along (the check opens it in turn)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
                while not stop.wait(0.1):
                    tx.sendto(b"$GPGGA,not,ais\r\n" * 4, ("127.0.0.1", where["ais"]))

        threading.Thread(target=not_ais, daemon=True).start()
        try:
            out = check(d, tmp_path)
        finally:
            stop.set()
    finally:
        sim.terminate()
        sim.wait(timeout=5)
    assert out.returncode == 1, out.stdout + out.stderr
    text = out.stdout
    assert text.rstrip().endswith("NOT READY")
    assert "refused no_fix" in text and "MISSING: a usable fix" in text  # the receiver is there, without a fix
    assert f"MISSING: the Maestro: cannot open serial {where['maestro']}" in text  # not plugged in
    assert "MISSING: headings" in text and "MISSING: 83B datagrams" in text
    assert "MISSING: AIS sentences" in text


def test_a_broken_configuration_exits_2(tmp_path):
    d, _ = dock(tmp_path)
    (d / "deployment.toml").write_text("host = 'boat'\nservise = []\n")
    out = check(d, tmp_path)
    assert out.returncode == 2 and "unknown key 'servise'" in out.stderr


def test_an_ardupilot_boat_is_checked_through_its_flight_controller(tmp_path):
    """deploy/boat-mavlink: the flight controller is the thrusters, the GPS and the heading."""
    port = udp_port()
    root = tmp_path / "deploy"
    shutil.copytree(deploy_dir() / "boat", root / "boat")
    shutil.copytree(deploy_dir() / "boat-mavlink", root / "boat-mavlink")
    f = root / "boat-mavlink" / "config" / "actuator.toml"
    f.write_text(f.read_text().replace("udpin:0.0.0.0:14550", f"udpin:127.0.0.1:{port}"))
    for name, old in (("sonar", "0.0.0.0:4040"), ("ais", "0.0.0.0:10110")):  # the base's, on loopback
        f = root / "boat" / "config" / f"{name}.toml"
        f.write_text(f.read_text().replace(old, f"127.0.0.1:{udp_port()}"))
    sim = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", "instruments", "simulate",
                            "--autopilot", f"127.0.0.1:{port}", "--disarmed", "--duration", "60"],
                           stdout=open(tmp_path / "sim.log", "w"), stderr=subprocess.STDOUT, env=child_env(tmp_path))
    try:
        out = check(root / "boat-mavlink", tmp_path, "--thrusters")
    finally:
        sim.terminate()
        sim.wait(timeout=5)
    text = out.stdout
    assert "ArduPilot flight controller (MAVLink udpin:127.0.0.1:" in text
    assert "armed no; mode GUIDED; GPS fix type 3" in text
    assert "sensors/gps/fix" in text and "sensors/ahrs/heading" in text
    assert "bump test: not possible while the flight controller is disarmed" in text  # never armed by sonarnav
    # the flight controller is there and talking: ready as an instrument; the sonar's port has nothing
    assert "actuator  ArduPilot flight controller" in text and "MISSING: 83B datagrams" in text
    assert out.returncode == 1
