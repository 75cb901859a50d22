"""Whether a failed run failed at the actuator limit: the note its failure line carries.

A run whose law overflowed or left a funnel while u sat at the limit failed because the limit
took away the input the law asked for (windup: the Nussbaum search or the funnel's barrier
asks for ever more, and none of it arrives). The criterion, documented in docs/simulate.md:

* the window is the last tenth of the time the run covered before the failure,
  ``[0.9 t_f, t_f]`` (scale-free: a fast plant failing at 0.8 s looks at 0.08 s, a slow one
  failing at 800 s at 80 s);
* an agent's u sat at its limit over a row's interval when the limit clipped the law's
  command at that row (u != u_command), each row's u held until the next row (the
  zero-order hold of :func:`synth.simulate.signals.saturated_time`);
* the failure is put down to the limit when some agent's u sat there for at least
  :data:`SATURATED_SHARE` of the window: the failing agent when it qualifies, else the agent
  that sat there longest.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from synth.simulate.records import Failure

WINDOW_SHARE = 0.1          # the window: this share of the time run before the failure
SATURATED_SHARE = 0.5       # at the limit for at least this share of the window


def window_fractions(t: np.ndarray, u: np.ndarray, u_command: np.ndarray, t_fail: float) -> tuple[float, np.ndarray]:
    """(window length, per agent the share of the window u sat at its limit) before ``t_fail``."""
    t = np.asarray(t, dtype=float)
    width = WINDOW_SHARE * max(t_fail - float(t[0]), 0.0)
    N = u.shape[1]
    if width <= 0 or len(t) == 0:
        return 0.0, np.zeros(N)
    start = t_fail - width
    ends = np.minimum(np.append(t[1:], t_fail), t_fail)
    lo = np.maximum(t, start)
    held = np.clip(ends - lo, 0.0, None)            # each row's share of the window
    at = np.asarray(u) != np.asarray(u_command)
    return width, (held[:, None] * at).sum(axis=0) / width


def saturation_note(failure: Failure | None, t: np.ndarray, sig: dict[str, np.ndarray], names,
                    limits: tuple[float | None, ...]) -> Failure | None:
    """``failure`` with the note that u sat at the limit before it, when it did (see the module)."""
    if failure is None or not any(v is not None for v in limits) or "u_command" not in sig:
        return failure
    width, share = window_fractions(t, sig["u"], sig["u_command"], float(failure.time))
    if width <= 0:
        return failure
    names = list(names)
    i = names.index(failure.agent) if failure.agent in names else -1
    if i < 0 or share[i] < SATURATED_SHARE:
        i = int(np.argmax(share))
    if share[i] < SATURATED_SHARE or limits[i] is None:
        return failure
    keep = t <= failure.time
    asked = float(np.max(np.abs(sig["u_command"][keep, i]))) if keep.any() else float("nan")
    note = (f"; u of agent {names[i]} sat at its limit u_max = {limits[i]:g} for {100 * share[i]:.0f} % of the "
            f"last {width:.3g} s before it (the law asked for up to |u| = {asked:.3g}): the actuator limit is "
            "the likely cause")
    return replace(failure, message=failure.message + note, saturated_agent=names[i],
                   saturated_share=float(share[i]))
