"""CasADi (synth.derive) and the independent SymPy derivation (synth.sympy_law) agree, n <= 3.

The two share only the spec IR. They are compared at seeded random points inside both
funnels (|zeta| < 0.95), relatively, because the law's magnitudes grow quickly with n.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp

import synth
from synth.law.backstepping import derive
from synth.law.sympy_law import SympyOrderError, derive_sympy, derive_sympy_agent, expand_structured, structured_law

SPECS = Path(__file__).resolve().parent.parent / "specs"
POINTS = 120
RTOL = 1e-10


def _flat(values) -> np.ndarray:
    return np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)).ravel() for v in values])


def _assert_close(got: np.ndarray, want: np.ndarray, what: str) -> None:
    # Relative per entry, with a floor at 1e-12 of the largest output so that an entry
    # that cancels to nearly zero (e_k near the manifold) is not compared to itself.
    scale = np.maximum(np.abs(want), 1e-12 * np.max(np.abs(want)))
    err = np.abs(got - want) / scale
    assert np.all(np.isfinite(got)) and np.all(np.isfinite(want)), what
    assert err.max() < RTOL, f"{what}: worst relative error {err.max():.3e} at entry {err.argmax()}"


def _filter_point(rng, design, agent):
    """A filter point near consensus, so that |zbar/rho| < 0.95 is likely (checked by the caller)."""
    n = design.n
    t = rng.uniform(0.0, 3.0)
    spread = 0.3 * design.rho.value(t, design.iota) / (1 + design.lam) ** (n - 1)
    if agent.b:
        # Near the leader's y0^(m)(t) = sin(t + m pi/2) for y0 = sin t; other leaders just redraw more.
        yhat = np.array([np.sin(t + m * np.pi / 2) for m in range(n)]) + spread * rng.normal(size=n)
    else:
        yhat = rng.normal(size=n)
    y_nbr = np.tile(yhat, len(agent.neighbors)) + spread * rng.normal(size=n * len(agent.neighbors))
    return t, yhat, y_nbr


def _tracking_point(rng, design, d):
    n = design.n
    t = rng.uniform(0.0, 3.0)
    x = rng.normal(scale=0.8, size=n)
    yhat = rng.normal(scale=0.8, size=n)
    beta = design.beta2.value(t, design.iota)
    x[0] = yhat[0] + beta * rng.uniform(-0.95, 0.95)
    return t, x, yhat, rng.normal(size=d), rng.normal(), rng.normal()


def _check_design(design, seed: int) -> None:
    casadi_law = derive(design)
    sympy_law = derive_sympy(design)
    rng = np.random.default_rng(seed)
    for s_agent, c_agent in zip(sympy_law, casadi_law.agents):
        assert (s_agent.index, s_agent.neighbors) == (c_agent.index, c_agent.neighbors)
        for p in range(POINTS):
            point = _tracking_point(rng, design, s_agent.d)
            _assert_close(_flat(s_agent.control(*point)), _flat(c_agent.control(*point)),
                          f"{design.name} n={design.n} {s_agent.name} control at point {p}")
        checked = tries = 0
        while checked < POINTS:
            tries += 1
            assert tries < 20 * POINTS, "filter points keep falling outside the funnel"
            t, yhat, y_nbr = _filter_point(rng, design, s_agent)
            want = _flat(c_agent.filter(t, yhat, y_nbr))
            if not abs(want[2]) < 0.95:
                continue            # outside the filter funnel: draw again
            _assert_close(_flat(s_agent.filter(t, yhat, y_nbr)), want,
                          f"{design.name} n={design.n} {s_agent.name} filter")
            checked += 1


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.slow
def test_bench_chain_agrees(n):
    _check_design(synth.load_spec(SPECS / "bench_chain.yaml").at_order(n), seed=100 + n)


def test_paper_agents_agree():
    _check_design(synth.load_spec(SPECS / "paper.yaml").at_order(), seed=7)


def test_outside_the_funnel_gives_nan_like_casadi():
    design = synth.load_spec(SPECS / "paper.yaml").at_order()
    law = derive_sympy_agent(design, 0)
    t, x, yhat = 0.5, np.array([5.0, 0.0]), np.array([0.0, 0.0])   # eps = 5 > beta_2(0.5)
    out = law.control(t, x, yhat, [0.1], 0.2, 0.3)
    assert np.isnan(out[0]) and out[-1] > 1
    assert np.isnan(law.filter(0.0, [100.0, 0.0], [0.0, 0.0])[0])


def test_larger_orders_are_refused():
    design = synth.load_spec(SPECS / "bench_chain.yaml").at_order(4)
    with pytest.raises(SympyOrderError, match="n <= 3"):
        derive_sympy(design)
    with pytest.raises(ValueError):          # SympyOrderError is a ValueError too
        structured_law(design, design.agents[0])


@pytest.mark.parametrize("spec,n", [("bench_chain.yaml", 3), ("paper.yaml", None)])
@pytest.mark.slow
def test_structured_law_expands_to_the_explicit_one(spec, n):
    """The report's step-by-step law (own chain rule) is the explicit law (sympy.diff)."""
    design = synth.load_spec(SPECS / spec).at_order(n)
    rng = np.random.default_rng(3)
    for agent in design.agents:
        explicit = derive_sympy_agent(design, agent.index)
        st = structured_law(design, agent)
        s = st.symbols
        args = [*s.x, *s.yhat, *s.beta, *s.theta_hat, s.nu]
        f = sp.lambdify(args, [expand_structured(st, st.ubar), explicit.raw.ubar], modules="math")
        for _ in range(40):
            x, yhat = rng.normal(size=design.n), rng.normal(size=design.n)
            beta = rng.uniform(0.2, 2.0, size=design.n + 1)
            x[0] = yhat[0] + beta[0] * rng.uniform(-0.9, 0.9)
            got, want = f(*x, *yhat, *beta, *rng.normal(size=agent.d), rng.normal())
            assert abs(got - want) <= RTOL * max(1.0, abs(want)), (agent.name, got, want)
