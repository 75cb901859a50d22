"""The search: optuna's TPE sampler with constraints, asked and told in fixed batches.

Why TPE (``optuna.samplers.TPESampler``): it takes hard constraints directly (``constraints_func``,
the constrained TPE of Watanabe and Hutter), ranking feasible trials by the objective and
infeasible ones by how far they are from feasible; a trial that diverged is information, not a
crash. CMA-ES (optuna's or ``cma``) has no constraints and would need a penalty, whose scale
against ISE and u would be one more thing to tune.

Reproducible: trial 0 is the spec's own gains (every factor 1), then the sampler is asked for
``batch`` trials at a time; the batch runs in parallel and is told in trial order once all of it
finished. The sampler sees the same sequence whatever the number of workers and whatever order
the runs finished in, so one seed gives one result. A batch cut short by Ctrl-C is dropped whole.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from synth.campaign.draws import design_from_data, dump_spec
from synth.errors import SpecError
from synth.tune.config import Range
from synth.tune.params import rounded, tunable
from synth.tune.pool import Runner
from synth.tune.score import CONSTRAINTS, PENALTY, Score, score
from synth.tune.task import Job, RunResult, TrialPayload


@dataclass(frozen=True)
class Problem:
    """What every trial runs: the spec's data, the ranges, the runs (jobs without a trial number)."""
    data: dict
    spec_name: str
    order: int
    backend: str
    max_steps: int
    ranges: tuple[Range, ...]
    jobs: tuple[Job, ...]
    weights: tuple[tuple[str, float], ...]
    u_max: float | None
    limit_aware: bool


@dataclass(frozen=True)
class Trial:
    """One finished trial: its factors, the spec text it ran, its runs and its verdict."""
    number: int
    factors: tuple[tuple[str, float], ...]
    spec_text: str
    runs: tuple[RunResult, ...]
    score: Score


def apply_factors(data: dict, factors: Sequence[tuple[str, float]]) -> dict:
    """A copy of the spec's data with every factor written in (factor 1 leaves the spec's value)."""
    out = copy.deepcopy(data)
    for name, f in factors:
        if f != 1.0:
            tunable(name).apply(out, f)
    return out


def _prepare(problem: Problem, number: int, factors: tuple[tuple[str, float], ...]) -> tuple[str, str | None]:
    """The trial's spec text, and why it is not a valid design (None: it is)."""
    data = apply_factors(problem.data, factors)
    text = dump_spec(data)
    try:
        design_from_data(data, problem.spec_name, problem.order)
    except SpecError as exc:
        return text, f"not a valid design: {exc}"
    return text, None


def _sampler(seed: int):
    import optuna
    optuna.logging.set_verbosity(optuna.logging.WARNING)     # the library prints nothing
    with warnings.catch_warnings():
        # constraints_func is "experimental" since optuna 3.0; the pin (optuna < 5) holds its interface.
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.TPESampler(seed=seed, constraints_func=lambda t: t.user_attrs["constraints"])


# long: one loop over batches: ask, prepare, run in parallel, tell in order
def search(problem: Problem, trials: int, batch: int, seed: int, runner: Runner, found: list[Trial],
           on_run: Callable[[RunResult], None] | None = None,
           on_trial: Callable[[Trial], None] | None = None) -> None:
    """Run ``trials`` trials, appending each finished one to ``found`` (so that an interrupt keeps
    every trial told so far)."""
    import optuna
    from optuna.distributions import BaseDistribution, FloatDistribution
    study = optuna.create_study(direction="minimize", sampler=_sampler(seed))
    dists: dict[str, BaseDistribution] = {r.name: FloatDistribution(r.low, r.high, log=True)
                                          for r in problem.ranges}
    study.enqueue_trial({r.name: 1.0 for r in problem.ranges})
    number = 0
    while number < trials:
        asked = [study.ask(dists) for _ in range(min(batch, trials - number))]
        prepared = []
        tasks: list[tuple[TrialPayload, Job]] = []
        for k, t in enumerate(asked):
            factors = tuple((r.name, rounded(float(t.params[r.name]))) for r in problem.ranges)
            text, invalid = _prepare(problem, number + k, factors)
            prepared.append((number + k, factors, text, invalid))
            if invalid is None:
                payload = TrialPayload(point=number + k, spec_text=text, spec_name=problem.spec_name,
                                       order=problem.order, backend=problem.backend, max_steps=problem.max_steps)
                tasks += [(payload, Job(point=number + k, index=j.index, case=j.case, horizon=j.horizon,
                                        sample=j.sample)) for j in problem.jobs]
        results = runner.run(tasks, on_run)
        by_trial: dict[int, list[RunResult]] = {}
        for r in results:
            by_trial.setdefault(r.trial, []).append(r)
        for t, (num, factors, text, invalid) in zip(asked, prepared):
            runs = tuple(by_trial.get(num, ()))
            sc = score(runs, problem.weights, problem.u_max, problem.limit_aware) if invalid is None else \
                Score(objective=None, constraints=(1e300, 1e300, 1e300), held=False, failure=invalid)
            t.set_user_attr("constraints", list(sc.constraints))
            study.tell(t, sc.objective if sc.objective is not None else PENALTY)
            trial = Trial(number=num, factors=factors, spec_text=text, runs=runs, score=sc)
            found.append(trial)
            if on_trial is not None:
                on_trial(trial)
        number += len(asked)


HORIZON = CONSTRAINTS.index("horizon")    # the share of the horizon a trial's worst run missed


def best_of(trials: Sequence[Trial]) -> Trial | None:
    """The feasible trial of least objective (the first of equals); without one, the trial nearest to
    feasible: the one that ran furthest through the horizon, then of least total violation, then of
    least objective. (A run that crashed at once has a total violation of about 1, a full run whose
    error is 16 beta_2 one of 15: by total violation alone the crash ranked first, and compare
    --tune compared a design worse than the spec's own.)"""
    feasible = [t for t in trials if t.score.feasible and t.score.objective is not None]
    if feasible:
        return min(feasible, key=lambda t: (t.score.objective, t.number))
    if not trials:
        return None
    return min(trials, key=lambda t: (max(0.0, t.score.constraints[HORIZON]), t.score.violation,
                                      t.score.objective if t.score.objective is not None else float("inf"),
                                      t.number))
