"""CasADi's own integrators (CVODES, IDAS) on the all-CasADi closed loop: the whole horizon in C.

``casadi.integrator`` steps the closed loop's SX right-hand side with its exact Jacobian inside
SUNDIALS, without Python per step: on the paper's loop it integrates 10 to 100 times faster
than scipy's Radau (benchmarks/simulate.py). It is an option, not the default, because:

* it integrates the derived CasADi law, not the generated C (the scipy methods call the C);
* it hands back the states on the output grid only, so the checks run there: a funnel left
  between two grid points is located at the grid point after it (Radau: at the step), and
  the summary's peaks are taken on the grid (Radau's also at every solver step);
* its step limit counts per output interval (SUNDIALS' ``max_num_steps``);
* it is less robust on this loop: at the default tolerances CVODES and IDAS both fail the
  paper's case 1 (the error test fails repeatedly near t = 6 s, after the Nussbaum burst of
  |u| = 3.5e10 at 0.8 s), which Radau integrates and which holds.

The horizon is integrated in blocks of output points; a block that fails is integrated again
point by point, so that a failure keeps the trajectory up to the last grid point before it.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from synth.simulate.closed_loop import ClosedLoop
from synth.simulate.records import Failure, Run, SolverStats
from synth.simulate.rhs import Buffered

PLUGINS = {"CVODES": "cvodes", "IDAS": "idas"}
BLOCK = 200                 # output points per integrator call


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


# long: one loop over blocks of the output grid, each block's failure located point by point.
def integrate_casadi(cl: ClosedLoop, names, t_end: float, grid: np.ndarray, *, rtol: float, atol: float,
                     method: str = "CVODES", max_steps: int = 50_000) -> Run:
    """Integrate the all-CasADi closed loop over ``grid`` with CasADi's ``method``, checking the
    funnels at every grid point; the run stops at the first failure with its agent and time."""
    wall = time.perf_counter()
    mon = Buffered(cl.monitor)
    ts, ys = [0.0], [cl.x0.copy()]
    failure: Failure | None = None
    counts = {"nfevals": 0, "n_call_jacF": 0, "nlinsetups": 0, "nsteps": 0}

    def add(F: ca.Function) -> None:
        st = F.stats()
        for k in counts:
            counts[k] += int(st.get(k, 0) or 0)

    k = 0
    while k < len(grid) - 1 and failure is None:
        block = grid[k + 1:k + 1 + BLOCK]
        F = _integrator(cl, method, grid[k], block, rtol, atol, max_steps)
        try:
            X = np.asarray(F(x0=ys[-1])["xf"]).reshape(cl.layout.size, -1)
            add(F)
            pts = list(zip(block, X.T))
        except RuntimeError:
            pts = []
            for tb in block:                 # again point by point, to keep what was reached
                G = _integrator(cl, method, ts[-1], np.array([tb]), rtol, atol, max_steps)
                try:
                    x = np.asarray(G(x0=ys[-1] if not pts else pts[-1][1])["xf"]).ravel()
                except RuntimeError as exc:
                    why = str(exc).strip().splitlines()[-1][-160:]
                    v, i, sig = _edge(mon, pts[-1][0] if pts else ts[-1], pts[-1][1] if pts else ys[-1])
                    t_last = float(pts[-1][0] if pts else ts[-1])
                    kind = "funnel left" if v > 0.999 else "step size collapse"
                    failure = Failure(kind, names[i], float(tb), sig,
                                      f"{method} failed between t = {t_last:.6g} s and {tb:.6g} s ({why}); "
                                      f"nearest its funnel edge at t = {t_last:.6g} s: agent {names[i]}, "
                                      f"|{sig}| = {v:.6g}")
                    break
                add(G)
                pts.append((tb, x))
        for tb, x in pts:
            if not np.all(np.isfinite(x)):
                failure = Failure("non-finite state", names[0], float(tb), "state",
                                  f"non-finite state at t = {tb:.6g} s")
                break
            v, i, sig = _edge(mon, tb, x)
            ts.append(float(tb))
            ys.append(np.array(x, dtype=float))
            if not v < 1:
                failure = Failure("funnel left", names[i], float(tb), sig,
                                  f"a performance funnel was left at t = {tb:.6g} s: agent {names[i]}, "
                                  f"|{sig}| = {v:.6g}")
                break
        k += len(block)
    stats = SolverStats(method=method, nfev=counts["nfevals"], njev=counts["n_call_jacF"],
                        nlu=counts["nlinsetups"], steps=counts["nsteps"], wall_time=time.perf_counter() - wall)
    return Run(t=np.array(ts), y=np.array(ys), on_grid=np.ones(len(ts), dtype=bool), stats=stats,
               failure=failure)
