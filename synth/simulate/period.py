"""The largest safe sample period: a bracketed, log-scale bisection on the sampled-data loop.

A sample period Ts *holds* when every selected case, run through the generated C ``step()`` at period
Ts (:mod:`synth.simulate.sampled`), keeps every prescribed funnel (no failure and every ratio of
:class:`synth.simulate.records.AgentSummary` below 1). The search

1. runs each case once in continuous time and takes the closed loop's exact Jacobian along that
   trajectory: its largest |lambda| says where the stiffness is, and 1/|lambda| seeds the bracket
   (a held u needs Ts |lambda| below about 1); a refusal at ``min_period`` quotes it;
2. brackets: multiplies or divides Ts by ``factor`` until one period holds and a larger one fails
   (never below ``min_period``, never above the horizon);
3. bisects the bracket geometrically until failing/holding <= 1 + ``tolerance``;
4. confirms: the answer is a period that was itself run and held in every case, and ``confirm``
   periods below it (answer / 2**(j/2), j = 1..confirm: a held probe within 10 % of one counts) must
   hold too. Holding is not guaranteed to be monotone in Ts, so a period below the answer that fails
   makes the search refuse rather than report a number it cannot back.

Its run time is bounded by ``max_simulations`` (one simulation = one case at one Ts) and by
``min_period`` (a smaller Ts is a longer run). The law is derived once by the caller and the C
package is built once and reused by every simulation.

What a search will cost is said before it is spent: a horizon whose runs would all pass the
simulator's caps is refused up front, naming ``--horizon``; before each
simulation ``report`` gets its sample count and a time estimate (from the us per sample measured
on the runs so far), a warning past ``WARN_SECONDS``, and a refusal past ``time_budget``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from tqdm import tqdm

from synth.errors import SpecError
from synth.law.backstepping import DerivedLaw
from synth.progress import disabled
from synth.simulate import run as _run
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.cost import WARN_SECONDS, Cost, OverBudget, check_search_cost, check_search_horizon, duration
from synth.simulate.options import MAX_SAMPLES, SimulationOptions, check_sampling, sample_count, substeps
from synth.simulate.records import CaseResult
from synth.simulate.stiffness import Stiffness, case_stiffness
from synth.spec.model import Design
from synth.words import plural

MAX_SIMULATIONS = 60
TOLERANCE = 0.1
FACTOR = 4.0
CONFIRM = 1
RATIOS = (("zbar_over_rho", "zeta_filter = zbar/rho", "zbar", "rho"),
          ("delta_over_beta1", "delta/beta_1", "delta", "beta1"),
          ("eps_over_beta2", "zeta_track = eps/beta_2", "eps", "beta2"),
          ("e_over_beta", "e/beta", "e", "beta"))


@dataclass(frozen=True)
class FirstFailure:
    """Where a sampled run first broke a prescribed bound."""
    case: str
    agent: str | None
    signal: str | None
    time: float | None
    message: str


@dataclass(frozen=True)
class Probe:
    """One sample period tried: held in every case run, or the first case that broke."""
    sample_period: float
    holds: bool
    worst_ratio: float             # over the cases run (inf when a run stopped early)
    failure: FirstFailure | None
    simulations: int
    wall_time: float
    samples: int = 0               # controller samples of one simulation at this period


@dataclass(frozen=True)
class SamplePeriodResult:
    """The answer of :func:`find_sample_period`; ``sample_period`` is None when it refused."""
    design: str
    spec_digest: str
    cases: tuple[str, ...]
    precision: str
    horizon: float
    sample_period: float | None
    worst_ratio: float | None
    failing_period: float | None
    first_failure: FirstFailure | None
    confirmed: tuple[float, ...]       # periods at or below the answer that were run and held
    stiffness: tuple[Stiffness, ...]
    probes: tuple[Probe, ...] = field(repr=False)
    simulations: int = 0
    wall_time: float = 0.0
    refusal: str | None = None

    @property
    def exit_status(self) -> int:
        return 0 if self.refusal is None else 1

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict (no NaN/Inf: an unknown value is null)."""
        def num(v: float | None) -> float | None:
            return float(v) if v is not None and math.isfinite(v) else None

        def fail(f: FirstFailure | None) -> dict[str, Any] | None:
            return None if f is None else {"case": f.case, "agent": f.agent, "signal": f.signal,
                                           "time": num(f.time), "message": f.message}
        return {
            "design": self.design, "spec_digest": self.spec_digest, "cases": list(self.cases),
            "precision": self.precision, "horizon": self.horizon, "sample_period": num(self.sample_period),
            "worst_ratio": num(self.worst_ratio), "failing_period": num(self.failing_period),
            "first_failure": fail(self.first_failure), "confirmed": [float(c) for c in self.confirmed],
            "stiffness": [{"case": s.case, "max_abs_eigenvalue": num(s.max_abs_eigenvalue), "time": s.time,
                           "agent": s.agent, "state": s.state, "rk4_limit": num(s.rk4_limit)}
                          for s in self.stiffness],
            "probes": [{"sample_period": p.sample_period, "holds": p.holds, "worst_ratio": num(p.worst_ratio),
                        "samples": p.samples, "first_failure": fail(p.failure)} for p in self.probes],
            "simulations": self.simulations, "wall_time": round(self.wall_time, 3), "refusal": self.refusal}


