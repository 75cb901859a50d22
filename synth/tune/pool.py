"""Where a batch of trials runs: in this process, on the campaign engine's local pool, or on Dask.

One pool serves the whole search (starting worker processes per batch would cost more than a
trial). The local pool is the campaign's: spawned processes that die with this one
(:func:`synth.campaign.execute.die_with_parent`) and are terminated at once on an interrupt
(:func:`synth.campaign.execute.stop_pool`). On Dask a batch goes through the campaign's
:func:`synth.campaign.execute.run_dask`. Each batch's results come back in the order of its jobs,
whatever order they finished in, so the search sees the same sequence wherever it ran.
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from collections.abc import Callable, Sequence
from contextlib import closing
from typing import Any

from synth.campaign.execute import check_workers, die_with_parent, run_dask, stop_pool
from synth.tune.task import Job, RunResult, TrialPayload, run_job

Task = tuple[TrialPayload, Job]


class Runner:
    """Runs batches of jobs; use as a context manager (the pool is stopped on leaving)."""

    def __init__(self, workers: int | None = None, scheduler: Any = None) -> None:
        self.scheduler = scheduler
        self.workers = 1 if scheduler is not None else check_workers(workers)
        self._pool: cf.ProcessPoolExecutor | None = None
        self._clean = False

    def __enter__(self) -> Runner:
        if self.scheduler is None and self.workers > 1:
            ctx = multiprocessing.get_context("spawn")
            self._pool = cf.ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx,
                                                initializer=die_with_parent, initargs=(os.getpid(),))
        return self

    def __exit__(self, kind, exc, tb) -> None:
        if self._pool is not None:
            if kind is None:
                self._pool.shutdown(wait=True)
            else:
                stop_pool(self._pool)           # an interrupt: drop the queued runs, end the workers now

    def run(self, tasks: Sequence[Task], done: Callable[[RunResult], None] | None = None) -> list[RunResult]:
        """Every task's result, in the order of ``tasks``; ``done`` is called as each finishes."""
        results: dict[tuple[int, int], RunResult] = {}

        def got(r: RunResult) -> None:
            results[(r.trial, r.index)] = r
            if done is not None:
                done(r)
        if self.scheduler is not None:
            # run_dask is typed for the campaign's rows; it keys and runs any payload with .point and a job.
            rows: Any = run_dask(list(tasks), 0.0, self.scheduler, run_job)     # type: ignore[arg-type]
            with closing(rows):
                for r in rows:
                    if r is not None:
                        got(r)
        elif self._pool is None:
            for payload, job in tasks:
                got(run_job(payload, job))
        else:
            futs = [self._pool.submit(run_job, payload, job) for payload, job in tasks]
            for fut in cf.as_completed(futs):
                got(fut.result())
        return [results.get((job.point, job.index)) or _lost(job) for _, job in tasks]


def _lost(job: Job) -> RunResult:
    """A run whose worker died past the retries: a failure, so that the trial is not taken as held."""
    return RunResult(trial=job.point, index=job.index, label=job.case, held=False,
                     failure="its worker died (no result)", worst_ratio=float("inf"), simulated_fraction=0.0,
                     peak_command=float("nan"), metrics=())
