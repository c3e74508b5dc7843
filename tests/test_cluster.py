"""Studies on Dask distributed: the same rows on a cluster as on one core, a worker lost
mid-study, a study stopped and resumed, the errors a run raises, the collision rate's bound."""

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sonarnav.tools.studies import engine, rate
from sonarnav.tools.studies.stream import Stream, StudyMismatch

STUDY = ["study", "montecarlo", "--runs", "6", "--classes", "scattered,head_on"]


def study(*args, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", *STUDY, *args], capture_output=True,
                          text=True, timeout=600, **kw)


def until_rows(out: Path, n: int, proc: subprocess.Popen, timeout_s: float = 300.0) -> None:
    """Until the study at `out` has kept `n` runs on disk."""
    done = out / "done.jsonl"
    deadline = time.monotonic() + timeout_s
    while not (done.exists() and len(done.read_text().splitlines()) >= n):
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else proc.returncode
        assert time.monotonic() < deadline, f"no {n} rows in {timeout_s} s"
        time.sleep(0.1)


@pytest.fixture(scope="module")
def one_core(tmp_path_factory):
    """The reference: the study on one local worker."""
    out = tmp_path_factory.mktemp("one-core")
    r = study("--workers", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


DASK_CONFIG = Path(__file__).resolve().parents[1] / "deploy" / "dask"


class Cluster:
    """A Dask scheduler and workers on loopback, started with the engine's own CLI and the
    settings docs/studies.md gives them (DASK_CONFIG=deploy/dask)."""

    def __init__(self, where: Path, workers: int):
        self.file = where / "scheduler.json"
        self.workers: list[subprocess.Popen] = []
        dask = [sys.executable, "-m", "dask"]
        env = {**os.environ, "DASK_CONFIG": str(DASK_CONFIG)}
        self.scheduler = subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                           "--no-dashboard", "--scheduler-file", str(self.file)], env=env,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            deadline = time.monotonic() + 60
            while not self.file.exists():
                assert time.monotonic() < deadline and self.scheduler.poll() is None, "the scheduler did not start"
                time.sleep(0.1)
            self.address = json.loads(self.file.read_text())["address"]
            self.workers = [subprocess.Popen([*dask, "worker", "--scheduler-file", str(self.file), "--nworkers", "1",
                                              "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard"],
                                             env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                             start_new_session=True) for _ in range(workers)]
            from dask.distributed import Client

            with Client(self.address, timeout="30s") as c:
                c.wait_for_workers(workers, timeout=120)
        except BaseException:
            self.stop()  # what started, stopped: a failed start leaves nothing running
            raise

    def kill(self, proc: subprocess.Popen, sig=signal.SIGKILL) -> None:
        """`proc` and what it started (a worker's nanny and its worker process)."""
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            pass

    def stop(self) -> None:
        for p in [*self.workers, self.scheduler]:
            self.kill(p, signal.SIGTERM)
        for p in [*self.workers, self.scheduler]:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill(p)
                p.wait(timeout=5)


@pytest.fixture
def cluster(tmp_path):
    c = Cluster(tmp_path, workers=2)
    yield c
    c.stop()


def runs_in(done: Path) -> list[int]:
    return sorted(json.loads(line)["run"] for line in done.read_text().splitlines())


def test_a_study_on_a_cluster_that_loses_a_worker_gives_the_rows_of_one_core(one_core, cluster, tmp_path):
    out = tmp_path / "on-cluster"
    proc = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", *STUDY, "--cluster", cluster.address,
                             "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        until_rows(out, 1, proc)
        cluster.kill(cluster.workers[0])  # SIGKILL, mid-study: its run goes to the other worker
        _, err = proc.communicate(timeout=600)
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 0, err
    assert "on 2 workers of the cluster at tcp://127.0.0.1:" in err
    assert runs_in(out / "done.jsonl") == [0, 1, 2, 3, 4, 5]  # every run once, none lost, none twice
    for name in ("runs.csv", "runs.json", "summary.json"):
        assert (out / name).read_bytes() == (one_core / name).read_bytes(), name


def test_a_stopped_study_keeps_what_finished_and_resumes_to_the_same_rows(one_core, tmp_path):
    out = tmp_path / "stopped"
    proc = subprocess.Popen([sys.executable, "-m", "sonarnav.tools.cli", *STUDY, "--workers", "2", "--out", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        until_rows(out, 1, proc)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
        stopped_in = time.monotonic() - t0
    finally:
        proc.kill()
        proc.wait()
    assert proc.returncode == 130 and stopped_in < 2.0, stopped_in
    kept = runs_in(out / "done.jsonl")
    assert 1 <= len(kept) < 6 and not (out / "runs.csv").exists()

    again = study("--out", str(out))  # no --resume: OUT's study is not overwritten
    assert again.returncode == 2 and "already holds a study" in again.stderr and "--resume" in again.stderr
    other = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "study", "montecarlo", "--runs", "6",
                            "--seed", "2", "--classes", "scattered,head_on", "--out", str(out), "--resume"],
                           capture_output=True, text=True, timeout=120)
    assert other.returncode == 2 and "holds another study" in other.stderr and "seed 1" in other.stderr

    resumed = study("--out", str(out), "--resume", "--workers", "2")
    assert resumed.returncode == 0, resumed.stderr
    assert f"{6 - len(kept)} runs (of 6; {len(kept)} held already)" in resumed.stderr
    assert runs_in(out / "done.jsonl") == [0, 1, 2, 3, 4, 5]
    for name in ("runs.csv", "runs.json", "summary.json"):
        assert (out / name).read_bytes() == (one_core / name).read_bytes(), name


