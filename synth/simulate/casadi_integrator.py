"""CasADi's own integrators (CVODES, IDAS) on the all-CasADi closed loop: the whole horizon in C.

``casadi.integrator`` steps the closed loop's SX right-hand side with its exact Jacobian inside
SUNDIALS, without Python per step: on the paper's loop it integrates 10 to 100 times faster
than scipy's Radau (benchmarks/simulate.py). It is an option, not the default, because:

* it integrates the derived CasADi law, not the generated C (the scipy methods call the C);
* it hands back the states on the output grid only, so the checks run there: a funnel left
  between two grid points is located at the grid point after it (Radau: at the step), and
  the summary's peaks are taken on the grid (Radau's also at every solver step);
* its step limit counts per output interval (SUNDIALS' ``max_num_steps``);
* restarted in the middle of the horizon it can fail where one call succeeds (case 1 of the
  paper restarted every 2 s failed the error test near t = 6 s), so only a failure splits it.

The horizon is one integrator call; a call that fails is halved and each half integrated again
from the last state kept, so that a failure keeps the trajectory up to the output point before it.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from synth.simulate.closed_loop import ClosedLoop
from synth.simulate.records import Failure, Run, SolverStats
from synth.simulate.rhs import Buffered

PLUGINS = {"CVODES": "cvodes", "IDAS": "idas"}


def _integrator(cl: ClosedLoop, plugin: str, t0: float, ts: np.ndarray, rtol: float, atol: float,
                max_steps: int) -> ca.Function:
    t = ca.SX.sym("t")
    s = ca.SX.sym("s", cl.layout.size)
    return ca.integrator("cl", PLUGINS[plugin], {"t": t, "x": s, "ode": cl.rhs(t, s)}, float(t0), list(ts),
                         {"abstol": atol, "reltol": rtol, "max_num_steps": int(max_steps),
                          "show_eval_warnings": False})


def _edge(mon: Buffered, t: float, y: np.ndarray) -> tuple[float, int, str]:
    mon.args[0][0] = t
    mon.args[1][:] = y
    mon()
    zf, zt = (np.where(np.isfinite(v), np.abs(v), np.inf) for v in mon.res)
    i_f, i_t = int(np.argmax(zf)), int(np.argmax(zt))
    if zf[i_f] >= zt[i_t]:
        return float(zf[i_f]), i_f, "zeta_filter = zbar/rho"
    return float(zt[i_t]), i_t, "zeta_track = eps/beta_2"


def integrate_casadi(cl: ClosedLoop, names, t_end: float, grid: np.ndarray, *, rtol: float, atol: float,
                     method: str = "CVODES", max_steps: int = 50_000) -> Run:
    """Integrate the all-CasADi closed loop over ``grid`` with CasADi's ``method``, checking the
    funnels at every grid point; the run stops at the first failure with its agent and time."""
    wall = time.perf_counter()
    mon = Buffered(cl.monitor)
    ts, ys = [0.0], [cl.x0.copy()]
    counts = {"nfevals": 0, "n_call_jacF": 0, "nlinsetups": 0, "nsteps": 0}

    def keep(pts) -> Failure | None:
        for tb, x in pts:
            if not np.all(np.isfinite(x)):
                return Failure("non-finite state", names[0], float(tb), "state", f"non-finite state at t = {tb:.6g} s")
            v, i, sig = _edge(mon, tb, x)
            ts.append(float(tb))
            ys.append(np.array(x, dtype=float))
            if not v < 1:
                return Failure("funnel left", names[i], float(tb), sig,
                               f"a performance funnel was left at t = {tb:.6g} s: agent {names[i]}, |{sig}| = {v:.6g}")
        return None

    def span(k0: int, k1: int) -> Failure | None:
        """Integrate from grid[k0] (the last state kept) through grid[k0+1..k1]; a failing span is
        halved, so a failure is located at one output interval with about 2 log2(points) calls."""
        F = _integrator(cl, method, grid[k0], grid[k0 + 1:k1 + 1], rtol, atol, max_steps)
        try:
            X = np.asarray(F(x0=ys[-1])["xf"]).reshape(cl.layout.size, -1)
        except RuntimeError as exc:
            if k1 - k0 > 1:
                mid = (k0 + k1) // 2
                return span(k0, mid) or span(mid, k1)
            why = str(exc).strip().splitlines()[-1][-160:]
            v, i, sig = _edge(mon, ts[-1], ys[-1])
            kind = "funnel left" if v > 0.999 else "step size collapse"
            return Failure(kind, names[i], float(grid[k1]), sig,
                           f"{method} failed between t = {ts[-1]:.6g} s and {grid[k1]:.6g} s ({why}); nearest "
                           f"its funnel edge at t = {ts[-1]:.6g} s: agent {names[i]}, |{sig}| = {v:.6g}")
        st = F.stats()
        for key in counts:
            counts[key] += int(st.get(key, 0) or 0)
        return keep(zip(grid[k0 + 1:k1 + 1], X.T))

    failure = span(0, len(grid) - 1) if len(grid) > 1 else None
    stats = SolverStats(method=method, nfev=counts["nfevals"], njev=counts["n_call_jacF"],
                        nlu=counts["nlinsetups"], steps=counts["nsteps"], wall_time=time.perf_counter() - wall)
    return Run(t=np.array(ts), y=np.array(ys), on_grid=np.ones(len(ts), dtype=bool), stats=stats,
               failure=failure)
