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
