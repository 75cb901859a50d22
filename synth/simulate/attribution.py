"""Which funnel a sampled run left: named from the values at the failure, never guessed.

The generated ``step()`` reports PERFORMANCE_VIOLATED when any of its four RK4 stages finds
|zeta_filter| >= 1 or |zeta_track| >= 1, but it hands back the diagnostics of its first stage
(at the sample's start t). When those are both inside their funnels, a later stage left one,
and which one is not in the values the caller sees: the attribution then says "not known"
(signal None) instead of picking one. Pure, so that every sampled loop (Python or compiled)
names a failure the same way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

FILTER_SIGNAL = "zeta_filter = zbar/rho"
TRACK_SIGNAL = "zeta_track = eps/beta_2"


def funnel_left(names: Sequence[str], zeta_filter: Sequence[float], zeta_track: Sequence[float],
                failed: Sequence[int] | None = None) -> tuple[str, str | None, float | None]:
    """(agent, signal, |value|) of the funnel left, from every agent's values at the failure.

    Parameters
    ----------
    names : sequence of str
        The agents' names, in the order of the value arrays.
    zeta_filter, zeta_track : sequences of float
        Each agent's zbar/rho and eps/beta_2 as its controller reported them at the failure.
    failed : sequence of int, optional
        The indices of the agents whose controller reported a funnel left (default: all).

    Returns
    -------
    tuple
        The first failed agent (in network order) with a ratio at or past 1, that ratio's
        name and magnitude; the filter's ratio first, since the control reads the filter.
        When no failed agent has one (an intermediate RK4 stage left the funnel), the first
        failed agent with signal and value None: which funnel it left is not known.
    """
    idx = list(range(len(names))) if failed is None else [int(i) for i in failed]
    if not idx:
        raise ValueError("funnel_left(): no agent failed")
    for i in idx:
        for signal, v in ((FILTER_SIGNAL, zeta_filter[i]), (TRACK_SIGNAL, zeta_track[i])):
            # |v| >= 1 is False for NaN: a NaN ratio is an overflow, not a funnel left.
            if abs(float(v)) >= 1:
                return names[i], signal, abs(float(v))
    return names[idx[0]], None, None


def describe_inside(zeta_filter: float, zeta_track: float) -> str:
    """The two ratios of an agent at t, for a message whose funnel is not known."""
    show = lambda v: f"{abs(v):.6g}" if math.isfinite(v) else "not finite"
    return f"|zbar/rho| = {show(float(zeta_filter))}, |eps/beta_2| = {show(float(zeta_track))}"


def step_label(k: int) -> str:
    """The name of the low-complexity law's step-k funnel coordinate (k from 1)."""
    return "xi_1 = (x_1 - yhat)/rho_1" if k == 1 else f"xi_{k} = (x_{k} - alpha_{k - 1})/rho_{k}"


def low_complexity_xis(funnels, c, iota: float, t: float, x, yhat: float) -> list[float]:
    """|xi_1|, |xi_2|, ... of the low-complexity law at (t, x) tracking ``yhat``, step by step
    (synth.law.backstepping.low_complexity_law): a step at or past its funnel's edge is the last,
    since the steps after it are not defined there."""
    target, out = float(yhat), []
    for k, f in enumerate(funnels):
        rho = (f.p0 - f.pinf) * math.exp(-iota * t) + f.pinf
        xi = (float(x[k]) - target) / rho
        out.append(abs(xi))
        if not abs(xi) < 1:
            break
        target = -c[k] * math.log((1 + xi) / (1 - xi))
    return out


def name_step_funnel(design, failure, trajectory):
    """``failure`` with the low-complexity law's step funnel named: its one funnel test reads the
    largest |xi_k| of every step (zeta_track), which is not eps/beta_2 (eps/beta_2 may be at 0.6
    while xi_2 leaves its funnel). The step is found from the states at the failure; any other
    failure, or another law, is returned as it is."""
    from dataclasses import replace

    from synth import families
    if (failure is None or failure.signal != TRACK_SIGNAL or failure.agent is None
            or families.get(design.law).recursion != "low-complexity"):
        return failure
    names = [a.name for a in design.agents]
    if failure.agent not in names:
        return failure
    i = names.index(failure.agent)
    t = np.asarray(trajectory.t)
    rows = np.flatnonzero(t <= failure.time)
    if not rows.size:
        return failure
    r = int(rows[-1])
    xis = low_complexity_xis(design.law_funnels, design.agents[i].c, design.iota, float(t[r]),
                             trajectory["x"][r, i, :], float(trajectory["yhat_d"][r, i, 0]))
    finite = [v if math.isfinite(v) else math.inf for v in xis]
    k = int(np.argmax(finite)) + 1
    label = step_label(k)
    return replace(failure, signal=label, message=failure.message.replace(
        f"|{TRACK_SIGNAL}|", f"step {k}'s funnel (law: low-complexity): |{label}|"))
