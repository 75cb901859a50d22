"""The closed-loop integrator: N plants, N filters and N controllers over the horizon.

The loop is stiff (the Nussbaum gain N(chi) = exp(chi^2) sin(pi chi/2) and the PPC
transform ln((1+zeta)/(1-zeta)) both steepen sharply), so it is integrated implicitly with the
closed loop's exact Jacobian from :mod:`synth.closed_loop`: by default SUNDIALS' CVODE in a
compiled loop (:mod:`synth.simulate.continuous` chooses), else a scipy method (Radau; BDF and
LSODA also work). scipy's solver is stepped by hand (the same ``OdeSolver`` classes that
``solve_ivp`` drives) so that every accepted step can be checked, as the compiled loop checks its own:
a non-finite state, a funnel left (|zeta| >= 1, where the law is undefined) or a collapsed
step stops the run with the agent, the time and the signal, keeping the trajectory so far.

Backends: with ``backend="c"`` the filter inputs nu_i and the control inputs u_i (and
chi_i', thhat_i') come from the generated C through the generated wrapper, both inside the
right-hand side and at the output times; the Jacobian always comes from CasADi (the C has
none). With ``backend="casadi"`` everything is the derived CasADi law, which is the
reference the C is tested against.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from synth.analysis.bounds import guaranteed_bounds
from synth.compose import network_words
from synth.law.backstepping import DerivedLaw
from synth.simulate import figure_pool, sampled_c
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.attribution import name_step_funnel
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.continuous import ContinuousRuns
from synth.simulate.figure_marks import marks_of
from synth.simulate.figure_pool import FigurePool
from synth.simulate.integrator import DENSE_LIMIT, integrate
from synth.simulate.lags import lag_table, one_clock
from synth.simulate.networked import integrate_networked
from synth.simulate.options import SimulationOptions, check_backend, sample_count
from synth.simulate.records import CaseResult, SimulationResult, Trajectory
from synth.simulate.results import kept_cases, run_identity, write_results
from synth.simulate.rhs import BackendRhs, CasadiRhs
from synth.simulate.sampled import integrate_sampled
from synth.simulate.saturation import saturation_note
from synth.simulate.setup_warnings import delay_warnings
from synth.simulate.signals import summarize, trajectory_signals, with_chattering, with_saturation
from synth.simulate.trigger_loop import compiled_trigger, integrate_triggered
from synth.spec.model import Design
from synth.spec.paper import is_paper

__all__ = ["DENSE_LIMIT", "BackendRhs", "CasadiRhs", "integrate", "make_backend", "simulate", "summarize",
           "trajectory_signals"]

# The old name, which benchmarks/simulate.py imports from here.
_BackendRhs = BackendRhs


def make_backend(name: str | LawBackend, law: DerivedLaw, **options: Any) -> LawBackend | None:
    """``"casadi"`` (None: the vectorised CasADi closed loop), ``"c"`` (the generated C) or an
    object implementing the backend protocol."""
    if not isinstance(name, str):
        return name
    check_backend(name)
    if name == "casadi":
        return None
    return CBackend(law, **options)


def _networked(design, law, cl, be, names, T: float, Ts: float, grid, net, o: SimulationOptions, cname: str,
               summarize_rows):
    """A sampled run with a network: on one clock, the compiled loop with the network's lag
    table; with own periods or offsets (or the Python loop asked for), the event loop."""
    be_c = be if be is not None else make_backend("c", law)
    compiled = o.sampled_loop == "compiled" and sampled_c.supports(be_c, None)
    # a trigger alone: the compiled loop asks the senders' C at each sample (synth.simulate.trigger_loop)
    if compiled and compiled_trigger(net, Ts):
        return integrate_triggered(design, law, cl, be_c, names, T, Ts, grid, net, quiet=o.quiet, desc=cname,
                                   progress=o.progress, summarize_rows=summarize_rows)
    # a trigger with delay, loss etc. decides on the sender's C: the event loop (the lag table is fixed in advance)
    if compiled and one_clock(net, Ts) and not net.triggered:
        K = sample_count(Ts, T)
        lags, stats = lag_table(net, Ts, K, [tuple(a.neighbors) for a in law.agents],
                                [bool(a.y0_input) for a in law.agents], names)
        run = integrate_sampled(design, law, cl, be_c, names, T, Ts, grid, quiet=o.quiet, desc=cname,
                                loop="compiled", progress=o.progress, summarize_rows=summarize_rows, lags=lags)
        return run, stats
    return integrate_networked(law, cl, be_c, names, T, Ts, grid, net, quiet=o.quiet, desc=cname,
                               summarize_rows=summarize_rows)


def funnels_held(summary, failure) -> dict[str, bool]:
    """Per agent: the run went through its horizon and the agent's prescribed funnels (|zbar|/rho
    and |eps|/beta_2) stayed below 1 (a triggered run's summary reports it beside the packets)."""
    return {r.agent: bool(failure is None and r.zbar_over_rho < 1 and r.eps_over_beta2 < 1) for r in summary}


def _warn(o: SimulationOptions, message: str) -> None:
    """A warning through the options' ``on_warning`` (the CLI's one line), else Python's warnings."""
    if o.on_warning is not None:
        o.on_warning(message)
    else:
        warnings.warn(message, UserWarning, stacklevel=3)


# long: a numpy docstring
def simulate(design: Design, law: DerivedLaw, options: SimulationOptions) -> SimulationResult:
    """Simulate the closed loop of the cases ``options.case`` of the spec's ``simulation:``.

    The stage function: it takes the design, the one law derived from it, and options that
    were validated when they were made. :func:`synth.simulate.simulate` is the public entry
    point that also takes a spec path and keyword options.

    Parameters
    ----------
    design : Design
        The spec at its order, with a ``simulation:`` section.
    law : DerivedLaw
        The law derived from ``design`` (its C package is rendered from it, not re-derived).
    options : SimulationOptions
        Case, solver, backend, sample period, horizon and output folder.

    Returns
    -------
    SimulationResult
        ``result.exit_status`` is non-zero when a prescribed bound is broken or a run failed.
    """
    if options.out is None or not options.figures or not figure_pool.usable():
        return _simulate(design, law, options, None)
    with FigurePool() as pool:      # closed (its workers ended) on any way out
        return _simulate(design, law, options, pool)


# long: one dispatch per case over the four integrators (networked, sampled, casadi, scipy)
def _simulate(design: Design, law: DerivedLaw, options: SimulationOptions, pool: FigurePool | None
              ) -> SimulationResult:
    """:func:`simulate`, each case's figures handed to ``pool`` when its numbers are complete."""
    if law.design is not design:
        raise ValueError("simulate(): the law was derived from another design")
    o = options
    o.check_design(design)
    names = tuple(a.name for a in design.agents)
    cases = o.cases_of(design)
    bounds = guaranteed_bounds(design)
    be = make_backend(o.backend, law, **dict(o.backend_options))
    be_name = o.backend if isinstance(o.backend, str) else getattr(o.backend, "name", "custom")
    T = o.horizon_of(design)
    dt = float(o.dt_out if o.dt_out is not None else T / 2000)
    grid = np.linspace(0.0, T, int(round(T / dt)) + 1)
    # Refused before any work when out holds other cases of another kind of run (results.kept_cases).
    kept = () if o.out is None else tuple(kept_cases(o.out, run_identity(
        design.name, design.digest, design.n, o.sample_period), cases))
    if pool is not None:
        pool.warm()
    results = []
    continuous = ContinuousRuns(o, lambda m: _warn(o, m))
    for cname in cases:
        cl = build_closed_loop(law, cname)
        Ts = o.sample_period
        net = o.network_of(design) if Ts is not None else None
        network_stats = None
        if net is not None and Ts is not None and not net.is_ideal(float(Ts)):
            # measurement noise with a network: refused by o.check_design (synth.compose)
            for line in delay_warnings(net, T, names):
                _warn(o, f"{cname}: {line}")
            run, network_stats = _networked(design, law, cl, be, names, T, float(Ts), grid, net, o, cname,
                                            lambda t, y: summarize(
                                                names, trajectory_signals(design, law, cl, bounds, t, y, be), t))
            network_stats = {"model": network_words(net, float(Ts), names), **network_stats}
        elif o.sample_period is not None:
            run = integrate_sampled(
                design, law, cl, be, names, T, float(o.sample_period), grid, quiet=o.quiet, desc=cname,
                noise=o.measurement_noise, loop=o.sampled_loop, progress=o.progress,
                summarize_rows=lambda t, y: summarize(
                    names, trajectory_signals(design, law, cl, bounds, t, y, be), t))
        else:
            run = continuous.run(cl, law, be, names, T, grid, cname)
        sig = trajectory_signals(design, law, cl, bounds, run.t, run.y, be, law_signals=run.law_signals)
        traj = Trajectory(t=run.t, on_grid=run.on_grid, signals=sig)
        # A thinned sampled run brings its own summary, taken at every sample.
        summary = run.summary if run.summary is not None else summarize(names, sig, run.t)
        summary = with_saturation(with_chattering(summary, run.t, sig["u"]), run.t)
        failure = saturation_note(name_step_funnel(design, run.failure, traj), run.t, sig, names, design.u_limits)
        if network_stats is not None and net is not None and net.triggered:
            network_stats["held"] = funnels_held(summary, failure)
        results.append(CaseResult(case=cname, backend=be_name, stats=run.stats, failure=failure,
                                  trajectory=traj, summary=summary, network=network_stats))
        if pool is not None:
            pool.submit(results[-1], names, is_paper(design.name), marks_of(design))
    result = SimulationResult(design=design.name, agents=names, bounds=bounds, cases=tuple(results),
                              sample_period=o.sample_period, out=o.out, spec_digest=design.digest,
                              order=design.n, kept=kept, u_limited=design.has_u_max)
    if o.out is not None:
        write_results(result, o.out, figures=o.figures, design=design, mcap=o.mcap,
                      drawn=None if pool is None else pool.collect)
    return result
