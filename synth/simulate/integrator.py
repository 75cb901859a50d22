"""The integrator: an implicit scipy solver stepped by hand, every accepted step checked
(non-finite states, funnels left, collapsed steps, a step limit), failures located."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import casadi as ca
import numpy as np
from tqdm import tqdm

from synth.progress import disabled
from synth.simulate.closed_loop import ClosedLoop, state_label
from synth.simulate.options import MAX_STEPS, check_method
from synth.simulate.records import Failure, Run, SolverStats
from synth.simulate.rhs import Buffered, Jacobian, NonFinite
from synth.status import DESCRIPTIONS, NONFINITE_OUTPUT, PERFORMANCE_VIOLATED

DENSE_LIMIT = 200          # states; above this the Jacobian is handed to scipy as sparse
PILOT_STEPS = 200          # steps after which the step limit is checked against the horizon
PILOT_MARGIN = 4.0         # warn when the projection passes the limit by this factor


class StepLimitWarning(UserWarning):
    """The horizon needs more solver steps than the step limit allows, at the rate so far."""


def step_limit_warning(steps: int, t: float, t_end: float, max_steps: int) -> str | None:
    """The warning when ``steps`` steps over [0, t] project past ``max_steps`` for [0, t_end].

    The rate is that of the steps so far, which over-counts a stiff start: the warning is
    given only when the projection passes the limit ``PILOT_MARGIN`` times over (the paper's
    20 s take 1435 steps; its first 200 span 0.5 s, a projection of 8000 for 20 s)."""
    if t <= 0 or steps < 1:
        return None
    need = steps / t * t_end
    if need <= PILOT_MARGIN * max_steps:
        return None
    reach = t * max_steps / steps
    return (f"the horizon of {t_end:g} s needs about {need:.2g} solver steps at the rate of the first {steps} "
            f"({steps / t:.3g} steps per simulated second), beyond the step limit of {max_steps}: the run will "
            f"stop near t = {reach:.3g} s; shorten the horizon (--horizon) or raise the limit (--max-steps)")


def _edge(cl: ClosedLoop, t: float, s: np.ndarray) -> float:
    """max over agents of |zeta_filter| and |zeta_track| (inf when not finite)."""
    v = np.abs(np.concatenate([np.asarray(z).ravel() for z in cl.monitor(t, s)]))
    return float(np.max(np.where(np.isfinite(v), v, np.inf)))


def _fast_solves(solver) -> None:
    """Radau's and BDF's dense LU solves straight through LAPACK's getrs.

    scipy's ``lu_solve`` checks its arguments for NaN and goes through a batching wrapper on
    each of the ~20 000 solves of a case, which cost 4x the solve itself at these sizes. The
    factorisation (``lu_factor``, getrf) is scipy's own, and getrs is the routine ``lu_solve``
    calls, so the numbers are the same to the last bit."""
    if not hasattr(solver, "solve_lu") or not isinstance(getattr(solver, "J", None), np.ndarray):
        return
    from scipy.linalg import get_lapack_funcs  # here: a run by CVODE does not pay its import

    getrs = {np.dtype(np.float64): get_lapack_funcs("getrs", (np.zeros(1),)),
             np.dtype(np.complex128): get_lapack_funcs("getrs", (np.zeros(1, dtype=complex),))}

    def solve_lu(LU, b):
        lu, piv = LU
        x, info = getrs[lu.dtype](lu, piv, b, overwrite_b=True)
        if info != 0:
            raise ValueError(f"illegal value in argument {-info} of getrs")
        return x

    solver.solve_lu = solve_lu


def _funnel_failure(cl: ClosedLoop, names, t: float, s: np.ndarray, kind: str, prefix: str) -> Failure:
    zf, zt = (np.abs(np.asarray(v).ravel()) for v in cl.monitor(t, s))
    zf = np.where(np.isfinite(zf), zf, np.inf)
    zt = np.where(np.isfinite(zt), zt, np.inf)
    i_f, i_t = int(np.argmax(zf)), int(np.argmax(zt))
    if zf[i_f] >= zt[i_t]:
        i, sig, v = i_f, "zeta_filter = zbar/rho", zf[i_f]
    else:
        i, sig, v = i_t, "zeta_track = eps/beta_2", zt[i_t]
    msg = f"{prefix} at t = {t:.6g} s: agent {names[i]}, |{sig}| = {v:.6g}"
    return Failure(kind=kind, agent=names[i], time=float(t), signal=sig, message=msg)


def _law_overflow(cl: ClosedLoop, names, t: float, y: np.ndarray, last, tail: str) -> Failure | None:
    """A "law overflow" failure when some agent's u (the law's command, before any actuator
    limit) is beyond double range at (t, y)."""
    with np.errstate(all="ignore"):
        u_last = np.abs(np.asarray(cl.signals(t, y)[7]).ravel())
    big = np.flatnonzero(~(u_last < 1e150))
    if not (big.size or (last is not None and last[1] == NONFINITE_OUTPUT)):
        return None
    i = int(big[0]) if big.size else last[0]
    chi_i = float(y[cl.layout.chi(i)])
    return Failure("law overflow", names[i], float(t), "u",
                   f"the control of agent {names[i]} overflowed at t = {t:.6g} s: |u| = {u_last[i]:.3g} "
                   f"with chi = {chi_i:.4g} (the Nussbaum gain exp(chi^2) leaves double range){tail}")


def _nonfinite_failure(cl: ClosedLoop, names, rhs: Callable, t: float, y: np.ndarray, what: str) -> Failure:
    """Why the right-hand side or the Jacobian is not finite at (t, y): an overflowing law,
    else the first state whose derivative (or Jacobian row) is not finite."""
    L = cl.layout
    last = getattr(rhs, "status", None)         # (agent, status) of the backend's last non-OK call
    failure = _law_overflow(cl, names, t, y, last, "")
    if failure is not None:
        return failure
    if last is not None:
        what_st = DESCRIPTIONS.get(last[1], f"status {last[1]}")
        return Failure("backend", names[last[0]], float(t), what_st,
                       f"the controller of agent {names[last[0]]} reported {what_st} at t = {t:.6g} s")
    with np.errstate(all="ignore"):
        f = np.asarray(rhs(t, y), dtype=float).ravel()
        bad = np.flatnonzero(~np.isfinite(f))
        if not bad.size:
            J = np.asarray(ca.DM(cl.jac(t, y)).full())
            bad = np.flatnonzero(~np.all(np.isfinite(J), axis=1))
    k = int(bad[0]) if bad.size else 0
    i, label = state_label(L, k)
    return Failure("non-finite derivative", names[i], float(t), f"d/dt {label}",
                   f"{what} of the closed loop is not finite at t = {t:.6g} s: agent {names[i]}, "
                   f"d/dt {label} (state[{k}]); check this agent's g and phi in this case, and its "
                   "initial conditions")


# long: the hand-stepped solver loop; every check of an accepted step updates the same run record (ts, ys, failure).
def integrate(cl: ClosedLoop, rhs: Callable, names, t_end: float, grid: np.ndarray, *,
              rtol: float, atol: float, method: str = "Radau", quiet: bool = True,
              desc: str = "", max_steps: int = MAX_STEPS,
              warn: Callable[[str], None] | None = None) -> Run:
    """Step an implicit scipy solver over [0, t_end], checking every accepted step.

    At most ``max_steps`` steps are taken: a loop that needs more (a funnel narrowed
    towards zero makes it ever stiffer) stops with a "step limit" failure instead of
    running for hours. After the first ``PILOT_STEPS`` steps the rate so far is projected
    over the horizon, and a run that cannot finish within the limit is said then, through
    ``warn`` (default: a :class:`StepLimitWarning`), not only when it stops."""
    check_method(method)
    size = cl.layout.size
    jac = Jacobian(cl, sparse=size > DENSE_LIMIT and method != "LSODA")
    mon = Buffered(cl.monitor)
    mon_t, mon_s = mon.args
    zf, zt = mon.res
    nfev = [0]
    njev = [0]

    def fun(t, s):
        nfev[0] += 1
        return rhs(t, s)

    def jfun(t, s):
        njev[0] += 1
        return jac(t, s)

    import scipy.integrate  # here: a run on another integrator does not import it (0.7 s)
    wall = time.perf_counter()
    ts, ys, og = [0.0], [cl.x0.copy()], [True]
    try:
        with np.errstate(all="ignore"):
            f0 = np.asarray(rhs(0.0, cl.x0.copy()), dtype=float)
        if not np.all(np.isfinite(f0)):
            # scipy would only say "array must not contain infs or NaNs"; say where instead.
            raise NonFinite(0.0, cl.x0.copy(), "the right-hand side")
        solver = getattr(scipy.integrate, method)(fun, 0.0, cl.x0.copy(), t_end, rtol=rtol, atol=atol, jac=jfun)
        _fast_solves(solver)
    except NonFinite as exc:
        stats = SolverStats(method=method, nfev=nfev[0], njev=njev[0], nlu=0, steps=0,
                            wall_time=time.perf_counter() - wall)
        return Run(t=np.array(ts), y=np.array(ys), on_grid=np.array(og), stats=stats,
                    failure=_nonfinite_failure(cl, names, rhs, exc.t, exc.s, exc.what))
    gi = 1                              # next grid point to fill (grid[0] = 0)
    failure = None
    steps = 0
    with tqdm(total=t_end, disable=disabled(quiet), unit="s", desc=desc or None, leave=False,
              bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]") as bar:
        while solver.status == "running":
            if steps >= max_steps:
                failure = _funnel_failure(
                    cl, names, solver.t, solver.y, "step limit",
                    f"stopped after {max_steps} solver steps, at t = {solver.t:.6g} s of {t_end:g} s (the "
                    f"loop grows stiff, e.g. a funnel narrowing towards 0; raise --max-steps or "
                    f"shorten the horizon); nearest its funnel edge")
                break
            t_old = solver.t
            try:
                msg = solver.step()
            except NonFinite as exc:
                failure = _nonfinite_failure(cl, names, rhs, exc.t, exc.s, exc.what)
                break
            if solver.status == "failed":
                failure = _funnel_failure(cl, names, solver.t, solver.y, "step size collapse",
                                          f"the solver's step size collapsed ({msg})")
                last = getattr(rhs, "status", None)     # the backend's last non-OK status
                overflow = _law_overflow(cl, names, solver.t, solver.y, last,
                                         "; the step size collapsed there")
                if overflow is not None:
                    failure = overflow
                elif _edge(cl, solver.t, solver.y) > 0.999 or (
                        last is not None and last[1] == PERFORMANCE_VIOLATED):
                    # The law's log blows up at the funnel's edge: that is why the step collapsed.
                    failure = _funnel_failure(cl, names, solver.t, solver.y, "funnel left",
                                              "a performance funnel was left (the step size "
                                              "collapsed at its edge)")
                break
            steps += 1
            t, y = solver.t, solver.y
            if steps == min(PILOT_STEPS, max_steps):
                note = step_limit_warning(steps, t, t_end, max_steps)
                if note is not None:
                    if warn is None:
                        warnings.warn(f"{desc + ': ' if desc else ''}{note}", StepLimitWarning, stacklevel=2)
                    else:
                        warn(f"{desc + ': ' if desc else ''}{note}")
            if not np.all(np.isfinite(y)):
                bad = int(np.flatnonzero(~np.isfinite(y))[0])
                i = int(np.searchsorted(np.asarray(cl.layout.offset), bad, side="right") - 1)
                failure = Failure("non-finite state", names[i], float(t), f"state[{bad}]",
                                  f"non-finite state at t = {t:.6g} s: agent {names[i]}, state[{bad}]")
                break
            if gi < len(grid) and grid[gi] <= t:
                dense = solver.dense_output()
                while gi < len(grid) and grid[gi] <= t:
                    if grid[gi] < t:
                        ts.append(float(grid[gi]))
                        ys.append(dense(grid[gi]))
                        og.append(True)
                    gi += 1
            ts.append(float(t))
            ys.append(y.copy())
            og.append(bool(gi > 0 and np.isclose(t, grid[gi - 1], rtol=0, atol=1e-12)))
            mon_t[0] = t
            mon_s[:] = y
            mon()
            if not (np.all(np.abs(zf) < 1) and np.all(np.abs(zt) < 1)):
                failure = _funnel_failure(cl, names, t, y, "funnel left", "a performance funnel was left")
                break
            bar.update(t - t_old)
    stats = SolverStats(method=method, nfev=nfev[0], njev=njev[0], nlu=int(solver.nlu),
                        steps=steps, wall_time=time.perf_counter() - wall)
    return Run(t=np.array(ts), y=np.array(ys), on_grid=np.array(og), stats=stats, failure=failure)
