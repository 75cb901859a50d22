"""The compiled loop takes the plants' true numbers as an input (synth.simulate.closed_loop's
lifted_closed_loop), so that the samples of a campaign that draws theta and g run one library:
each sample compiled its own before (a median sample cost 0.6 s of CPU with its build, 0.06 s
without: benchmarks/campaign_samples.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from synth.campaign.config import load_config
from synth.campaign.draws import draw_sample, sample_design
from synth.law.backstepping import derive
from synth.simulate import simulate
from synth.simulate.closed_loop import build_closed_loop, lifted_closed_loop
from synth.simulate.cvode_integrator import compiled_loop
from synth.simulate.run import make_backend
from synth.spec import expr as ex
from synth.spec.model import as_design


@pytest.fixture(scope="module")
def paper():
    design = as_design("specs/paper.yaml")
    return design, derive(design)


def test_lift_numbers_names_every_number_but_exponents() -> None:
    tree = ex.parse("-0.6*(1 + 0.1*sin(x1**2)) - 3", allowed=lambda s: s == "x1").tree
    values: list[float] = []
    lifted = ex.lift_numbers(tree, "q", values)
    # The negated gain is one number; the exponent 2 is kept (an integer power is its own operation).
    assert values == [-0.6, 1.0, 0.1, 3.0]
    assert ex.free_symbols(lifted) == {"x1", "q0", "q1", "q2", "q3"}
    assert "Num(value=2.0)" in repr(lifted) and "0.6" not in repr(lifted)
    # A zero stays a number (0 * u is 0 where u overflows).
    zero: list[float] = []
    kept = ex.lift_numbers(ex.BinOp("+", ex.BinOp("*", ex.Num(0.0), ex.Sym("x1")), ex.Num(2.0)), "q", zero)
    assert zero == [2.0] and kept == ex.BinOp("+", ex.BinOp("*", ex.Num(0.0), ex.Sym("x1")), ex.Sym("q0"))
    # The same tree for other numbers of either sign.
    other = ex.parse("0.9*(1 + 0.2*sin(x1**2)) - 5", allowed=lambda s: s == "x1").tree
    got: list[float] = []
    assert ex.lift_numbers(other, "q", got) == lifted and got == [0.9, 1.0, 0.2, 5.0]


def test_the_lifted_loop_is_the_loop_at_its_numbers(paper) -> None:
    """rhs, Jacobian and plant of the lifted loop at its params are those of the loop with the
    numbers in it, at random states: on the spec's own numbers the very doubles (the same
    operations); on drawn ones CasADi folds some constants of the plain loop, so its Jacobian
    may differ in the last bit."""
    design, law = paper
    rng = np.random.default_rng(7)
    for case in ("case1", "case2"):
        cl, lifted = build_closed_loop(law, case), lifted_closed_loop(law, case)
        p = lifted.params
        assert p is not None and cl.params is None
        # Agent 1's theta first, then the numbers of its g (case 1: -0.5 - 0.1*sin(x1*x2)).
        first = design.simulation.agents[0].theta
        assert p[:len(first)].tolist() == [float(v) for v in first if v != 0]
        if case == "case1":
            assert p[len(first):len(first) + 2].tolist() == [-0.5, 0.1]
        assert np.array_equal(cl.x0, lifted.x0)
        for _ in range(5):
            t = float(rng.uniform(0, 0.1))
            s = cl.x0 + 1e-3 * rng.standard_normal(cl.x0.size)     # inside the funnels
            u = rng.standard_normal(cl.layout.N)
            f = np.asarray(cl.rhs(t, s))
            assert np.isfinite(f).all() and np.array_equal(f, np.asarray(lifted.rhs(t, s, p)))
            assert np.array_equal(np.asarray(cl.plant(t, s, u)), np.asarray(lifted.plant(t, s, u, p)))
            assert np.array_equal(np.asarray(ca_dense(cl.jac(t, s))), np.asarray(ca_dense(lifted.jac(t, s, p))))


def test_the_lifted_loop_of_a_drawn_sample_is_its_plain_loop(paper) -> None:
    design, law = paper
    cfg = load_config("campaigns/paper_robustness.yaml")
    rng = np.random.default_rng(3)
    for j in range(4):
        draw = draw_sample(design, cfg, 0, j, None)
        sample_law = dataclasses.replace(law, design=sample_design(design, draw))
        cl, lifted = build_closed_loop(sample_law, draw.case), lifted_closed_loop(sample_law, draw.case)
        assert lifted.params[0] == draw.theta[0][0]
        s = cl.x0 + 1e-3 * rng.standard_normal(cl.x0.size)
        f = np.asarray(cl.rhs(0.01, s))
        assert np.isfinite(f).all() and np.array_equal(f, np.asarray(lifted.rhs(0.01, s, lifted.params)))
        np.testing.assert_allclose(ca_dense(lifted.jac(0.01, s, lifted.params)), ca_dense(cl.jac(0.01, s)),
                                   rtol=1e-14, atol=1e-300)


def ca_dense(m) -> np.ndarray:
    return np.asarray(m.full() if hasattr(m, "full") else m)


def test_samples_that_draw_theta_and_g_run_one_library(paper) -> None:
    design, law = paper
    cfg = dataclasses.replace(load_config("campaigns/paper_robustness.yaml"), cases=("case1",))
    be = make_backend("c", law)
    libraries, params, peaks = set(), [], []
    for j in range(3):
        draw = draw_sample(design, cfg, 0, j, None)
        ds = sample_design(design, draw)
        sample_law = dataclasses.replace(law, design=ds)
        loop = compiled_loop(build_closed_loop(sample_law, "case1"), sample_law, be, "case1")
        assert loop is not None
        libraries.add(loop.library)
        params.append(loop.params.copy())
        r = simulate(ds, case="case1", quiet=True, law=sample_law, backend=be, horizon=0.2).cases[0]
        assert r.stats.method == "CVODE"
        peaks.append(r.summary[0].peak_u)
    assert len(libraries) == 1
    # The draws differ in their numbers (and so in their runs), not in their code.
    assert not np.array_equal(params[0], params[1]) and len(set(peaks)) == 3


def test_a_sample_run_is_its_own_spec_run_under_radau(paper) -> None:
    """The lifted numbers are the sample's: its CVODE run agrees with Radau's on the same sample."""
    design, law = paper
    cfg = dataclasses.replace(load_config("campaigns/paper_robustness.yaml"), cases=("case2",))
    draw = draw_sample(design, cfg, 0, 5, None)
    ds = sample_design(design, draw)
    sample_law = dataclasses.replace(law, design=ds)
    kw = {"case": "case2", "quiet": True, "law": sample_law, "horizon": 0.5}
    cvode = simulate(ds, method="CVODE", **kw).cases[0]
    radau = simulate(ds, method="Radau", **kw).cases[0]
    assert (cvode.failure is None) == (radau.failure is None)
    for a, b in zip(cvode.summary, radau.summary):
        assert abs(a.e_over_beta - b.e_over_beta) <= 1e-4 * max(abs(b.e_over_beta), 1e-12)
