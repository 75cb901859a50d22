"""Run a campaign: validate every design point, build each once, run the samples, store each row.

Execution is a local process pool (``workers``, default the number of cores) or a Dask
distributed cluster (``scheduler``): one task per sample, results stored as they finish.
On Dask a task whose worker dies is resubmitted up to :data:`RETRIES` times; a sample that
still has no result is left out of the store (``--resume`` runs it again), never recorded
as an outcome it did not have.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import json
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from synth.campaign.config import CampaignConfig
from synth.campaign.draws import (
    Draw,
    apply_design,
    design_from_data,
    design_key,
    design_points,
    draw_sample,
    dump_spec,
    plain,
)
from synth.campaign.store import SampleRow, Store
from synth.campaign.task import DesignPayload, empty_task, manifest_digest, run_sample
from synth.emit.cache import cached_folder
from synth.errors import OutputError, SpecError, SynthError
from synth.law.backstepping import derive
from synth.spec.model import Design
from synth.spec.yamlio import load_yaml

RETRIES = 3            # Dask resubmits a sample whose worker died this many times


@dataclass(frozen=True)
class CampaignRun:
    """What :func:`run_campaign` did.

    Attributes
    ----------
    out : Path
        The campaign folder (store, summary.json, figures).
    total : int
        Samples in the study.
    ran : int
        Samples run now (the others were stored already).
    failed : int
        Samples run now that did not hold.
    lost : int
        Samples without a result (their worker died past the retries); resume runs them.
    """
    out: Path
    total: int
    ran: int
    failed: int
    lost: int


@dataclass(frozen=True)
class Plan:
    """The validated study: the design points, their payloads and every sample's draw."""
    payloads: tuple[DesignPayload, ...]
    points: tuple[dict[str, Any], ...]
    draws: tuple[Draw, ...]
    spec_sha256: str


def plan(spec_path: Path, cfg: CampaignConfig, samples: int | None = None, order: int | None = None) -> Plan:
    """Validate every design point and draw every sample, before anything runs.

    Parameters
    ----------
    spec_path : Path
        The plant spec.
    cfg : CampaignConfig
        The study.
    samples : int, optional
        Overrides ``cfg.samples``.
    order : int, optional
        The system order, when the spec leaves it open.

    Returns
    -------
    Plan
        Payloads (one per point, each built once), draws (one per sample).
    """
    data, raw = load_yaml(spec_path)
    base = plain(data)
    name = Path(spec_path).name
    n_samples = samples if samples is not None else cfg.samples
    if not (isinstance(n_samples, int) and 1 <= n_samples <= 1_000_000):
        raise SpecError(f"the sample count must be in 1..1000000, not {n_samples!r}", field="--samples")
    points = design_points(cfg)
    built: dict[Any, tuple[Design, str, str]] = {}
    payloads, draws = [], []
    for p, point in enumerate(points):
        key = design_key(point)
        if key not in built:
            ddata = apply_design(base, point)
            try:
                design = design_from_data(ddata, name, order)
            except SpecError as exc:
                shown = ", ".join(f"{k} = {v}" for k, v in key)
                raise SpecError(f"the sweep point {shown} is not a valid design: {exc.reason}",
                                path=cfg.path, field=f"sweep.parameters ({exc.field})") from None
            if design.simulation is None:
                raise SpecError("the spec has no 'simulation:' section; a campaign draws around its theta, g "
                                "and initial conditions", path=name, field="simulation")
            if cfg.cases is not None:
                missing = [c for c in cfg.cases if c not in {k.name for k in design.simulation.cases}]
                if missing:
                    raise SpecError(f"the spec has no case {missing[0]!r}", path=cfg.path, field="cases")
            law = derive(design)
            digest = manifest_digest(law)
            if cfg.backend == "c":
                cached_folder(law)          # build here once; local workers find it in the cache
            built[key] = (design, digest, dump_spec(ddata))
        design, digest, text = built[key]
        payloads.append(DesignPayload(point=p, spec_text=text, spec_name=name, order=design.n,
                                      backend=cfg.backend, manifest_sha256=digest, max_steps=cfg.max_steps))
        ts = point.get("sample_period", cfg.draws.sample_period)
        for j in range(n_samples):
            draws.append(draw_sample(design, cfg, p, j, ts))
    return Plan(payloads=tuple(payloads), points=tuple(points), draws=tuple(draws),
                spec_sha256=hashlib.sha256(raw).hexdigest())


def _open_store(out: Path, cfg: CampaignConfig, pl: Plan, spec_path: Path, resume: bool) -> Store:
    meta = {"config": cfg.source, "spec_sha256": pl.spec_sha256, "spec": str(Path(spec_path).name),
            "samples": str(len(pl.draws)), "horizon": repr(cfg.horizon),
            "points": json.dumps(list(pl.points)), "backend": cfg.backend}
    exists = (out / "campaign.sqlite").exists()
    if exists and not resume:
        raise OutputError(f"{out} already holds a campaign; pass --resume to continue it or another --out")
    if not exists and out.exists() and any(out.iterdir()) and not resume:
        raise OutputError(f"{out} is not empty and holds no campaign; use another --out")
    out.mkdir(parents=True, exist_ok=True)
    store = Store(out)
    old = store.meta()
    if old:
        for k in ("config", "spec_sha256", "samples", "horizon", "points", "backend"):
            if old.get(k) != meta[k]:
                store.close()
                raise OutputError(f"{out} holds a campaign with another {k}; resume it with the same plant, "
                                  "campaign file and --samples, or use another --out")
    else:
        store.set_meta(meta)
        for p, (point, payload) in enumerate(zip(pl.points, pl.payloads)):
            store.add_design(p, point, payload.spec_text, None)
    return store


