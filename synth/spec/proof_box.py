"""The box of ``synth --proof eva`` (the record of the spec's ``proof:`` key, parsed by
:mod:`synth.spec.proof`): below the parser, so that the spec's records can hold it without
importing the checks that parse it."""

from __future__ import annotations

from dataclasses import dataclass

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