def run_case(design: Design, law: DerivedLaw, options: SimulationOptions) -> CaseResult:
    """One case at one period (the search's only call into the simulator; tests replace it)."""
    return _run.simulate(design, law, options).cases[0]


def _worst(c: CaseResult) -> float:
    if c.failure is not None:
        return math.inf
    return max(max(getattr(a, r[0]) for r in RATIOS) for a in c.summary)


def _first_failure(c: CaseResult) -> FirstFailure:
    """The run's own failure, or else the earliest sample where a summarised ratio reached 1."""
    if c.failure is not None:
        f = c.failure
        return FirstFailure(c.case, f.agent, f.signal, float(f.time), f"{c.case}: {f.message}")
    tr = c.trajectory
    best: tuple[float, str, str] | None = None
    for i, a in enumerate(c.summary):
        for attr, label, num, den in RATIOS:
            if getattr(a, attr) < 1:
                continue
            with np.errstate(all="ignore"):
                r = np.abs(np.asarray(tr[num])[:, i] / np.asarray(tr[den]))
            hit = np.flatnonzero(~(r < 1))
            # The summary may come from every sample while the record is thinned: no row then.
            t = float(tr.t[hit[0]]) if hit.size else math.nan
            if best is None or (t < best[0]) or math.isnan(best[0]):
                best = (t, a.agent, label)
    assert best is not None            # called only for a case that is not ok
    t, agent, label = best
    when = f"at t = {t:.6g} s" if math.isfinite(t) else "between output samples"
    return FirstFailure(c.case, agent, label, t if math.isfinite(t) else None,
                        f"{c.case}: agent {agent} reaches |{label}| >= 1 {when}")


def _hint(stiff: tuple[Stiffness, ...], case: str | None) -> str:
    """Why short periods may still fail: the failing case's fastest eigenvalue and RK4's limit."""
    return "".join(f"; {s.case}'s fastest closed-loop eigenvalue is {s.max_abs_eigenvalue:.3g} 1/s at t = "
                   f"{s.time:.4g} s (agent {s.agent}, {s.state}): explicit RK4 would need Ts <= {s.rk4_limit:.2g} s"
                   for s in stiff if s.case == case)