def test_no_scheduler_at_the_address_is_a_clear_error(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    r = study("--cluster", f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and f"no Dask scheduler answers at tcp://127.0.0.1:{port}" in r.stderr
    assert "dask scheduler" in r.stderr and "Traceback" not in r.stderr
    both = study("--cluster", f"tcp://127.0.0.1:{port}", "--workers", "2", "--out", str(tmp_path / "o"))
    assert both.returncode == 2 and "--workers is for this machine" in both.stderr
    clutter = subprocess.run([sys.executable, "-m", "sonarnav.tools.cli", "study", "clutter", "--cluster",
                              f"tcp://127.0.0.1:{port}", "--out", str(tmp_path / "c")],
                             capture_output=True, text=True, timeout=120)
    assert clutter.returncode == 2 and "--cluster is for the other studies" in clutter.stderr


def test_a_run_that_raises_is_reported_and_the_others_end():
    with engine.client(None, workers=1) as c:
        done = {}
        for d in engine.each_done(c, math.sqrt, [4.0, -1.0, 9.0, *range(30)], ["a", "b", "c", *map(str, range(30))]):
            done[d.name] = d
            assert len(c.futures) <= 2  # two a worker on the scheduler at a time, not the study's every run
    assert len(done) == 33
    assert done["a"].value == 2.0 and done["c"].value == 3.0 and done["a"].error is None
    assert done["a"].wall_s >= 0.0
    assert done["b"].value is None and done["b"].error.startswith("ValueError: math domain error")


def test_the_stream_keeps_rows_drops_a_cut_line_and_refuses_another_study(tmp_path):
    ident = {"study": "montecarlo", "seed": 1}
    s = Stream(tmp_path, ident, resume=False)
    s.ended(0, {"run": 0, "ok": True}, 3.2, None, "scenarios/a.toml")
    s.ended(1, None, None, "RuntimeError: boom", "scenarios/b.toml")
    s.close()
    with open(tmp_path / "done.jsonl", "a") as f:
        f.write('{"run": 2, "row": {"ru')  # a kill, mid-line
    back = Stream(tmp_path, ident, resume=True)
    assert back.rows == {0: {"run": 0, "ok": True}} and back.wall_s == {0: 3.2}
    assert back.errors == {1: {"error": "RuntimeError: boom", "scenario": "scenarios/b.toml"}}
    back.ended(1, {"run": 1, "ok": True}, 2.0, None, "scenarios/b.toml")  # run again, and ended this time
    assert 1 in back.rows and not back.errors
    back.close()
    with pytest.raises(StudyMismatch, match="already holds a study"):
        Stream(tmp_path, ident, resume=False)
    with pytest.raises(StudyMismatch, match="holds another study"):
        Stream(tmp_path, {**ident, "seed": 2}, resume=True)


@pytest.mark.parametrize("k, n, bound", [
    (0, 500, 0.005974),  # the rule of three: about 3/n
    (0, 3000, 0.000998),
    (0, 30000, 0.0000999),
    (1, 100, 0.04656),  # Clopper-Pearson, one-sided 95 %
    (2, 10, 0.5069),
    (10, 10, 1.0),
])
def test_the_collision_rate_bound(k, n, bound):
    assert rate.upper_bound(k, n) == pytest.approx(bound, rel=1e-3)


def test_the_bound_refuses_impossible_counts():
    with pytest.raises(ValueError):
        rate.upper_bound(3, 2)


def test_a_cluster_s_own_settings_are_the_local_cluster_s():
    """deploy/dask/sonarnav.yaml (DASK_CONFIG for a cluster's scheduler and workers) says what
    the engine sets on the local cluster it starts."""
    import dask
    import yaml

    text = (DASK_CONFIG / "sonarnav.yaml").read_text()

    def flat(d, prefix=""):
        return {k2: v2 for k, v in d.items()
                for k2, v2 in (flat(v, f"{prefix}{k}.").items() if isinstance(v, dict) else [(f"{prefix}{k}", v)])}

    assert flat(yaml.safe_load(text)) == engine.CONFIG
    import distributed  # noqa: F401  (its defaults join dask's configuration)

    unknown = [key for key in engine.CONFIG if dask.config.get(key, default="unknown") == "unknown"]
    assert not unknown  # each is a setting Dask has, under its own name: a misspelt one does nothing
