"""The compiled CVODE loop (synth.simulate.cvode_c) as an integrator: the run it returns and its
failures, worded by the same functions as Radau's (synth.simulate.integrator), so that a failure
names the same agent, signal and kind whichever integrator found it."""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable

import numpy as np

from synth.simulate import integrator as radau
from synth.simulate.closed_loop import ClosedLoop, lifted_closed_loop
from synth.simulate.cvode_c import CvodeLoop, unsupported
from synth.simulate.records import Failure, Run, SolverStats
from synth.simulate.rhs import NetworkRhs, make_rhs

METHOD = "CVODE"


def compiled_loop(cl: ClosedLoop, law, backend, case: str) -> CvodeLoop | None:
    """The compiled loop of case ``case`` (``cl`` its closed loop), or None where it cannot run
    it (:func:`unsupported`)."""
    if unsupported(backend) is not None:
        return None
    rhs = make_rhs(cl, law, backend)
    if not isinstance(rhs, NetworkRhs):
        return None
    return CvodeLoop(cl, rhs, backend, lifted_closed_loop(law, case))


def _pilot(desc: str, steps: int, t_pilot: float, t_end: float, max_steps: int,
           warn: Callable[[str], None] | None) -> None:
    note = radau.step_limit_warning(steps, t_pilot, t_end, max_steps)
    if note is None:
        return
    text = f"{desc + ': ' if desc else ''}{note}"
    if warn is None:
        warnings.warn(text, radau.StepLimitWarning, stacklevel=3)
    else:
        warn(text)


# long: one branch per outcome code of the C loop, each worded as Radau's loop words it.
def _failure(cl: ClosedLoop, rhs: NetworkRhs, names, code: str, t_end: float, max_steps: int, t: float,
             y: np.ndarray, bad_t: float, bad_s: np.ndarray, msg: str) -> Failure | None:
    if code == "done":
        return None
    if code in ("funnel", "root"):
        return radau._funnel_failure(cl, names, t, y, "funnel left", "a performance funnel was left")
    if code == "step limit":
        return radau._funnel_failure(
            cl, names, t, y, "step limit",
            f"stopped after {max_steps} solver steps, at t = {t:.6g} s of {t_end:g} s (the "
            f"loop grows stiff, e.g. a funnel narrowing towards 0; raise --max-steps or "
            f"shorten the horizon); nearest its funnel edge")
    if code == "non-finite state":
        bad = int(np.flatnonzero(~np.isfinite(y))[0])
        i = int(np.searchsorted(np.asarray(cl.layout.offset), bad, side="right") - 1)
        return Failure("non-finite state", names[i], float(t), f"state[{bad}]",
                       f"non-finite state at t = {t:.6g} s: agent {names[i]}, state[{bad}]")
    if code == "jacobian":
        return radau._nonfinite_failure(cl, names, rhs, bad_t, bad_s, "the Jacobian")
    if code == "solver":
        failure = radau._funnel_failure(cl, names, t, y, "step size collapse",
                                        f"the solver's step size collapsed ({msg or 'CVODE failed'})")
        last = rhs.status
        overflow = radau._law_overflow(cl, names, t, y, last, "; the step size collapsed there")
        if overflow is not None:
            return overflow
        if radau._edge(cl, t, y) > 0.999 or (last is not None and last[1] == radau.PERFORMANCE_VIOLATED):
            return radau._funnel_failure(cl, names, t, y, "funnel left",
                                         "a performance funnel was left (the step size collapsed at its edge)")
        return failure
    raise RuntimeError(f"the compiled loop stopped with {code!r} ({msg})")


def integrate_cvode(loop: CvodeLoop, names, t_end: float, grid: np.ndarray, *, rtol: float, atol: float,
                    desc: str = "", max_steps: int = radau.MAX_STEPS,
                    warn: Callable[[str], None] | None = None) -> Run:
    """Integrate ``loop``'s case over [0, t_end] in C, every accepted step checked (as
    :func:`synth.simulate.integrator.integrate` checks Radau's)."""
    cl, rhs = loop.cl, loop.rhs
    wall = time.perf_counter()
    with np.errstate(all="ignore"):
        f0 = np.asarray(rhs(0.0, cl.x0.copy()), dtype=float)
    if not np.all(np.isfinite(f0)):
        stats = SolverStats(method=METHOD, nfev=1, njev=0, nlu=0, steps=0, wall_time=time.perf_counter() - wall)
        return Run(t=np.zeros(1), y=cl.x0.copy()[None, :], on_grid=np.ones(1, dtype=bool), stats=stats,
                   failure=radau._nonfinite_failure(cl, names, rhs, 0.0, cl.x0.copy(), "the right-hand side"))
    code, ts, ys, og, st, info, bad, msg = loop.run(t_end, grid, rtol, atol, max_steps)
    steps = int(st[0])
    if info[1] >= 0:
        _pilot(desc, min(radau.PILOT_STEPS, max_steps), float(info[1]), t_end, max_steps, warn)
    if int(st[6]) >= 0:
        rhs.status = (int(st[6]), int(st[7]))       # the C's last non-OK status, as NetworkRhs keeps it
    # the state of a failure: the last step kept (the non-finite one is not kept, as in Radau's loop)
    y_last = bad if code == "non-finite state" else ys[-1]
    t_last = float(info[0]) if code == "non-finite state" else float(ts[-1])
    failure = _failure(cl, rhs, names, code, t_end, max_steps, t_last, y_last, float(info[3]), bad, msg)
    stats = SolverStats(method=METHOD, nfev=int(st[1]), njev=int(st[2]), nlu=int(st[3]), steps=steps,
                        wall_time=time.perf_counter() - wall)
    return Run(t=ts, y=ys, on_grid=og, stats=stats, failure=failure, law_signals=loop.law_signals(ts, ys))
