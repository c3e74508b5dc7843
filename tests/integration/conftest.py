"""Multi-process fixtures: a real Zenoh router and real service processes on loopback,
each stopped (SIGTERM, then SIGKILL) and checked gone at the end of its test."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from sonarnav.schemas import decode, encode
from sonarnav.schemas import keys as K
from sonarnav.services.shell import runtime
from sonarnav.services.shell.config import from_dict, to_dict, to_toml
from sonarnav.services.shell.registry import service_class

pytestmark = pytest.mark.integration
VEHICLE = "itest"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_listening(port: int, timeout: float = 20.0) -> None:
    """Until something accepts connections on 127.0.0.1:port (a router that has started)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.2).close()
            return
        except OSError:
            time.sleep(0.05)
    raise RuntimeError(f"nothing listens on 127.0.0.1:{port} after {timeout:.0f} s")


def unclean_stops(out: Path, result: dict) -> str:
    """'' when every process of a `sonarnav sim` run stopped on SIGTERM with exit code 0;
    otherwise, for each one that did not, how it ended and the end of its log (where a
    process held up after SIGTERM wrote its threads' stacks)."""
    lines = []
    for name, s in result["shutdown"].items():
        if not (s["clean"] and s["exit_code"] == 0):
            log = out / "logs" / f"{name}.log"
            tail = log.read_text(errors="replace").splitlines()[-60:] if log.exists() else ["(no log)"]
            lines += [f"{name}: {s}", *tail]
    return "\n".join(lines)


def child_env(tmp: Path) -> dict:
    return dict(os.environ, PYTHONUNBUFFERED="1", XDG_CONFIG_HOME=str(tmp / "xdg"))


class Cluster:
    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.procs: dict[str, subprocess.Popen] = {}

    def spawn(self, name: str, args: list[str]) -> subprocess.Popen:
        running = self.procs.get(name)
        if running is not None and running.poll() is None:  # it would be orphaned: stop_all stops the latest
            raise RuntimeError(f"{name} is already running (pid {running.pid})")
        log = open(self.tmp / f"{name}.log", "wb")
        p = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", *args], stdout=log, stderr=subprocess.STDOUT,
                             stdin=subprocess.DEVNULL, env=child_env(self.tmp))
        self.procs[name] = p
        return p

    def start_router(self) -> None:
        self.spawn("router", ["router", "--listen", self.endpoint])
        wait_listening(int(self.endpoint.rsplit(":", 1)[1]))

    def start_service(self, name: str, params: dict | None = None, clock: str = "wall") -> subprocess.Popen:
        cls = runtime.config_class(service_class(name))
        data = to_dict(cls())
        data["zenoh"]["connect"] = [self.endpoint]
        data["runtime"].update(vehicle=VEHICLE, clock=clock, status_period_s=0.2)
        for k, v in (params or {}).items():
            data["params"][k] = v
        from_dict(cls, data)  # fail here, not in the child, on a bad test config
        path = self.tmp / f"{name}.toml"
        path.write_text(to_toml(data))
        return self.spawn(name, ["service", name, "--config", str(path)])

    @contextmanager
    def session(self):
        import zenoh

        with zenoh.open(runtime.zenoh_config(runtime.ZenohConfig(connect=(self.endpoint,)))) as s:
            yield s

    def log(self, name: str) -> str:
        return (self.tmp / f"{name}.log").read_text(errors="replace")

    def stop_all(self) -> dict[str, float]:
        took = {}
        for name, p in self.procs.items():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        for name, p in self.procs.items():
            try:
                p.wait(timeout=max(0.1, 2.0 - (time.monotonic() - t0)))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
            took[name] = time.monotonic() - t0
        return took


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path)
    c.start_router()
    yield c
    c.stop_all()
    assert all(p.poll() is not None for p in c.procs.values()), "a process outlived its test"


class Listener:
    """Collects decoded messages of some keys in the test process."""

    def __init__(self, session, suffix: str):
        self.msgs: list[tuple[float, object]] = []
        self.lock = threading.Lock()
        cls = K.TOPICS[suffix].message if suffix in K.TOPICS else None
        key = K.key(VEHICLE, suffix) if cls else f"{K.PREFIX}/{VEHICLE}/{suffix}"
        from sonarnav.schemas import messages as m

        cls = cls or m.Status

        def cb(sample):
            msg = decode(cls, sample.payload.to_bytes())
            with self.lock:
                self.msgs.append((time.monotonic(), msg))

        self.sub = session.declare_subscriber(key, cb)

    def all(self):
        with self.lock:
            return list(self.msgs)

    def wait_for(self, pred, timeout=10.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for t, msg in self.all():
                if pred(msg):
                    return t, msg
            time.sleep(0.02)
        raise AssertionError("timed out waiting for a message")


def wait_alive(session, names: set[str], timeout=60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        replies = session.liveliness().get(f"{K.PREFIX}/{VEHICLE}/{K.ALIVE}/*", timeout=1.0)
        up = {str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok is not None}
        if names <= up:
            return
        time.sleep(0.1)
    raise AssertionError(f"not alive: {names - up}")


def put(session, suffix: str, msg) -> None:
    session.put(K.key(VEHICLE, suffix), encode(msg))


def status_of(session, name: str, timeout: float = 5.0):
    """The latest status heartbeat of a service (statuses come every status_period_s)."""
    from sonarnav.schemas import messages as m

    got = []
    sub = session.declare_subscriber(K.status_key(VEHICLE, name),
                                     lambda s: got.append(decode(m.Status, s.payload.to_bytes())))
    deadline = time.monotonic() + timeout
    while not got and time.monotonic() < deadline:
        time.sleep(0.05)
    sub.undeclare()
    if not got:
        raise AssertionError(f"no status from {name} within {timeout:.0f} s")
    return got[-1]


def wait_status(session, name: str, pred, timeout: float = 20.0):
    """Until a status of `name` satisfies pred; returns it."""
    deadline = time.monotonic() + timeout
    st = None
    while time.monotonic() < deadline:
        st = status_of(session, name)
        if pred(st):
            return st
        time.sleep(0.1)
    raise AssertionError(f"{name}'s status never satisfied the condition; last: {st.detail if st else None}")
