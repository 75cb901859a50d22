"""How big a law will be, predicted before deriving it, and the budget past which synth refuses.

The law's size grows geometrically in the order n: the recursion feeds every alpha_{k-1}
and its gradient into step k. Measured on specs/bench_chain.yaml-like plants (d = 1..8,
1 and 3 agents, n = 3..9; ``python benchmarks/derive.py`` prints the counts), the
operation count of ubar per distinct control kernel fits

    ops(n, d) = (OPS_A + OPS_B * d) * GROWTH ** n,   GROWTH = 3.08 per order,

within 5 %. The time and memory go to compiling the generated C (one -O2 translation
unit); measured on bench_chain at n = 8..11 they follow the operation count:
about MB_BASE + MB_PER_OP * ops megabytes and SECONDS_A * ops ** SECONDS_P seconds.

Past :data:`DEFAULT_BUDGET_OPS` every command that derives refuses with
:class:`~synth.errors.BudgetError`, which gives the prediction; ``synth --allow-large``
(or :func:`allow_large` from Python) goes on anyway.
"""

from __future__ import annotations

import contextvars
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

from synth.errors import BudgetError

GROWTH = 3.083
OPS_A, OPS_B = 3.38, 2.04
MB_BASE, MB_PER_OP = 22.0, 4.25e-3
SECONDS_A, SECONDS_P = 5.8e-6, 1.18
# bench_chain at n = 10 (about 580k operations, 2.4 GB, 30 s) is inside; n = 11 is not.
DEFAULT_BUDGET_OPS = 600_000

# A context variable, not a module global, so that one caller's override cannot leak
# into another thread or task.
_ALLOW_LARGE: contextvars.ContextVar[bool] = contextvars.ContextVar("synth_allow_large", default=False)


@dataclass(frozen=True)
class Cost:
    """The predicted size of a law and of compiling it."""
    n: int
    kernels: int
    operations: int
    memory_mb: float
    seconds: float

    def describe(self) -> str:
        mem = f"{self.memory_mb / 1024:.1f} GB" if self.memory_mb >= 1024 else f"{self.memory_mb:.0f} MB"
        secs = f"{self.seconds / 60:.0f} min" if self.seconds >= 120 else f"{self.seconds:.0f} s"
        kern = "1 control kernel" if self.kernels == 1 else f"{self.kernels} control kernels"
        return (f"the law at n = {self.n} ({kern}) is predicted to take about {self.operations:,} operations, "
                f"{mem} of compiler memory and {secs}")


def predict(n: int, dims: Sequence[int]) -> Cost:
    """The cost at order ``n`` of one control kernel per entry of ``dims`` (its d)."""
    ops = sum((OPS_A + OPS_B * d) * GROWTH ** n for d in dims)
    return Cost(n=n, kernels=len(dims), operations=int(round(ops)), memory_mb=MB_BASE + MB_PER_OP * ops,
                seconds=SECONDS_A * ops ** SECONDS_P)


def check(n: int, dims: Sequence[int], budget: int | None = None) -> Cost:
    """Predict the cost and refuse it past ``budget`` operations (default
    :data:`DEFAULT_BUDGET_OPS`) unless allowed."""
    budget = DEFAULT_BUDGET_OPS if budget is None else budget
    cost = predict(n, dims)
    if cost.operations > budget and not _ALLOW_LARGE.get():
        raise BudgetError(f"{cost.describe()}; the budget is {budget:,} operations. Lower the order "
                          "(or merge agents with identical regressors and gains, which share a kernel), "
                          "or pass --allow-large to go on anyway", field="order")
    return cost


@contextmanager
def allow_large(allow: bool = True) -> Iterator[None]:
    """Within the block, derivations past the budget go ahead (``allow``) or are refused."""
    token = _ALLOW_LARGE.set(allow)
    try:
        yield
    finally:
        _ALLOW_LARGE.reset(token)