def _die_with_parent(parent: int) -> None:
    """Pool-worker initializer: on Linux the kernel kills this worker when its parent dies.

    Without it a SIGKILLed campaign leaves its workers running their queued samples for nobody.
    """
    if sys.platform.startswith("linux"):
        import ctypes
        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:          # the parent died before the request was made
        os._exit(1)


def _local(tasks: list[tuple[DesignPayload, Draw]], horizon: float, workers: int,
           fn: Callable) -> Iterator[SampleRow | None]:
    if workers <= 1:
        for payload, draw in tasks:        # in this process: no pool to start
            yield fn(payload, draw, horizon)
        return
    # spawn, not fork: CasADi and the ctypes library must not be shared with a forked child.
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_die_with_parent,
                                initargs=(os.getpid(),)) as pool:
        futs = [pool.submit(fn, payload, draw, horizon) for payload, draw in tasks]
        try:
            for fut in cf.as_completed(futs):
                try:
                    yield fut.result()
                except cf.process.BrokenProcessPool:
                    yield None         # a worker died: the sample is left for --resume
        finally:
            for fut in futs:
                fut.cancel()


def _connect(scheduler: str) -> Any:
    """A Dask client of ``scheduler``; the peer is checked first (synth.campaign.scheduler)."""
    from synth.campaign.scheduler import connect
    return connect(scheduler)


def _dask(tasks: list[tuple[DesignPayload, Draw]], horizon: float, scheduler: Any,
          fn: Callable) -> Iterator[SampleRow | None]:
    own = not hasattr(scheduler, "submit")
    client = _connect(scheduler) if own else scheduler
    from dask.distributed import as_completed
    try:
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


def execute(pl: Plan, horizon: float, *, workers: int | None = None, scheduler: Any = None,
            skip: set[tuple[int, int]] | frozenset = frozenset(), empty: bool = False) -> Iterator[SampleRow | None]:
    """Run the plan's samples not in ``skip``; yield each row as it finishes (None: lost).

    Parameters
    ----------
    pl : Plan
        The validated study.
    horizon : float
        Simulated seconds per sample.
    workers : int, optional
        Local processes (default: the number of cores); ignored with ``scheduler``.
    scheduler : str or dask.distributed.Client, optional
        A Dask scheduler address (tcp://HOST:PORT) or a client.
    skip : set of (point, j)
        Samples already stored.
    empty : bool
        Run an empty task instead of the simulation (the scheduling overhead).

    Returns
    -------
    iterator of SampleRow or None
        The rows, in the order they finish.
    """
    fn = empty_task if empty else run_sample
    tasks = [(pl.payloads[d.point], d) for d in pl.draws if (d.point, d.index) not in skip]
    if scheduler is not None:
        return _dask(tasks, horizon, scheduler, fn)
    return _local(tasks, horizon, workers if workers is not None else (os.cpu_count() or 1), fn)


def run_campaign(spec_path: str | Path, cfg: CampaignConfig, out: str | Path, *, workers: int | None = None,
                 scheduler: Any = None, resume: bool = False, quiet: bool = False,
                 samples: int | None = None, order: int | None = None) -> CampaignRun:
    """Run (or resume) a campaign and store every sample's row in ``out``.

    Parameters
    ----------
    spec_path : str or Path
        The plant spec.
    cfg : CampaignConfig
        The validated study.
    out : str or Path
        The campaign folder.
    workers : int, optional
        Local worker processes (default: the number of cores).
    scheduler : str or Client, optional
        Run on this Dask distributed scheduler instead.
    resume : bool
        Continue the campaign stored in ``out``.
    quiet : bool
        No progress bar.
    samples : int, optional
        Overrides the file's sample count.
    order : int, optional
        The system order, when the spec leaves it open.

    Returns
    -------
    CampaignRun
        Counts of what ran.
    """
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise SpecError(f"--workers must be a positive whole number, not {workers!r}", field="--workers")
    if isinstance(scheduler, str):      # a bad address or scheme is refused before the designs are derived
        from synth.campaign.scheduler import parse_address
        parse_address(scheduler)
    out = Path(out)
    pl = plan(Path(spec_path), cfg, samples, order)
    # Connected before the store is made: an unreachable scheduler leaves no half-begun campaign.
    client = _connect(scheduler) if isinstance(scheduler, str) else scheduler
    try:
        return _run(pl, cfg, out, Path(spec_path), workers, client, resume, quiet)
    finally:
        if client is not scheduler:
            client.close()


def _run(pl: Plan, cfg: CampaignConfig, out: Path, spec_path: Path, workers: int | None, scheduler: Any,
         resume: bool, quiet: bool) -> CampaignRun:
    store = _open_store(out, cfg, pl, spec_path, resume)
    try:
        done = store.done()
        ran = failed = lost = 0
        with tqdm(total=len(pl.draws), initial=len(done), disable=quiet, unit="sample",
                  desc="campaign") as bar:
            for row in execute(pl, cfg.horizon, workers=workers, scheduler=scheduler, skip=done):
                if row is None:
                    lost += 1
                    continue
                if store.add(row):
                    ran += 1
                    failed += not row.held
                bar.update(1)
                bar.set_postfix(failures=failed, refresh=False)
    finally:
        store.close()
    return CampaignRun(out=out, total=len(pl.draws), ran=ran, failed=failed, lost=lost)
