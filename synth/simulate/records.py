"""The records of a simulation, below the code that makes them (so every import is at the top).

``Run`` is what an integrator (continuous or sampled) returns; ``CaseResult`` and
``SimulationResult`` are what :func:`synth.simulate.simulate` returns and
:mod:`synth.simulate.results` writes.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from synth.analysis.bounds import Bounds


@dataclass(frozen=True)
class SolverStats:
    method: str
    nfev: int
    njev: int
    nlu: int
    steps: int
    wall_time: float


@dataclass(frozen=True)
class Failure:
    """Why a run stopped early."""
    kind: str                  # "funnel left", "non-finite state", "step size collapse", "backend"
    agent: str | None
    time: float
    signal: str | None
    message: str
    # The run failed while u sat at the actuator limit (synth.simulate.saturation): the agent
    # and the share of the window before the failure it sat there; None otherwise.
    saturated_agent: str | None = None
    saturated_share: float | None = None


@dataclass(frozen=True)
class AgentSummary:
    """Maxima over the horizon of the ratios the theory keeps below 1, and magnitudes.

    ``u_total_variation`` (sum of |u_{k+1} - u_k| over the stored record, per second) and
    ``u_sign_changes`` (sign changes of u per second over the last quarter of the record) are the
    chattering measure of :func:`synth.simulate.signals.chattering`; NaN until it is taken.

    ``peak_u`` is the peak of the applied u (what the C returned: saturated to the agent's u_max,
    0 after a non-OK status); ``peak_u_command`` the peak of the law's command before the limit
    (equal to ``peak_u`` without a limit). ``u_saturated_time`` is how long u sat at the limit
    (seconds, time-weighted: :func:`synth.simulate.signals.saturated_time`) and
    ``u_saturated_fraction`` that time over the time the run covered.
    """
    agent: str
    zbar_over_rho: float
    delta_over_beta1: float
    eps_over_beta2: float
    e_over_beta: float
    peak_u: float
    peak_chi: float
    final_e: float
    u_total_variation: float = float("nan")
    u_sign_changes: float = float("nan")
    peak_u_command: float = 0.0
    u_saturated_fraction: float = 0.0
    u_saturated_time: float = 0.0

    @property
    def ok(self) -> bool:
        return max(self.zbar_over_rho, self.delta_over_beta1, self.eps_over_beta2,
                   self.e_over_beta) < 1


def merge_summaries(a: tuple[AgentSummary, ...], b: tuple[AgentSummary, ...]) -> tuple[AgentSummary, ...]:
    """The summary of two consecutive stretches of one run (``b`` after ``a``)."""
    peaks = ("zbar_over_rho", "delta_over_beta1", "eps_over_beta2", "e_over_beta", "peak_u", "peak_chi",
             "peak_u_command")
    return tuple(replace(y, **{f: max(getattr(x, f), getattr(y, f)) for f in peaks},
                         u_saturated_time=x.u_saturated_time + y.u_saturated_time) for x, y in zip(a, b))


@dataclass(frozen=True)
class Trajectory:
    """Signals over time. ``t`` has T entries; per-agent arrays are (T, N) or (T, N, k).

    ``on_grid`` marks the uniform output grid (the other rows are the solver's own steps,
    kept so that short peaks such as the one of u are not missed).
    """
    t: np.ndarray
    on_grid: np.ndarray
    signals: dict[str, np.ndarray] = field(repr=False)

    def __getitem__(self, key: str) -> np.ndarray:
        return self.signals[key]


# A case's verdict (summary.json's "verdict", the console's): every bound held over the horizon;
# one was broken (a ratio reached 1, or the run failed); or the run stopped at the solver's step
# cap with every ratio so far below 1, which decides nothing about the rest of the horizon.
VERDICT_OK = "ok"
VERDICT_BROKEN = "bound broken"
VERDICT_STEP_LIMIT = "undecided (step limit)"
VERDICTS = (VERDICT_OK, VERDICT_BROKEN, VERDICT_STEP_LIMIT)


@dataclass(frozen=True)
class CaseResult:
    case: str
    backend: str
    stats: SolverStats
    failure: Failure | None
    trajectory: Trajectory
    summary: tuple[AgentSummary, ...]
    network: dict | None = None     # a networked run: its seed and per-edge packet statistics

    @property
    def ok(self) -> bool:
        return self.failure is None and all(a.ok for a in self.summary)

    @property
    def verdict(self) -> str:
        """One of :data:`VERDICTS`: a ratio at or past 1 is a broken bound even when the run
        later stopped at the step limit; a step-limit stop inside every funnel is undecided."""
        if self.ok:
            return VERDICT_OK
        if self.failure is not None and self.failure.kind == "step limit" and all(a.ok for a in self.summary):
            return VERDICT_STEP_LIMIT
        return VERDICT_BROKEN


@dataclass(frozen=True)
class SimulationResult:
    """Every case of one run. ``exit_status``: 0 when every bound holds over the horizon, 1
    otherwise (a bound broken, or a case undecided at the step limit)."""
    design: str
    agents: tuple[str, ...]
    bounds: Bounds
    cases: tuple[CaseResult, ...]
    sample_period: float | None
    out: Path | None
    spec_digest: str | None = None       # sha256 of the spec file
    order: int | None = None
    kept: tuple[str, ...] = ()           # cases of an earlier run kept in ``out`` beside these
    u_limited: bool = False              # some agent has an actuator limit (the console shows its columns)

    @property
    def ok(self) -> bool:
        return all(c.ok for c in self.cases)

    @property
    def exit_status(self) -> int:
        return 0 if self.ok else 1

    def messages(self) -> list[str]:
        """One line per problem, for the CLI."""
        lines = []
        for c in self.cases:
            if c.failure is not None:
                lines.append(f"{c.case}: {c.failure.message}")
            for a in c.summary:
                for label, v in (("|zbar|/rho", a.zbar_over_rho), ("|delta|/beta_1", a.delta_over_beta1),
                                 ("|eps|/beta_2", a.eps_over_beta2), ("|e|/beta", a.e_over_beta)):
                    if not v < 1:
                        lines.append(f"{c.case}: agent {a.agent} breaks its bound: max {label} = {v:.4g}")
        return lines


@dataclass(frozen=True)
class Run:
    """What an integrator hands back: the trajectory so far and why it stopped."""
    t: np.ndarray
    y: np.ndarray              # (T, size)
    on_grid: np.ndarray
    stats: SolverStats
    failure: Failure | None
    summary: tuple[AgentSummary, ...] | None = None   # taken at a finer rate than t, y hold
    # The law's signals at the rows (nu, zbar, zeta_filter, u, ubar, chi_dot, zeta_track: (T, N)),
    # when the integrator computed them already (the compiled sampled loop).
    law_signals: dict[str, np.ndarray] | None = field(default=None, repr=False)
