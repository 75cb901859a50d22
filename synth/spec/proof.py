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
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from synth.spec.fields import SECTIONS
from synth.spec.yamlio import LineDict

if TYPE_CHECKING:                   # checks imports records, which imports this module's ProofBox
    from synth.spec.checks import Ctx

# The intervals of a spec that gives no `proof:` (or leaves a key out): a plant of unit scale,
# a Nussbaum argument whose exp(chi^2) stays far from overflow in float too (exp(25) ~ 7e10),
# an hour of time and sample periods from 1 us to 10 ms.
DEFAULTS: dict[str, tuple[float, float]] = {
    "t": (0.0, 3600.0), "dt": (1e-6, 1e-2), "x": (-10.0, 10.0), "yhat": (-10.0, 10.0),
    "y_nbr": (-10.0, 10.0), "theta_hat": (-10.0, 10.0), "chi": (-5.0, 5.0), "w": (-10.0, 10.0),
    "y0": (-10.0, 10.0),
}
# The controller's own state, which step() advances through RK4 stages: with --proof eva each
# stage checks it against the box before the law is evaluated there.
STATE_KEYS = ("yhat", "theta_hat", "chi", "w")


@dataclass(frozen=True)
class ProofBox:
    """The interval [lo, hi] of every input of step(), by name (:data:`DEFAULTS`' keys), and the
    proven funnel: the kernels' guards refuse |zeta| >= zeta (1: the funnel itself)."""
    bounds: tuple[tuple[str, float, float], ...]
    zeta: float = 1.0

    def __getitem__(self, key: str) -> tuple[float, float]:
        for name, lo, hi in self.bounds:
            if name == key:
                return lo, hi
        raise KeyError(key)


DEFAULT_BOX = ProofBox(tuple((k, lo, hi) for k, (lo, hi) in DEFAULTS.items()))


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
