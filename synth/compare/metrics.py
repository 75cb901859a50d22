"""The figures of one row of a comparison: one law on one case, from its simulated trajectory.

Every figure is a worst case over the agents, except ``ise``, which sums them. The tracking
error is the law's own, eps_i = x_{i,1} - yhat_i: the filter (and so yhat_i - y0) is the same
for every law, so eps is where the laws differ. u is the applied input (within u_max, 0 where
the law's status was not OK, as the C applies it); samples that are not finite are left out of
the integrals; the run's verdict says that it failed. ``ise`` and ``settle_s``
are None for a run that stopped before the horizon.
"""

from __future__ import annotations

import math

import numpy as np

from synth.simulate.records import CaseResult
from synth.spec.model import Design


def _finite(v: float) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _integral(t: np.ndarray, y: np.ndarray) -> float:
    keep = np.isfinite(y)
    t, y = t[keep], y[keep]
    # numpy < 2 has no trapezoid: the sum written out
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t))) if len(t) > 1 else float("nan")


def rms(t: np.ndarray, u: np.ndarray) -> float:
    """sqrt((1/T) int u^2 dt) over the finite samples (trapezoid on the stored, uneven rows)."""
    keep = np.isfinite(u)
    span = float(t[keep][-1] - t[keep][0]) if keep.sum() > 1 else 0.0
    return math.sqrt(_integral(t, u * u) / span) if span > 0 else float("nan")


def settle_time(t: np.ndarray, eps: np.ndarray, floor: float) -> float | None:
    """The time from which |eps| stays within the steady funnel ``floor`` (beta_2's pinf) to the
    end of the record; None when the last sample is outside it."""
    out = ~(np.abs(eps) <= floor)           # a NaN sample is outside
    if out[-1]:
        return None
    if not out.any():
        return float(t[0])
    return float(t[int(np.nonzero(out)[0][-1]) + 1])


def case_row(design: Design, result: CaseResult) -> dict:
    """The simulation figures of a row (what needs no compiler): see the module docstring."""
    tr = result.trajectory
    t = tr.t
    eps, u = tr["eps"], tr["u"]
    s = result.summary
    N = eps.shape[1]
    settle = [settle_time(t, eps[:, i], design.beta2.pinf) for i in range(N)] if result.failure is None else [None]
    return {
        "held": bool(result.ok),
        "verdict": result.verdict,
        "failure": result.failure.message if result.failure is not None else None,
        "simulated_s": float(t[-1]),
        "peak_u": _finite(max(a.peak_u for a in s)),
        "u_limited": design.has_u_max,
        "peak_u_command": _finite(max(a.peak_u_command for a in s)),
        "u_saturated_fraction": _finite(max(a.u_saturated_fraction for a in s)),
        "rms_u": _finite(max(rms(t, u[:, i]) for i in range(N))),
        "tv_u": _finite(max(a.u_total_variation for a in s)),
        "worst_eps_ratio": _finite(max(a.eps_over_beta2 for a in s)),
        "worst_zbar_ratio": _finite(max(a.zbar_over_rho for a in s)),
        "peak_chi": _finite(max(a.peak_chi for a in s)),
        # Over the whole horizon only: a run that stopped early would look better for it.
        "ise": _finite(sum(_integral(t, eps[:, i] ** 2) for i in range(N))) if result.failure is None else None,
        "settle_s": None if any(v is None for v in settle) else max(v for v in settle if v is not None),
    }
