"""The systemd notify protocol, against a datagram socket standing in for systemd."""

import os
import socket
import subprocess
import sys
import time

import pytest

from sonarnav.services.shell.sdnotify import Notifier


@pytest.fixture
def fake_systemd(tmp_path):
    path = str(tmp_path / "notify")
    s = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    s.bind(path)
    s.settimeout(10)
    yield path, s
    s.close()


def test_notifier_sends_ready_watchdog_stopping(fake_systemd):
    path, s = fake_systemd
    n = Notifier({"NOTIFY_SOCKET": path, "WATCHDOG_USEC": "2000000"})
    assert n.enabled and n.watchdog_period_s == pytest.approx(1.0)
    n.ready("up")
    n.watchdog()
    n.stopping()
    assert [s.recv(100) for _ in range(3)] == [b"READY=1\nSTATUS=up", b"WATCHDOG=1", b"STOPPING=1"]


def test_without_systemd_nothing_happens():
    n = Notifier({})
    assert not n.enabled and n.watchdog_period_s is None
    n.ready()  # no error


def test_a_service_process_speaks_the_protocol(fake_systemd, tmp_path):
    """A real service process under a fake systemd: READY=1, then WATCHDOG=1 at half of
    WATCHDOG_USEC from its main loop, STOPPING=1 on SIGTERM."""
    path, s = fake_systemd
    port = socket.socket()
    port.bind(("127.0.0.1", 0))
    endpoint = f"tcp/127.0.0.1:{port.getsockname()[1]}"
    port.close()
    env = dict(os.environ, NOTIFY_SOCKET=path, WATCHDOG_USEC="400000")
    router = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", "router", "--listen", endpoint], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    cfg = tmp_path / "actuator.toml"
    cfg.write_text(f'[zenoh]\nconnect = ["{endpoint}"]\n')
    try:
        assert s.recv(100).startswith(b"READY=1")  # the router's
        svc = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", "service", "actuator", "--config",
                                str(cfg)], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        got = []
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not (b"READY=1\nSTATUS=actuator running" in got and
                                                   got.count(b"WATCHDOG=1") >= 6):
            got.append(s.recv(100))
        assert b"READY=1\nSTATUS=actuator running" in got
        assert got.count(b"WATCHDOG=1") >= 6
        svc.terminate()
        svc.wait(timeout=5)
        msgs = []
        deadline = time.monotonic() + 5  # the router goes on pinging: read until the service's goodbye
        while time.monotonic() < deadline and b"STOPPING=1" not in msgs:
            msgs.append(s.recv(100))
        assert b"STOPPING=1" in msgs
    finally:
        router.terminate()
        router.wait(timeout=5)
