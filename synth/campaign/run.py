"""Run a campaign: validate every design point, build each once, run the samples, store each row.

Execution is a local process pool (``workers``, default the number of cores) or a Dask
distributed cluster (``scheduler``): one task per sample, results stored as they finish.
On Dask a task whose worker dies is resubmitted up to :data:`RETRIES` times; a sample that
still has no result is left out of the store (``--resume`` runs it again), never recorded
as an outcome it did not have.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Generator, Iterator, Sequence
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, overload

from tqdm import tqdm

from synth.campaign.config import NETWORK_PARAMETERS, CampaignConfig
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
from synth.campaign.execute import IN_FLIGHT as IN_FLIGHT
from synth.campaign.execute import RETRIES as RETRIES
from synth.campaign.execute import WORKER_MB as WORKER_MB
from synth.campaign.execute import check_workers, connect, run_dask, run_local
from synth.campaign.execute import cores as cores
from synth.campaign.execute import max_workers as max_workers
from synth.campaign.files import check_folder, member
from synth.campaign.plan_checks import check_budget, check_up_front
from synth.campaign.store import DB_NAME, SampleRow, Store
from synth.campaign.stored import MAX_ROWS
from synth.campaign.task import DesignPayload, empty_task, manifest_digest, run_sample
from synth.emit.cache import KEEP, cached_folder
from synth.errors import OutputError, SpecError
from synth.law.backstepping import derive
from synth.progress import disabled
from synth.simulate.continuous import default_integrator
from synth.spec.model import Design, load_spec
from synth.spec.yamlio import load_yaml

MAX_SIMULATIONS = MAX_ROWS      # samples x design points of one study
MAX_DESIGNS = KEEP              # distinct designs: the build cache keeps this many packages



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
        Samples run now that did not hold (a funnel left, a bound broken, the run failed).
    errors : int
        Samples run now that could not run at all (their set-up was refused); not counted in ``failed``.
    lost : int
        Samples without a result (their worker died past the retries); resume runs them.
    """
    out: Path
    total: int
    ran: int
    failed: int
    lost: int
    errors: int = 0


class LazyDraws(Sequence[Draw]):
    """Every sample's draw, made when asked for (a million draws are never all in memory)."""

    def __init__(self, designs: tuple[Design, ...], cfg: CampaignConfig, periods: tuple[float | None, ...],
                 samples: int, points: tuple[dict[str, Any], ...] = ()) -> None:
        self._designs, self._cfg, self._periods, self._samples = designs, cfg, periods, samples
        self._points = points or tuple({} for _ in designs)

    def __len__(self) -> int:
        return len(self._designs) * self._samples

    @overload
    def __getitem__(self, i: int) -> Draw: ...

    @overload
    def __getitem__(self, i: slice) -> list[Draw]: ...

    def __getitem__(self, i: int | slice) -> Draw | list[Draw]:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        if not -len(self) <= i < len(self):
            raise IndexError(i)
        p, j = divmod(i % len(self), self._samples)
        return draw_sample(self._designs[p], self._cfg, p, j, self._periods[p], self._network(p))

    def __iter__(self) -> Iterator[Draw]:
        for p, design in enumerate(self._designs):
            for j in range(self._samples):
                yield draw_sample(design, self._cfg, p, j, self._periods[p], self._network(p))

    def _network(self, p: int) -> dict[str, float]:
        return {k: v for k, v in self._points[p].items() if k in NETWORK_PARAMETERS}


@dataclass(frozen=True)
class Plan:
    """The validated study: the design points, their payloads and every sample's draw (made lazily)."""
    payloads: tuple[DesignPayload, ...]
    points: tuple[dict[str, Any], ...]
    draws: Sequence[Draw]
    spec_sha256: str


def _integrator(cfg: CampaignConfig, period: float | None, design: Design) -> str:
    """What a design point's workers must integrate its continuous loop with ("" where the default
    runs Radau on every machine, or no integrator: a sampled point, the casadi backend, a law
    that takes the leader's reference as an input); see DesignPayload.integrator."""
    if cfg.backend != "c" or period is not None or design.leader_input:
        return ""
    return default_integrator()


