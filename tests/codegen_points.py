"""Seeded random evaluation points inside the performance funnels, shared by the codegen tests."""

from __future__ import annotations

import numpy as np

from synth.law.backstepping import AgentLaw
from synth.spec.model import Design


def random_points(design: Design, law: AgentLaw, count: int, seed: int, zeta_max: float = 0.95):
    """``count`` points (t, yhat, y_nbr, x, theta_hat, chi) with |zeta_filter|, |zeta_track| < zeta_max.

    The filter zeta is enforced by rejection against the CasADi law; the tracking zeta by
    construction, x_1 = yhat + zeta beta_2(t).
    """
    rng = np.random.default_rng(seed)
    n, m = law.n, len(law.neighbors)
    points = []
    while len(points) < count:
        t = rng.uniform(0.0, 2.0)
        rho = design.rho.value(t, design.iota)
        base = rng.normal(size=n)
        yhat = base + rng.normal(size=n) * 0.3 * rho
        y_nbr = np.tile(base, m) + rng.normal(size=m * n) * 0.3 * rho
        _, _, zf = law.filter(t, yhat, y_nbr)
        if not abs(float(zf)) < zeta_max:
            continue
        beta = design.beta2.value(t, design.iota)
        x = rng.normal(size=n) * 0.5
        x[0] = yhat[0] + rng.uniform(-zeta_max, zeta_max) * beta
        points.append((t, yhat, y_nbr, x, rng.normal(size=law.d), rng.uniform(-2.0, 2.0)))
    return points
