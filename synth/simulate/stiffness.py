"""The fastest closed-loop eigenvalue along a case's continuous-time run: where a sample-period
search starts, and why short periods may still fail (explicit RK4's step limit there)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synth.law.backstepping import DerivedLaw
from synth.simulate import run as _run
from synth.simulate.closed_loop import build_closed_loop, state_label

RK4_REAL_LIMIT = 2.785     # classical RK4 is stable for h |lambda| <= 2.785 on the negative real axis


@dataclass(frozen=True)
class Stiffness:
    """The fastest closed-loop eigenvalue along one case's continuous-time trajectory."""
    case: str
    max_abs_eigenvalue: float      # 1/s
    time: float                    # s, where it peaks
    agent: str                     # the agent whose state dominates its eigenvector
    state: str                     # that state's label (x1, yhat', thhat[0], chi, ...)
    rk4_limit: float               # 2.785 / |lambda|: explicit RK4's step limit there (s)


def case_stiffness(law: DerivedLaw, case: str, horizon: float, *, max_points: int = 400) -> Stiffness:
    """The largest |eigenvalue| of the closed loop's Jacobian along the continuous-time run.

    Parameters
    ----------
    law : DerivedLaw
        The derived law (its design has a ``simulation:`` section with ``case``).
    case : str
        The simulation case.
    horizon : float
        How far to integrate (s).
    max_points : int
        At most this many trajectory points are examined (evenly spaced in step index).

    Returns
    -------
    Stiffness
        The peak |lambda|, its time, the dominant agent and state, and 2.785/|lambda|.
    """
    cl = build_closed_loop(law, case)
    names = tuple(a.name for a in law.design.agents)
    grid = np.linspace(0.0, horizon, 201)

    def rhs(t: float, s: np.ndarray) -> np.ndarray:
        return np.asarray(cl.rhs(t, s)).ravel()
    run = _run.integrate(cl, rhs, names, horizon, grid, rtol=1e-6, atol=1e-8)
    idx = np.unique(np.linspace(0, len(run.t) - 1, min(max_points, len(run.t))).astype(int))
    best = (-1.0, 0.0, 0)
    for k in idx:
        J = np.asarray(cl.jac(float(run.t[k]), run.y[k]).full())
        if not np.all(np.isfinite(J)):
            continue
        w, v = np.linalg.eig(J)
        j = int(np.argmax(np.abs(w)))
        if abs(w[j]) > best[0]:
            best = (float(abs(w[j])), float(run.t[k]), int(np.argmax(np.abs(v[:, j]))))
    lam, t, k = best
    i, label = state_label(cl.layout, k)
    return Stiffness(case=case, max_abs_eigenvalue=lam, time=t, agent=names[i], state=label,
                     rk4_limit=RK4_REAL_LIMIT / lam if lam > 0 else math.inf)
