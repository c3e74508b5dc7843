"""Where a study's runs run: on Dask distributed, the field's engine for many independent
tasks. With no address, a local cluster of one worker process per core (what a study did on
one machine before); with `--cluster ADDRESS`, the workers of a running scheduler, on any
number of machines (`dask scheduler`, `dask worker ADDRESS --nthreads 1`).

Dask already does what a long study needs: a task whose worker is lost (killed, machine gone)
is run again on another and its future resolves once; cancelling the futures drops what has
not started. Here, only the study's view of it: each run done, timed on its worker, or the
error it raised."""

from __future__ import annotations

import asyncio
import contextlib
import functools
import itertools
import logging
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator


# Dask's settings for a study's workers and scheduler (deploy/dask/sonarnav.yaml holds the
# same, for a cluster's own: DASK_CONFIG=deploy/dask). A run is seconds to minutes of Python
# and numpy on one thread, and what a worker does beside it slows it:
# - the nanny's MALLOC_TRIM_THRESHOLD_, once set, also fixes glibc's mmap threshold, so that
#   every large numpy array is mapped and unmapped afresh: it is left unset (None);
# - the event loop's tick and system monitor (every 20 and 500 ms) and the sampling profiler
#   (every 10 ms) take the interpreter's lock from the run;
# - a worker holding a second task queued behind its run idles its neighbours at a study's
#   end: with a saturation of 1 it takes the next run only when free.
CONFIG = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
}


class NoCluster(RuntimeError):
    """The scheduler at the address given cannot be reached."""


@dataclass(frozen=True)
class Done:
    """One run's end: its value and the seconds it took on its worker, or the error it
    raised (`KilledWorker` when its workers kept dying under it; then both are None)."""

    name: str
    value: Any
    error: str | None
    wall_s: float | None


@contextlib.contextmanager
def client(address: str | None = None, workers: int = 1) -> Iterator[Any]:
    """A Dask client: of the scheduler at `address`, or of a local cluster of `workers`
    processes, one thread each (a run is CPU-bound Python: threads would only contend)."""
    import dask
    from dask.distributed import Client, LocalCluster

    if address:  # its scheduler and workers have their own settings (CONFIG, in their DASK_CONFIG)
        try:
            c = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise NoCluster(f"no Dask scheduler answers at {address} ({exc}); start one with "
                            "`dask scheduler` and its workers with `dask worker ADDRESS --nthreads 1`") from None
        with c:
            yield c
        return
    # on loopback only, its HTTP endpoints on a free port (two studies at once must not clash)
    with dask.config.set(CONFIG), LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                               host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                               silence_logs=logging.ERROR) as cluster:
        try:
            with Client(cluster) as c:
                yield c
        except BaseException:
            # stopped (Ctrl-C, SIGTERM): a worker's run cannot be interrupted, and the cluster's
            # own close would wait 4 s for it before killing its process; kill them now
            cluster.sync(_kill_workers, cluster)
            raise


async def _kill_workers(cluster) -> None:
    await asyncio.gather(*(w.kill(timeout=0.25) for w in cluster.workers.values()))


def worker_count(c) -> int:
    """The threads the cluster's workers offer now: the runs it takes at once."""
    return sum(c.nthreads().values())


def _timed(fn: Callable, item: Any) -> tuple[Any, float]:
    t0 = time.monotonic()
    value = fn(item)
    return value, time.monotonic() - t0


def each_done(c, fn: Callable, items: Iterable[Any], names: Iterable[str], ahead: int = 2) -> Iterator[Done]:
    """`fn(item)` for every item on the cluster, each `Done` as it ends (in no set order).
    `names`: one per item, unique within the cluster (the scheduler knows a task by it).

    The runs go to the scheduler `ahead` per worker at a time (as the workers are now; it
    places them), not all at once: a worker never waits for its next run, and a study of
    30,000 runs is not 30,000 tasks for the scheduler to keep, nor to cancel. When the
    caller stops early (Ctrl-C, SIGTERM as Ctrl-C), the runs sent and not ended are
    cancelled, and the rest never sent."""
    from dask.distributed import as_completed

    work = zip(names, items)
    timed = functools.partial(_timed, fn)
    running = as_completed()
    sent: set = set()

    def top_up() -> None:
        for name, item in itertools.islice(work, max(0, max(2, ahead * worker_count(c)) - len(sent))):
            f = c.submit(timed, item, key=name)
            sent.add(f)
            running.add(f)

    top_up()
    try:
        for f in running:
            sent.discard(f)
            if f.status == "error":
                exc = f.exception()
                tb = "".join(traceback.format_exception(type(exc), exc, f.traceback())[-6:])
                done = Done(f.key, None, f"{type(exc).__name__}: {exc}\n{tb}".strip(), None)
            else:
                value, wall = f.result()
                done = Done(f.key, value, None, wall)
            f.release()
            top_up()
            yield done
    finally:
        c.cancel(list(sent))
