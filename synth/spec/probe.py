"""Bounded numeric probes of spec expressions: the leader's derivatives and the Nussbaum gain.

Both run in CasADi double precision on budgets fixed here, so that no spec can make
validation hang (SymPy's exact ``evalf`` of exp(exp(exp(exp(exp(exp(0)))))) and its
``diff`` of 20 nested tan at order 12 never return). The budgets are sizes, not
times: the same spec is accepted or refused on every machine. Failures raise
:class:`ProbeError` with a message; :mod:`synth.spec` adds the file, field and line.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from synth.spec import expr as ex

# The n-1 leader derivatives are taken by repeated exact AD, which grows the graph about 3x
# per order (sin(t): 3 nodes at y0^(11); sin(t)/(1+t**2): 261,590 at y0^(10), 806,107 at
# y0^(11)); each derivative costs time in proportion to its graph, so a cap on the graph caps
# the time (under 2 s here), and the derived filter, which carries the same graph, stays buildable.
MAX_LEADER_NODES = 300_000

# The Nussbaum probe: the running integral I(k) = int_0^k N(s) ds on a uniform grid over
# 0 <= k <= NUSSBAUM_RANGE and, separately, -NUSSBAUM_RANGE <= k <= 0 (chi drifts either way).
NUSSBAUM_RANGE = 200.0
NUSSBAUM_STEP = 0.005
NUSSBAUM_MIN_RANGE = 4.0        # N must be finite on |chi| <= this (exp(chi**2) overflows at 26.6)
NUSSBAUM_GROWTH = 2.0           # late swings of I must exceed this multiple of its early ones
_OVERFLOW = 1e200               # |N| beyond this before a non-finite value: overflow, not a pole


class ProbeError(ValueError):
    """A probe refused an expression; the message says why and what to change."""


def leader_at_zero(y0: ex.Expr, count: int, source: str = "") -> list[float]:
    """y0(0), y0'(0), ..., y0^(count-1)(0), each finite, within :data:`MAX_LEADER_NODES`.

    Each derivative is evaluated as soon as it is taken, so a leader that is already
    infinite at t = 0 is refused before any differentiation. ``source`` is y0's text, for messages.
    """
    import casadi as ca

    t = ca.SX.sym("t")
    need = ("" if count == 1 else " and its first derivative" if count == 2
            else f" and its first {count - 1} derivatives")
    der = ex.to_casadi(y0, {"t": t})
    out = []
    for m in range(count):
        if m:
            der = ca.gradient(der, t)
            size = ca.n_nodes(der)
            if size > MAX_LEADER_NODES:
                raise ProbeError(f"the derivatives of y0(t){' = ' + source if source else ''} grow too large: y0^({m}) already has {size:,} "  # noqa: E501
                                 f"operations (the limit is {MAX_LEADER_NODES:,}) and the order n = {count} needs "
                                 f"y0 up to y0^({count - 1}); use a simpler leader or a lower order")
        f = ca.Function("y0", [t], [der])
        of = f" of y0(t) = {source}" if source else ""
        what = f"y0(t){' = ' + source if source else ''}" if m == 0 else f"the derivative y0^({m})(t){of}"
        for i in range(f.n_instructions()):
            if f.instruction_id(i) == ca.OP_CONST and not math.isfinite(f.instruction_constant(i)):
                raise ProbeError(f"{what} simplifies to the constant {f.instruction_constant(i)!r}; the "
                                 f"leader's reference{need} must be finite")
        value = float(f(0.0))
        if not math.isfinite(value):
            at0 = f"y0(0){of}" if m == 0 else f"the derivative y0^({m})(0){of}"
            raise ProbeError(f"{at0} is not a finite real number; the leader's reference{need} must "
                             "be smooth (and within double precision) at t = 0")
        out.append(value)
    return out


def check_nussbaum(N: ex.Expr) -> None:
    """Refuse an N(chi) whose running integral does not swing without bound both ways.

    Method: on each side of chi = 0 the integral I(k) = int_0^k N is computed by the
    trapezoid rule on a grid of step :data:`NUSSBAUM_STEP` out to :data:`NUSSBAUM_RANGE`
    (or to where N overflows double precision, which must be beyond
    :data:`NUSSBAUM_MIN_RANGE`). N passes on that side if I, over the last half of the
    range, rises above and falls below :data:`NUSSBAUM_GROWTH` times the largest |I| of
    the first quarter. This is a necessary condition of the Nussbaum property of
    Lemma 4 in every common form (sup and inf of I(k), or of I(k)/k, unbounded as
    k -> +inf and as k -> -inf). It refuses chi, chi**2, exp(chi), cos(chi) + 2 and
    cos(chi), and accepts exp(chi**2)*sin(pi*chi/2), exp(chi**2)*cos(pi*chi/2),
    chi**2*cos(chi) and chi*sin(chi); a function that oscillates more slowly than
    about once in |chi| <= 100 is refused too.
    """
    problem = _nussbaum_problem(N)
    if problem:
        raise ProbeError(problem)


@lru_cache(maxsize=64)
def _nussbaum_problem(N: ex.Expr) -> str | None:
    import casadi as ca

    chi = ca.SX.sym("chi")
    steps = int(round(NUSSBAUM_RANGE / NUSSBAUM_STEP))
    f = ca.Function("N", [chi], [ex.to_casadi(N, {"chi": chi})]).map(steps + 1)
    for sign, side in ((1.0, "chi > 0"), (-1.0, "chi < 0")):
        grid = sign * NUSSBAUM_STEP * np.arange(steps + 1)
        with np.errstate(all="ignore"):
            values = np.asarray(f(grid[None, :])).ravel()
            integral = np.concatenate(([0.0], np.cumsum((values[1:] + values[:-1]) * (NUSSBAUM_STEP / 2))))
        bad = ~(np.isfinite(values) & np.isfinite(integral))
        end = int(np.argmax(bad)) if bad.any() else steps + 1
        reach = NUSSBAUM_STEP * max(end - 1, 0)
        if end <= steps and not np.isfinite(values[end]) and (end == 0 or np.abs(values[:end]).max() < _OVERFLOW):
            return (f"N(chi) is not finite at chi = {grid[end]:g} (a pole or outside the domain of a function); "
                    "the Nussbaum gain must be finite for every chi")
        if reach < NUSSBAUM_MIN_RANGE:
            return (f"N(chi) overflows double precision already at |chi| = {reach:.3g}; it must stay finite "
                    f"on |chi| <= {NUSSBAUM_MIN_RANGE:g}, as exp(chi**2)*sin(pi*chi/2) does up to 26.6")
        I = integral[:end]
        k = NUSSBAUM_STEP * np.arange(end)
        early = float(np.abs(I[k <= reach / 4]).max())
        late = I[k >= reach / 2]
        hi, lo = float(late.max()), float(late.min())
        if not (hi > NUSSBAUM_GROWTH * early and lo < -NUSSBAUM_GROWTH * early):
            return (f"N(chi) is not a Nussbaum function: for {side} its integral I(k) = int_0^k N must swing ever "
                    f"further above and below 0 (Lemma 4), but on |k| <= {reach:g} it stays within "
                    f"[{float(I.min()):.3g}, {float(I.max()):.3g}] and its swings for |k| >= {reach / 2:g} are "
                    f"not {NUSSBAUM_GROWTH:g} times those for |k| <= {reach / 4:g}; without that the controller "
                    "cannot find the unknown control direction; use one such as exp(chi**2)*sin(pi*chi/2) "
                    "or chi**2*cos(chi)")
    return None