# long: bracket, bisect and confirm share one probe log, budget and progress bar; a split is a follow-up.
def find_sample_period(design: Design, law: DerivedLaw, *, case: str = "all", precision: str = "double",
                       horizon: float | None = None, start: float | None = None,
                       min_period: float | None = None, max_simulations: int = MAX_SIMULATIONS,
                       tolerance: float = TOLERANCE, factor: float = FACTOR, confirm: int = CONFIRM,
                       quiet: bool = True, backend: LawBackend | None = None, time_budget: float | None = None,
                       report: Callable[[str], None] | None = None) -> SamplePeriodResult:
    """The largest sample period at which every funnel of every case holds, confirmed.

    Parameters
    ----------
    design : Design
        The spec at its order, with a ``simulation:`` section.
    law : DerivedLaw
        The law derived from ``design``, once; every simulation reuses it and one C build.
    case : str
        A case name, or ``"all"``.
    precision : {"double", "float"}
        The generated C's floating-point type.
    horizon : float, optional
        Overrides the spec's ``simulation.horizon``.
    start : float, optional
        The first period tried (default: 1 / the largest |lambda| along the trajectory).
    min_period : float, optional
        The smallest period tried (default: the horizon / the sample cap, at least 1e-6 s).
    max_simulations : int
        At most this many simulations (one case at one period each).
    tolerance : float
        Stop bisecting when failing / holding <= 1 + tolerance.
    factor : float
        The bracketing step (> 1).
    confirm : int
        Periods below the answer (answer / 2**(j/2), j = 1..confirm) that must hold too; a probe
        that held within 10 % of one counts for it.
    quiet : bool
        No progress bar.
    backend : LawBackend, optional
        The law backend (default: the generated C at ``precision``, built once).
    time_budget : float, optional
        Refuse (a result with ``refusal``) rather than start a simulation estimated longer than
        this many seconds; None: no refusal, a warning past ``WARN_SECONDS``.
    report : callable, optional
        Gets one line before each simulation (its samples and estimated time; unless ``quiet``) and every warning.

    Returns
    -------
    SamplePeriodResult
        ``refusal`` says why when no period could be confirmed (``exit_status`` 1).
    """
    if law.design is not design:
        raise ValueError("find_sample_period(): the law was derived from another design")
    if precision not in ("double", "float"):
        raise SpecError(f"unknown precision {precision!r}; use double or float", field="--precision")
    for name, v, ok in (("--max-simulations", max_simulations,
                         isinstance(max_simulations, int) and not isinstance(max_simulations, bool)
                         and max_simulations >= 1),
                        ("--tolerance", tolerance, math.isfinite(tolerance) and 0 < tolerance <= 1),
                        ("--factor", factor, math.isfinite(factor) and factor > 1 + tolerance),
                        ("--confirm", confirm, isinstance(confirm, int) and 0 <= confirm <= 10),
                        ("--time-budget", time_budget, time_budget is None or (math.isfinite(time_budget)
                                                                              and time_budget > 0))):
        if not ok:
            raise SpecError(f"invalid value {v!r}", field=name)
    check_search_horizon(horizon)
    (base := SimulationOptions(case=case, quiet=True, horizon=horizon)).check_design(design, command="sample-period")
    cases = base.cases_of(design)
    T = base.horizon_of(design)
    floor = T / MAX_SAMPLES              # the shortest period a simulation of T takes (its sample cap)
    lo_cap = max(1e-6, floor) if min_period is None else float(min_period)
    for name, val in (("--min-period", lo_cap), ("--start", start)):
        if val is not None and not (math.isfinite(val) and 0 < val <= T):
            raise SpecError(f"the period must be a positive number of seconds up to the horizon "
                            f"{T:g} s, not {val!r}", field=name)
    check_search_cost(T)
    try:
        check_sampling(lo_cap, T)        # else the first probe below the caps fails, naming an option
    except SpecError as exc:             # this command does not have (--sample-period)
        raise SpecError(exc.reason.replace("use a period of", "use a --min-period of"),
                        field="--min-period" if min_period is not None else "--horizon") from None
    lower = (f"lower --min-period (to as little as {floor:.3g} s, the horizon over {MAX_SAMPLES} samples) or widen "
             "the funnels" if lo_cap > floor * (1 + 1e-9) else
             f"widen the funnels, or shorten the horizon: at {lo_cap:.3g} s --min-period is as low as the "
             f"sample cap ({MAX_SAMPLES} samples) lets it go")
    wall = time.perf_counter()
    be = backend if backend is not None else CBackend(law, precision=precision)   # one build
    stiff = tuple(case_stiffness(law, c, T) for c in cases)
    probes: list[Probe] = []
    count = [0]
    order = list(cases)                  # the case that failed last is run first
    cost = Cost(agents=len(design.agents))
    say = report if report is not None else (lambda line: None)

    def result(ts: float | None, worst: float | None, fail_ts: float | None, ff: FirstFailure | None,
               confirmed: tuple[float, ...], refusal: str | None) -> SamplePeriodResult:
        return SamplePeriodResult(design=design.name, spec_digest=design.digest, cases=tuple(cases),
                                  precision=precision, horizon=T, sample_period=ts, worst_ratio=worst,
                                  failing_period=fail_ts, first_failure=ff, confirmed=confirmed, stiffness=stiff,
                                  probes=tuple(probes), simulations=count[0],
                                  wall_time=time.perf_counter() - wall, refusal=refusal)

    try:
        with tqdm(total=max_simulations, disable=disabled(quiet), unit="sim", desc="sample period", leave=False) as bar:
            def probe(ts: float) -> Probe | None:
                """Run every case at ts (stopping at the first that breaks); None past the budget."""
                t0 = time.perf_counter()
                worst, n = 0.0, 0
                K, m = sample_count(ts, T), substeps(ts)
                for c in list(order):
                    if count[0] >= max_simulations:
                        return None
                    est, how = cost.estimate(K, m)
                    line = (f"{c} at Ts = {ts:.4g} s: {K} samples ({m} plant substep{'s' if m > 1 else ''} each), "
                            f"about {duration(est)} ({how})")
                    if time_budget is not None and est > time_budget:
                        raise OverBudget(f"the next simulation, {line}, would pass the time budget of "
                                          f"{duration(time_budget)} (--time-budget); shorten --horizon (now {T:g} s) "
                                          "or raise --time-budget")
                    if est > WARN_SECONDS:
                        say(f"warning: {line}; a shorter --horizon (now {T:g} s) shortens every simulation")
                    elif not quiet:
                        say(line)
                    bar.set_postfix_str(f"Ts={ts:.3g} {c}")
                    with tqdm(total=T, disable=disabled(quiet), unit="s", desc=f"{c} Ts={ts:.3g}", leave=False,
                              position=1, bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated "
                                                     "[{elapsed}<{remaining}]") as sim_bar:
                        def advance(t: float) -> None:
                            sim_bar.update(min(t, sim_bar.total) - sim_bar.n)
                        opts = SimulationOptions(case=c, quiet=True, horizon=T, sample_period=ts, backend=be,
                                                 progress=advance)
                        t1 = time.perf_counter()
                        r = run_case(design, law, opts)
                        cost.measured(r, m, time.perf_counter() - t1)
                    count[0] += 1
                    n += 1
                    bar.update(1)
                    worst = max(worst, _worst(r))
                    if not r.ok:
                        order.sort(key=lambda k: k != c)          # stable: c first, the rest as they were
                        probes.append(Probe(ts, False, worst, _first_failure(r), n, time.perf_counter() - t0, K))
                        return probes[-1]
                probes.append(Probe(ts, True, worst, None, n, time.perf_counter() - t0, K))
                return probes[-1]

            lam = max(s.max_abs_eigenvalue for s in stiff)
            ts = min(max(start if start is not None else (1.0 / lam if lam > 0 else T / 10), lo_cap), T)
            good: Probe | None = None
            bad: Probe | None = None
            budget = f"the simulation budget (--max-simulations {max_simulations}) ran out"
            # 1. bracket
            while good is None or bad is None:
                p = probe(ts)
                if p is None:
                    return result(None, None, bad.sample_period if bad else None, bad.failure if bad else None,
                                  (), f"{budget} while bracketing at Ts = {ts:.3g} s; raise it")
                if p.holds:
                    good = p
                    if bad is None:
                        if ts >= T:
                            break                    # holds up to the horizon: nothing fails
                        ts = min(ts * factor, T)
                else:
                    bad = p
                    if good is None:
                        if ts <= lo_cap:
                            return result(None, None, ts, p.failure, (),
                                          f"no period down to the minimum {lo_cap:.3g} s holds "
                                          f"(at {ts:.3g} s: {p.failure.message if p.failure else 'broken'})"
                                          f"{_hint(stiff, p.failure.case if p.failure else None)}; {lower}")
                        ts = max(ts / factor, lo_cap)
            assert good is not None
            # 2. bisect on a log scale
            while bad is not None and bad.sample_period / good.sample_period > 1 + tolerance:
                mid = math.sqrt(good.sample_period * bad.sample_period)
                p = probe(mid)
                if p is None:
                    return result(None, None, bad.sample_period, bad.failure, (),
                                  f"{budget} while bisecting between {good.sample_period:.3g} s (holds) and "
                                  f"{bad.sample_period:.3g} s (fails); raise it or --tolerance")
                if p.holds:
                    good = p
                else:
                    bad = p
            # 3. confirm below the answer: a failure there means holding is not monotone here.
            answer = good.sample_period
            held = sorted({q.sample_period for q in probes if q.holds and q.sample_period <= answer}, reverse=True)
            confirmed = [answer]
            for j in range(1, confirm + 1):
                ts = answer / 2 ** (j / 2)
                if ts < lo_cap:
                    break
                near = [h for h in held if abs(h / ts - 1) <= 0.1]
                if near:
                    confirmed.append(near[0])
                    continue
                p = probe(ts)
                if p is None:
                    return result(None, None, bad.sample_period if bad else None, bad.failure if bad else None,
                                  tuple(confirmed), f"{budget} while confirming {answer:.3g} s; raise it")
                if not p.holds:
                    return result(None, None, bad.sample_period if bad else None, p.failure, tuple(confirmed),
                                  f"{answer:.3g} s held but the shorter {ts:.3g} s fails "
                                  f"({p.failure.message if p.failure else 'broken'}): holding is not monotone "
                                  "in Ts here, so no safe period is reported")
                confirmed.append(ts)
    except OverBudget as exc:
        failed = sorted((q for q in probes if not q.holds), key=lambda q: q.sample_period)
        return result(None, None, failed[0].sample_period if failed else None,
                      failed[0].failure if failed else None, (), str(exc))
    return result(answer, good.worst_ratio, bad.sample_period if bad else None,
                  bad.failure if bad else None, tuple(confirmed), None)