def plan(spec_path: Path, cfg: CampaignConfig, samples: int | None = None, order: int | None = None) -> Plan:
    """Validate every design point and prepare every sample's draw, before anything runs.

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
        Payloads (one per point, each built once), draws (one per sample, made when used).
    """
    data, raw = load_yaml(spec_path)
    base = plain(data)
    name = Path(spec_path).name
    n_samples = samples if samples is not None else cfg.samples
    if not (isinstance(n_samples, int) and 1 <= n_samples <= 1_000_000):
        raise SpecError(f"the sample count must be in 1..1000000, not {n_samples!r}", field="--samples")
    points = design_points(cfg)
    check_budget(cfg, n_samples, points, MAX_SIMULATIONS, MAX_DESIGNS)
    # The spec as given first: its own errors (and --order's) are not the sweep's.
    plain_design = load_spec(spec_path).at_order(order)
    if plain_design.simulation is None:
        raise SpecError("the spec has no 'simulation:' section; a campaign draws around its theta, g "
                        "and initial conditions", path=str(spec_path), field="simulation")
    check_up_front(cfg, base, plain_design, points)
    built: dict[Any, tuple[Design, str, str]] = {}
    payloads, designs, periods = [], [], []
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
            law = derive(design)
            digest = manifest_digest(law)
            if cfg.backend == "c":
                cached_folder(law)          # build here once; local workers find it in the cache
            built[key] = (design, digest, dump_spec(ddata))
        design, digest, text = built[key]
        period = point.get("sample_period", cfg.draws.sample_period)
        payloads.append(DesignPayload(point=p, spec_text=text, spec_name=name, order=design.n,
                                      backend=cfg.backend, manifest_sha256=digest, max_steps=cfg.max_steps,
                                      integrator=_integrator(cfg, period, design)))
        designs.append(design)
        periods.append(period)
    return Plan(payloads=tuple(payloads), points=tuple(points),
                draws=LazyDraws(tuple(designs), cfg, tuple(periods), n_samples, tuple(points)),
                spec_sha256=hashlib.sha256(raw).hexdigest())


def _open_store(out: Path, cfg: CampaignConfig, pl: Plan, spec_path: Path, resume: bool) -> Store:
    """The store to write: a new one in a new or empty folder, or (with ``resume``) the campaign
    already there. A folder holding anything else is never written into."""
    meta = {"config": cfg.source, "spec_sha256": pl.spec_sha256, "spec": str(Path(spec_path).name),
            "samples": str(len(pl.draws)), "horizon": repr(cfg.horizon),
            "points": json.dumps(list(pl.points)), "backend": cfg.backend}
    check_folder(out, create=True)
    exists = os.path.lexists(member(out, DB_NAME))
    if exists and not resume:
        raise OutputError(f"{out} already holds a campaign; pass --resume to continue it or another --out")
    if not exists:
        try:
            entries = os.listdir(out)
        except OSError as exc:
            raise OutputError(f"cannot read {out}: {exc.strerror}") from None
        if entries:
            raise OutputError(f"{out} is not empty and holds no campaign"
                              + (" to resume" if resume else "") + f" ({sorted(entries)[0]} ...); use another --out")
        try:
            return Store.create(out, meta, [(p, point, payload.spec_text)
                                            for p, (point, payload) in enumerate(zip(pl.points, pl.payloads))])
        except OSError as exc:
            raise OutputError(f"cannot create the campaign store in {out}: {exc}") from None
    store = Store(out)
    try:
        old = store.meta()
        for k in ("config", "spec_sha256", "samples", "horizon", "points", "backend"):
            if old.get(k) != meta[k]:
                raise OutputError(f"{out} holds a campaign with another {k}; resume it with the same plant, "
                                  "campaign file and --samples, or use another --out")
    except BaseException:
        store.close()
        raise
    return store


def _connect(scheduler: str) -> Any:
    """A Dask client of ``scheduler``; the peer is checked first (synth.campaign.scheduler)."""
    return connect(scheduler)


def execute(pl: Plan, horizon: float, *, workers: int | None = None, scheduler: Any = None,
            skip: set[tuple[int, int]] | frozenset = frozenset(),
            empty: bool = False) -> Generator[SampleRow | None, None, None]:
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
    tasks = ((pl.payloads[d.point], d) for d in pl.draws if (d.point, d.index) not in skip)
    if scheduler is not None:
        return run_dask(tasks, horizon, scheduler, fn)
    # No more processes than samples to run.
    n = min(check_workers(workers), max(1, len(pl.draws) - len(skip)))
    return run_local(tasks, horizon, n, fn)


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
    check_workers(workers)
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
        ran = failed = lost = errors = 0
        with tqdm(total=len(pl.draws), initial=len(done), disable=disabled(quiet), unit="sample",
                  desc="campaign") as bar:
            # closing(): an interrupt stops the pool here and now, not when the traceback is freed.
            with closing(execute(pl, cfg.horizon, workers=workers, scheduler=scheduler, skip=done)) as rows:
                for row in rows:
                    if row is None:
                        lost += 1
                        continue
                    if store.add(row):
                        ran += 1
                        is_error = row.failure_kind == "error"
                        errors += is_error
                        failed += not row.held and not is_error
                    bar.update(1)
                    bar.set_postfix(failures=failed, errors=errors, refresh=False)
    finally:
        store.close()
    return CampaignRun(out=out, total=len(pl.draws), ran=ran, failed=failed, lost=lost, errors=errors)
