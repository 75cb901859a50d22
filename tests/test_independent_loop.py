"""synth's closed loop against one written here by hand from the paper's Section IV.

The plant below is typed in from the paper's text (not from specs/paper.yaml), wired by hand
to the topology of docs/paper-corrections.md, and integrated with LSODA without a Jacobian. Only the law comes
from synth (its CasADi Functions, themselves checked by the Lyapunov and hand-derived
tests). Over the first 2 s, which hold the Nussbaum peak of case 2, the two loops must
agree on the states, on peak |u| and on peak chi.

Case 2 (g_i of case 1 negated, as the paper defines it), not case 1: with the proof's filter
(M O, the default) agent 1 of case 1 peaks at |u| = 3.5e10 near t = 0.8 s, which LSODA without
a Jacobian does not get through in minutes; case 2 peaks at |u| = 779 and takes about 3 s.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import synth
from synth.simulate import simulate

# Every test here shares one expensive module fixture.
pytestmark = pytest.mark.slow

PAPER = Path(__file__).resolve().parents[1] / "specs" / "paper.yaml"
HORIZON = 2.0
THETA = (0.7, 0.8, 0.5, 0.6)
HEARS = {0: [2], 1: [2], 2: [], 3: [1]}          # agents 1, 2 hear 3; agent 4 hears 2 (0-based)
G_CASE1 = (lambda x: -0.5 - 0.1 * math.sin(x[0] * x[1]),
           lambda x: -0.6 - 0.2 * math.cos(x[0] * x[1]),
           lambda x: 1 + 0.2 * math.cos(x[1] ** 2),
           lambda x: 1 + 0.1 * math.sin(x[0] ** 2))
G_CASE2 = tuple((lambda g: (lambda x: -g(x)))(g) for g in G_CASE1)     # case 2: g'_i = -g_i
PHI2 = (lambda x: x[1], lambda x: x[1], lambda x: x[0] * x[1], lambda x: x[0] * x[1])


def hand_loop(law: synth.DerivedLaw):
    """States per agent: x1, x2, yhat, yhat', thhat, chi."""
    s0 = np.array([[2, 0.6, 1, 0.6, 0, 0], [1, 0.5, 0.6, 0.4, 0, 0],
                   [0, -0.5, 0.4, 0.5, 0, 0], [-0.8, -0.6, 0.2, 0.3, 0, 0]], dtype=float)
    peak = {"u": 0.0}

    def rhs(t, flat):
        S = flat.reshape(4, 6)
        dS = np.zeros_like(S)
        for i in range(4):
            a = law.agents[i]
            assert list(a.neighbors) == HEARS[i]
            y_nbr = np.concatenate([S[j, 2:4] for j in HEARS[i]]) if HEARS[i] else np.zeros(0)
            nu = float(a.filter(t, S[i, 2:4], y_nbr)[0])
            u, _, chi_dot, thd, *_ = a.control(t, S[i, 0:2], S[i, 2:4], S[i, 4:5], S[i, 5], nu)
            u = float(u)
            peak["u"] = max(peak["u"], abs(u))
            x = S[i, 0:2]
            dS[i] = [x[1] + THETA[i] * math.sin(x[0]), G_CASE2[i](x) * u + THETA[i] * PHI2[i](x),
                     S[i, 3], nu, float(thd[0]), float(chi_dot)]
        return dS.ravel()

    sol = solve_ivp(rhs, (0, HORIZON), s0.ravel(), method="LSODA", rtol=1e-9, atol=1e-11, dense_output=True)
    assert sol.success, sol.message
    return sol, peak["u"]


@pytest.fixture(scope="module")
def runs():
    spec = synth.load_spec(PAPER)
    law = synth.derive(spec)
    sol, peak_u = hand_loop(law)
    res = simulate(spec, case="case2", horizon=HORIZON, rtol=1e-9, atol=1e-11, quiet=True, figures=False)
    return sol, peak_u, res.cases[0]


def test_states_agree_with_a_hand_written_loop(runs):
    sol, _, case = runs
    tr = case.trajectory
    t = tr.t[tr.on_grid]
    ref = sol.sol(t).T.reshape(len(t), 4, 6)
    g = tr.on_grid
    np.testing.assert_allclose(tr["x"][g], ref[:, :, 0:2], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(tr["yhat_d"][g], ref[:, :, 2:4], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(tr["thhat"][g][:, :, 0], ref[:, :, 4], rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(tr["chi"][g], ref[:, :, 5], rtol=1e-4, atol=1e-5)


def test_nussbaum_peak_agrees(runs):
    sol, peak_u, case = runs
    by_agent = {a.agent: a for a in case.summary}
    assert max(a.peak_u for a in case.summary) == pytest.approx(peak_u, rel=2e-3)
    assert by_agent["agent4"].peak_chi == pytest.approx(np.abs(sol.y[23]).max(), rel=1e-4)
