"""``synth tune``: search the design gains for a law that holds every funnel, within the limits.

:func:`tune` loads the spec and TUNE.yaml (:mod:`synth.tune.config`), lists what may change
(:mod:`synth.tune.params`: factors on the spec's gains, never the funnels), runs the constrained
TPE search in fixed batches (:mod:`synth.tune.search`) on a local pool or Dask
(:mod:`synth.tune.pool`), each run measured with synth compare's figures (:mod:`synth.tune.task`,
:mod:`synth.tune.score`), and writes tuned.yaml, tune.json, tune.md and convergence.png
(:mod:`synth.tune.write`). Ctrl-C stops the search and keeps the trials that finished.
"""

from __future__ import annotations

import importlib.metadata
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from synth import interrupt
from synth.campaign.draws import plain
from synth.campaign.execute import check_workers
from synth.errors import SpecError
from synth.simulate.options import SimulationOptions
from synth.spec.model import Design, load_spec
from synth.spec.yamlio import load_yaml
from synth.tune.config import Range, TuneConfig, load_tune_config
from synth.tune.params import spec_value, tunable, tunables_of
from synth.tune.pool import Runner
from synth.tune.score import CONSTRAINTS, limit_aware
from synth.tune.search import Problem, Trial, best_of, search
from synth.tune.task import Job, RunResult
from synth.tune.write import check_tune_out, write_tune

__all__ = ["TuneConfig", "TuneResult", "load_tune_config", "tune"]