def format_sample_period(r: SamplePeriodResult) -> str:
    """The human-readable account printed by ``synth sample-period``."""
    lines = []
    if r.sample_period is not None:
        lines.append(f"largest safe sample period: {r.sample_period:.4g} s ({1 / r.sample_period:.4g} Hz), "
                     f"worst ratio {r.worst_ratio:.4f} ({', '.join(r.cases)}, {r.precision}, {r.horizon:g} s)")
        lines.append("  confirmed at " + ", ".join(f"{c:.4g}" for c in r.confirmed) + " s")
    else:
        lines.append(f"no safe sample period confirmed: {r.refusal}")
    if r.failing_period is not None and r.first_failure is not None:
        f = r.first_failure
        lines.append(f"fails at {r.failing_period:.4g} s: first {f.message}")
    for s in r.stiffness:
        lines.append(f"  {s.case}: fastest closed-loop eigenvalue |lambda| = {s.max_abs_eigenvalue:.4g} 1/s at "
                     f"t = {s.time:.4g} s (agent {s.agent}, {s.state}); explicit RK4 needs "
                     f"Ts <= 2.8/|lambda| = {s.rk4_limit:.3g} s")
    lines.append(f"{plural(r.simulations, 'simulation')} in {r.wall_time:.1f} s")
    return "\n".join(lines) + "\n"
