"""Where a campaign's samples run: a local process pool, or a Dask distributed cluster.

One task per sample, each row yielded as it finishes. On Dask a task whose worker dies is
resubmitted up to :data:`RETRIES` times; a sample that still has no result yields None (it is
left out of the store and ``--resume`` runs it again), never an outcome it did not have.
"""

from __future__ import annotations

import concurrent.futures as cf
import itertools
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Callable, Generator, Iterable
from typing import Any

from tqdm import tqdm

from synth.campaign.draws import Draw
from synth.campaign.store import SampleRow
from synth.campaign.task import DesignPayload
from synth.errors import SpecError, SynthError

RETRIES = 3            # Dask resubmits a sample whose worker died this many times
IN_FLIGHT = 2          # samples submitted per local worker ahead of the results
WORKER_MB = 170                 # measured: VmRSS of a pool worker running a paper.yaml sample


def die_with_parent(parent: int) -> None:
    """Pool-worker initializer: on Linux the kernel kills this worker when its parent dies.

    Without it a SIGKILLed campaign leaves its workers running their queued samples for nobody.
    """
    if sys.platform.startswith("linux"):
        import ctypes
        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:          # the parent died before the request was made
        os._exit(1)
    # tqdm would make a multiprocessing lock here, a named semaphore registered with the parent's
    # resource tracker: a worker terminated by an interrupt could not release it, and the tracker
    # then reported it as leaked. A worker draws no progress bar: a thread lock does.
    tqdm.set_lock(threading.RLock())


def stop_pool(pool: cf.ProcessPoolExecutor) -> None:
    """End a pool now: drop its queued samples and terminate its workers (an interrupted campaign
    must not wait for samples nobody will store; a worker writes nothing, so nothing is half-written)."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)
        if proc.is_alive():         # pragma: no cover - SIGTERM is not handled by the workers
            proc.kill()
            proc.join(timeout=5)
    # The workers are gone: the pool's manager thread sees that at once and frees its queues
    # (left to the interpreter's exit, their semaphores were reported as leaked).
    pool.shutdown(wait=True)


def run_local(tasks: Iterable[tuple[DesignPayload, Draw]], horizon: float, workers: int,
              fn: Callable) -> Generator[SampleRow | None, None, None]:
    """Run ``fn`` on every task in ``workers`` spawned processes (in this one for a single worker)."""
    if workers <= 1:
        for payload, draw in tasks:        # in this process: no pool to start
            yield fn(payload, draw, horizon)
        return
    # spawn, not fork: CasADi and the ctypes library must not be shared with a forked child.
    ctx = multiprocessing.get_context("spawn")
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=die_with_parent,
                                  initargs=(os.getpid(),))
    todo = iter(tasks)
    pending: set[cf.Future] = set()
    finished = False
    try:
        # A window of 2 samples per worker is in flight: the draws are made as the pool needs them,
        # and an interrupt has only those to drop.
        for payload, draw in itertools.islice(todo, IN_FLIGHT * workers):
            pending.add(pool.submit(fn, payload, draw, horizon))
        while pending:
            done, pending = cf.wait(pending, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                try:
                    yield fut.result()
                except cf.process.BrokenProcessPool:
                    yield None         # a worker died: the sample is left for --resume
                nxt = next(todo, None)
                if nxt is not None:
                    try:
                        pending.add(pool.submit(fn, nxt[0], nxt[1], horizon))
                    except cf.process.BrokenProcessPool:
                        yield None
                        yield from (None for _ in todo)
        finished = True
    finally:
        if finished:
            pool.shutdown(wait=True)
        else:
            stop_pool(pool)


def cores() -> int:
    """The cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):     # pragma: no cover - not Linux
        return os.cpu_count() or 1


def check_workers(workers: int | None) -> int:
    """``--workers`` as given, or the number of cores; refused past :func:`max_workers`."""
    if workers is None:
        return cores()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise SpecError(f"--workers must be a positive whole number, not {workers!r}", field="--workers")
    top = max_workers()
    if workers > top:
        raise SpecError(f"--workers {workers} is more than the {cores()} cores here can run: each worker is a "
                        f"process of about {WORKER_MB} MB running one sample at a time, so more workers than "
                        f"cores add memory, not speed; give --workers {top} or fewer", field="--workers")
    return workers


def max_workers() -> int:
    """The most local workers a campaign starts: one per core (two on a one-core machine)."""
    return max(2, cores())


def connect(scheduler: str) -> Any:
    """A Dask client of ``scheduler``; the peer is checked first (synth.campaign.scheduler)."""
    from synth.campaign.scheduler import connect as connect_checked
    return connect_checked(scheduler)


def run_dask(tasks: Iterable[tuple[DesignPayload, Draw]], horizon: float, scheduler: Any,
             fn: Callable) -> Generator[SampleRow | None, None, None]:
    """Run ``fn`` on every task on a Dask cluster (``scheduler``: an address or a client)."""
    own = not hasattr(scheduler, "submit")
    client = connect(scheduler) if own else scheduler
    from dask.distributed import as_completed
    try:
        tasks = list(tasks)     # a cluster takes every task at once
        # Each design point's payload goes to the cluster once, not with every task.
        shared = {}
        for payload, _ in tasks:
            if payload.point not in shared:
                shared[payload.point] = client.scatter(payload, broadcast=True)
        futs = [client.submit(fn, shared[payload.point], draw, horizon, key=f"synth-{fn.__name__}-"
                              f"{payload.manifest_sha256[:12]}-{draw.point}-{draw.index}-{draw.seed}",
                              pure=False, retries=RETRIES) for payload, draw in tasks]
        for fut in as_completed(futs):
            try:
                yield fut.result()
            except SynthError:       # a worker that cannot build this design: stop and say why
                raise
            except Exception:        # KilledWorker past the retries: no outcome to store
                yield None
    finally:
        if own:
            client.close()