MAX_ROBUST_SAMPLES = 1000


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` found: ``doc`` is tune.json's content, ``tuned`` tuned.yaml's text (None
    when no trial finished)."""
    doc: dict | None
    tuned: str | None
    interrupted: bool
    out: Path | None

    @property
    def feasible(self) -> bool:
        return bool(self.doc and self.doc["best"]["feasible"])

    @property
    def exit_status(self) -> int:
        return 0 if self.feasible else 1


def _ranges(cfg: TuneConfig, data: dict, path: str) -> tuple[Range, ...]:
    if cfg.parameters is None:
        found = tunables_of(data)
        return tuple(Range(t.name, t.low, t.high) for t in found)
    for r in cfg.parameters:
        if not tunable(r.name).present(data):
            raise SpecError(f"the spec ({path}) has no {r.name} to tune (its law takes "
                            f"{', '.join(t.name for t in tunables_of(data))}); remove it from parameters",
                            path=cfg.path, field=f"parameters.{r.name}", line=cfg.lines.get("parameters"))
    return cfg.parameters


def _tightest_limit(design: Design) -> float | None:
    # The constraint compares the trial's peak command over every agent with one limit: with
    # limits per agent (agents[i].u_max), the tightest, so no agent's command passes its own.
    return min((lim for lim in design.u_limits if lim is not None), default=None)


def _robust_jobs(cfg: TuneConfig, design: Design, start: int) -> tuple[Job, ...]:
    """The robustness runs: every sample of the campaign file's draws (its seed, its samples)."""
    if cfg.robust is None:
        return ()
    from synth.campaign import load_config
    from synth.campaign.draws import draw_sample
    camp = load_config(cfg.robust)
    where = str(cfg.robust)
    if camp.sweep.parameters:
        raise SpecError("has a sweep:; synth tune draws the samples of one design, so drop sweep: from the "
                        "campaign file it uses as robust:", field="sweep", path=where)
    if camp.samples > MAX_ROBUST_SAMPLES:
        raise SpecError(f"has {camp.samples} samples; every trial runs every sample, so give at most "
                        f"{MAX_ROBUST_SAMPLES}", field="samples", path=where)
    assert design.simulation is not None
    names = [c.name for c in design.simulation.cases]
    for c in camp.cases or ():
        if c not in names:
            raise SpecError(f"the spec has no case {c!r}; its cases are {', '.join(names)}", field="cases", path=where)
    draws = [draw_sample(design, camp, 0, j, camp.draws.sample_period) for j in range(camp.samples)]
    return tuple(Job(point=0, index=start + j, case=d.case, horizon=camp.horizon, sample=d)
                 for j, d in enumerate(draws))


def _problem(plant: Path, cfg: TuneConfig, case: str | None, order: int | None) -> tuple[Problem, Design, list]:
    design = load_spec(plant).at_order(order)
    cases_arg = case if case is not None else ("all" if cfg.cases is None else None)
    opts = SimulationOptions(case=cases_arg or "all", horizon=cfg.horizon)
    opts.check_design(design, command="tune")        # what composes: synth.compose
    cases = opts.cases_of(design) if cases_arg is not None else list(cfg.cases or ())
    assert design.simulation is not None
    names = [c.name for c in design.simulation.cases]
    for c in cases:
        if c not in names:
            raise SpecError(f"the spec has no case {c!r}; its cases are {', '.join(names)}", path=cfg.path,
                            field="cases", line=cfg.lines.get("cases"))
    T = opts.horizon_of(design)
    data = plain(load_yaml(plant)[0])
    jobs = tuple(Job(point=0, index=k, case=c, horizon=T) for k, c in enumerate(cases))
    jobs += _robust_jobs(cfg, design, len(jobs))
    return Problem(data=data, spec_name=plant.name, order=design.n, backend=cfg.backend, max_steps=cfg.max_steps,
                   ranges=_ranges(cfg, data, str(plant)), jobs=jobs, weights=cfg.weights, u_max=_tightest_limit(design),
                   limit_aware=limit_aware(design)), design, cases


def _trial_doc(t: Trial, cfg: TuneConfig) -> dict[str, Any]:
    worst: dict[str, float | None] = {}
    for k, _ in cfg.weights:
        vals = [dict(r.metrics).get(k) for r in t.runs]
        worst[k] = None if not vals or any(v is None for v in vals) else max(v for v in vals if v is not None)
    return {"number": t.number, "params": dict(t.factors), "objective": t.score.objective,
            "constraints": dict(zip(CONSTRAINTS, t.score.constraints)), "held": t.score.held,
            "feasible": t.score.feasible, "failure": t.score.failure, "worst": worst,
            "runs": [{"label": r.label, "held": r.held, "failure": r.failure, "worst_ratio": r.worst_ratio,
                      "simulated_fraction": r.simulated_fraction, "peak_command": r.peak_command,
                      "metrics": dict(r.metrics)} for r in t.runs]}


def _doc(problem: Problem, design: Design, cases: list, cfg: TuneConfig, found: list[Trial],
         interrupted: bool) -> tuple[dict, str]:
    best = best_of(found)
    assert best is not None
    robust = [j for j in problem.jobs if j.sample is not None]
    doc = {"spec": problem.spec_name, "spec_digest": design.digest, "law": design.law, "cases": cases,
           "robust": cfg.robust.name if cfg.robust is not None else None, "samples": len(robust),
           "horizon": problem.jobs[0].horizon, "seed": cfg.seed, "batch": cfg.batch, "trials_asked": cfg.trials,
           "trials_run": len(found), "interrupted": interrupted, "backend": cfg.backend,
           "sampler": "optuna TPESampler with constraints_func", "optuna": importlib.metadata.version("optuna"),
           "objective": dict(cfg.weights), "constraints": list(CONSTRAINTS), "u_max": problem.u_max,
           "parameters": [{"name": r.name, "low": r.low, "high": r.high, "what": tunable(r.name).what,
                           "spec_value": spec_value(problem.data, r.name)} for r in problem.ranges],
           "baseline": _trial_doc(found[0], cfg), "best": _trial_doc(best, cfg),
           "trials": [_trial_doc(t, cfg) for t in found]}
    head = (f"# synth tune: {problem.spec_name} with the gains of trial {best.number} "
            + ", ".join(f"{k} x{v:.6g}" for k, v in best.factors) + "\n"
            + ("# it holds every case tuned for\n" if best.score.feasible
               else f"# it does NOT hold: {best.score.failure}\n"))
    return doc, head + best.spec_text


# long: a numpy docstring, then the set-up, the search under the interrupt, and the output
def tune(plant: str | Path, config: TuneConfig | None = None, out: str | Path | None = None, *,
         case: str | None = None, trials: int | None = None, seed: int | None = None,
         horizon: float | None = None, order: int | None = None, workers: int | None = None,
         scheduler: Any = None, quiet: bool = True,
         report: Callable[[str], None] | None = None) -> TuneResult:
    """Search the gains of ``plant`` for a design that holds every case (and robustness sample).

    Parameters
    ----------
    plant : str or Path
        The spec.
    config : TuneConfig, optional
        TUNE.yaml (default: every default).
    out : str or Path, optional
        The folder for tuned.yaml, tune.json, tune.md and convergence.png (written atomically).
    case, trials, seed, horizon : optional
        Override the config's cases (a case or ``"all"``), trials, seed and horizon.
    order : int, optional
        The system order, when the spec leaves it open.
    workers : int, optional
        Local worker processes (default: the cores); ignored with ``scheduler``.
    scheduler : str or dask.distributed.Client, optional
        Run the trials on this Dask scheduler.
    quiet : bool
        No progress bar.
    report : callable, optional
        Called with a line per feasible improvement.

    Returns
    -------
    TuneResult
        ``exit_status`` 0 when a feasible design was found; ``interrupted`` after Ctrl-C (the
        output then holds the trials that finished).
    """
    from tqdm import tqdm

    from synth.progress import disabled
    cfg = config or TuneConfig()
    cfg = replace(cfg, trials=cfg.trials if trials is None else trials, seed=cfg.seed if seed is None else seed,
                  horizon=cfg.horizon if horizon is None else horizon)
    if trials is not None and not (isinstance(trials, int) and 1 <= trials <= 100_000):
        raise SpecError(f"must be in 1..100000, not {trials!r}", field="--trials")
    if seed is not None and not (isinstance(seed, int) and 0 <= seed <= 2**32 - 1):
        raise SpecError(f"must be in 0..4294967295, not {seed!r}", field="--seed")
    if scheduler is None:
        check_workers(workers)
    if out is not None:
        check_tune_out(Path(out))
    if isinstance(scheduler, str):
        from synth.campaign.scheduler import connect, parse_address
        parse_address(scheduler)
    problem, design, cases = _problem(Path(plant), cfg, case, order)
    client = connect(scheduler) if isinstance(scheduler, str) else scheduler
    found: list[Trial] = []
    interrupted = False
    per_trial = len(problem.jobs)
    counts: dict[int, int] = {}
    bar = tqdm(total=cfg.trials, disable=disabled(quiet), unit="trial", desc="tune")
    best_obj = [float("inf")]

    def on_run(r: RunResult) -> None:
        counts[r.trial] = counts.get(r.trial, 0) + 1
        if counts[r.trial] == per_trial:
            bar.update(1)

    def on_trial(t: Trial) -> None:
        if t.score.feasible and t.score.objective is not None and t.score.objective < best_obj[0]:
            best_obj[0] = t.score.objective
            bar.set_postfix(best=f"{t.score.objective:.4g}", refresh=False)
            if report is not None:
                report(f"trial {t.number}: feasible, objective {t.score.objective:.4g}")
    try:
        with Runner(workers, client) as runner:
            search(problem, cfg.trials, cfg.batch, cfg.seed, runner, found, on_run, on_trial)
    except BaseException as exc:            # noqa: BLE001 - Ctrl-C in any form keeps the trials so far
        if not (isinstance(exc, KeyboardInterrupt) or interrupt.caused_by_interrupt(exc)):
            raise
        interrupted = True
    finally:
        bar.close()
        if client is not None and client is not scheduler:
            client.close()
    if not found:
        return TuneResult(doc=None, tuned=None, interrupted=interrupted, out=None)
    doc, tuned = _doc(problem, design, cases, cfg, found, interrupted)
    if out is not None:
        write_tune(Path(out), doc, tuned)
    return TuneResult(doc=doc, tuned=tuned, interrupted=interrupted, out=Path(out) if out is not None else None)
