"""``proof:``, the box of inputs over which ``synth --proof eva`` proves step() free of
run-time errors (docs/reliability.md).

Every input of an agent's step() is drawn from an interval: the time t, the sample period dt,
the plant state x, the controller state (yhat, theta_hat, chi, w), the neighbours' filter
states y_nbr and, under ``leader: input``, the reference y0..y0^(n). The funnels bound the
errors on top of that by design: a state outside a funnel is a status return of the kernel's
guard (synth/emit/backends/c/guards.py). Keys left out take :data:`DEFAULTS`.
"""

from __future__ import annotations

import math
from typing import Any

from synth.spec.checks import Ctx
from synth.spec.fields import SECTIONS
from synth.spec.proof_box import DEFAULT_BOX, DEFAULTS, STATE_KEYS, ProofBox
from synth.spec.yamlio import LineDict

__all__ = ["DEFAULTS", "DEFAULT_BOX", "STATE_KEYS", "ProofBox", "parse_proof"]

def parse_proof(value: Any, line: int | None, ctx: Ctx) -> ProofBox:
    """The spec's ``proof:`` mapping (None: every default)."""
    if value is None:
        return DEFAULT_BOX
    m = ctx.mapping(value, "proof", line)
    ctx.keys(m, "proof", *SECTIONS["proof"])
    bounds = []
    zeta = 1.0
    if "zeta" in m:
        zeta = float(ctx.number(m["zeta"], "proof.zeta", m.lines.get("zeta"), positive=True))
        if zeta > 1:
            raise ctx.error("proof.zeta", f"the proven funnel |zeta| < {zeta:g} must lie within the funnel: "
                            "give a number in (0, 1]", m.lines.get("zeta"))
    for key, default in DEFAULTS.items():
        if key not in m:
            bounds.append((key, *default))
            continue
        bounds.append((key, *_interval(m[key], f"proof.{key}", m.lines.get(key) if isinstance(m, LineDict) else line,
                                       ctx)))
    return ProofBox(tuple(bounds), zeta)


def _interval(value: Any, field: str, line: int | None, ctx: Ctx) -> tuple[float, float]:
    from synth.spec.checks import kind
    if not isinstance(value, list) or len(value) != 2:
        raise ctx.error(field, f"expected an interval [lo, hi] of two numbers, got {kind(value)}", line)
    lo, hi = (float(ctx.number(v, field, line)) for v in value)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ctx.error(field, f"[{lo:g}, {hi:g}] is empty; write it as [lo, hi] with lo < hi", line)
    if field == "proof.dt" and lo <= 0:
        raise ctx.error(field, f"the sample period's interval must be positive, got lo = {lo:g}", line)
    return lo, hi
