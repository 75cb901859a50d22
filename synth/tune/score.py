"""A trial's verdict from its runs: the objective, the hard constraints, held or why not.

The constraints are optuna's (a value <= 0 is satisfied), each the worst over the trial's runs:

* ``funnel``: max ratio - 1 over every bound the theory keeps below 1 (|zbar|/rho, |eps|/beta_2, ...);
* ``horizon``: the share of the horizon a run did not reach (a failure: overflow, a funnel left, the
  step limit);
* ``u_max`` (a spec with an actuator limit): max |command| / u_max - 1. A law with a saturation
  strategy is designed for a command past the limit: for it the constraint is that the run did not
  fail, which the two above say.

The objective is the weighted sum of synth compare's figures (ise, rms_u, peak_u, tv_u) of the
trial's worst run: a design is as good as its worst case or sample.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from synth.tune.task import RunResult

CONSTRAINTS = ("funnel", "horizon", "u_max")
PENALTY = 1e30          # the objective optuna is told for a trial whose figures are not finite


@dataclass(frozen=True)
class Score:
    """A trial's verdict."""
    objective: float | None         # None: some run's figures are not finite (it failed)
    constraints: tuple[float, ...]  # in CONSTRAINTS' order
    held: bool
    failure: str | None             # the first failing run's reason

    @property
    def feasible(self) -> bool:
        return self.held and all(v <= 0 for v in self.constraints)

    @property
    def violation(self) -> float:
        return float(sum(max(0.0, v) for v in self.constraints))


def limit_aware(design: Any) -> bool:
    """Whether the design's law has a saturation strategy (``law: {family: F, saturation: S}``): then a
    command past u_max is the design, and only a failed run breaks the limit constraint. The one place
    that reads the strategy off a design: its ``law_saturation``, "" for none."""
    return bool(getattr(design, "law_saturation", ""))


def _run_objective(r: RunResult, weights: Sequence[tuple[str, float]]) -> float | None:
    m = dict(r.metrics)
    total = 0.0
    for k, w in weights:
        v = m.get(k)
        if w == 0:
            continue
        if v is None or not math.isfinite(v):
            return None
        total += w * v
    return total


def score(runs: Sequence[RunResult], weights: Sequence[tuple[str, float]], u_max: float | None,
          limit_aware: bool) -> Score:
    """The verdict of one trial's runs (in run order)."""
    funnel = max(r.worst_ratio - 1 for r in runs)
    horizon = max(1 - r.simulated_fraction for r in runs)
    if any(not r.held for r in runs) and funnel <= 0 and horizon <= 0:
        horizon = 1e-9                      # not held for a reason the figures do not show
    ulim = -1.0
    if u_max is not None and not limit_aware:
        peaks = [r.peak_command for r in runs]
        ulim = math.inf if any(not math.isfinite(p) for p in peaks) else max(peaks) / u_max - 1
    objs = [_run_objective(r, weights) for r in runs]
    objective = None if any(o is None for o in objs) else max(o for o in objs if o is not None)
    failing = next((r for r in runs if not r.held), None)
    failure = f"{failing.label}: {failing.failure}" if failing is not None else None
    if failure is None and ulim > 0:
        failure = f"the command reaches {ulim + 1:.3g} u_max (u_max = {u_max:g})"
    cons = tuple(min(v, 1e300) for v in (funnel, horizon, ulim))
    return Score(objective=objective, constraints=cons, held=failing is None, failure=failure)
