"""The nominal control gain b_i(x, t) must not vanish where the agent starts.

A known-gain law divides by it (u = -ubar / b_i) and a known-sign law takes its sign: a
``gain: 0`` (or one that is 0 at the start) gave a division by zero, or sign(0) = 0 and u = 0 for
the whole run, with nothing said. It is probed at t = 0 at every agent's initial
state of the spec's simulation, where a run is sure to go (a constant gain, at any point).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from synth.spec import expr as ex
from synth.spec.checks import Ctx


def _value(gain: ex.Expr, x: Sequence[float], t: float) -> float:
    env: dict[str, object] = {f"x{k + 1}": float(v) for k, v in enumerate(x)}
    env["t"] = float(t)
    try:
        return float(ex.to_casadi(gain, env))
    except (ArithmeticError, ValueError, TypeError):
        return math.nan


def check_gain_points(ctx: Ctx, field: str, line: int | None, gain: ex.Expr, n: int,
                      starts: Sequence[Sequence[float]], law: str, divides: bool) -> None:
    """Refuse ``gain`` when it is 0 or not finite at t = 0 at one of ``starts`` (or anywhere, for a
    constant). A gain that vanishes elsewhere is the C's to withdraw at run time (NONFINITE_OUTPUT)."""
    points = [tuple(s) for s in starts] or ([tuple([0.0] * n)] if not ex.free_symbols(gain) else [])
    for x in points:
        v = _value(gain, x, 0.0)
        if v != 0 and math.isfinite(v):
            continue
        where = "x = 0" if not any(x) else "x = (" + ", ".join(f"{c:g}" for c in x) + ")"
        what = "is 0" if v == 0 else "is not finite"
        use = ("divides ubar by it (u = -ubar/b_i)" if divides
               else "takes its sign, and sign(0) = 0 would hold u at 0")
        raise ctx.error(field, f"{what} at t = 0, {where}; law: {law} {use}: give a nominal control gain "
                        "that is nonzero (with the sign of g_i) wherever the agent runs", line)
