"""The ground truth of the derivation: the Lyapunov identity of docs/paper-corrections.md.

V = 1/2 sum_k e_k^2 + 1/2 (theta - thhat)^T Gamma^-1 (theta - thhat) must satisfy, along
the closed loop with the true theta, any g and any nu,

    V' = (g N(chi) + 1) chi' - sum_k c_k e_k^2.

V' is computed here by differentiating V (forward-mode Jacobian of the law's e outputs)
and contracting with the closed-loop vector field built from the *plant* regressors, so
every term of the derived law (alpha partials, tuning functions, cross terms, ubar) is
checked at once.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import synth
from synth.spec import expr as ex

SPECS = Path(__file__).resolve().parents[1] / "specs"
POINTS = 120


def nussbaum_default(chi: float) -> float:
    return float(np.exp(chi ** 2) * np.sin(np.pi * chi / 2))


def lyapunov_residuals(law: synth.AgentLaw, agent: synth.spec.Agent, rng: np.random.Generator,
                       points: int = POINTS, *, gamma_scale: float = 1.0, thd_scale: float = 1.0,
                       design: synth.Design | None = None):
    """Relative residuals of the identity at random points (|zeta| < 0.95)."""
    n, d = law.n, law.d
    agent_perf, iota = design.beta2, design.iota
    f = law.control_raw
    x, yh, nu = ca.SX.sym("x", n), ca.SX.sym("y", n), ca.SX.sym("nu")
    beta, th, chi = ca.SX.sym("b", n + 1), ca.SX.sym("th", d), ca.SX.sym("chi")
    theta = ca.SX.sym("theta", d)
    g = ca.SX.sym("g")
    out = f(x=x, yhat=yh, nu=nu, beta=beta, theta_hat=th, chi=chi)
    e = out["e"]
    Ginv = ca.DM(np.linalg.inv(np.array(law.gamma) * gamma_scale))
    tt = theta - th
    V = 0.5 * ca.dot(e, e) + 0.5 * ca.mtimes([tt.T, Ginv, tt])

    env = {f"x{k + 1}": x[k] for k in range(n)}
    phi = [ca.vertcat(*[ex.to_casadi(p, env) for p in row]) for row in agent.phi]
    xdot = [x[k + 1] + ca.dot(theta, phi[k]) for k in range(n - 1)]
    xdot.append(g * out["u"] + ca.dot(theta, phi[n - 1]))
    state = ca.vertcat(x, yh, beta, th, chi)
    yhdot = [yh[k + 1] for k in range(n - 1)] + [nu]
    betadot = [beta[j + 1] for j in range(n)] + [0]
    field = ca.vertcat(*xdot, *yhdot, *betadot, thd_scale * out["theta_hat_dot"], out["chi_dot"])
    Vdot = ca.jtimes(V, state, field)
    check = ca.Function("check", [x, yh, nu, beta, th, chi, theta, g],
                        [Vdot, out["chi_dot"], e])

    res = []
    c = np.array(law.c)
    attempts = 0
    while len(res) < points:
        attempts += 1
        assert attempts <= 3 * points, "too many random points overflow double"
        # Moderate states off the manifold e_k = 0 (docs/paper-corrections.md): magnitudes explode with n.
        t = rng.uniform(0.0, 1.0)
        beta_v = np.array([agent_perf.value(t, iota, j) for j in range(n + 1)])
        yh_v = rng.uniform(-1.0, 1.0, n)
        zeta = rng.uniform(-0.95, 0.95)
        x_v = rng.uniform(-1.0, 1.0, n)
        x_v[0] = yh_v[0] + zeta * beta_v[0]
        args = dict(nu=rng.uniform(-3, 3), th=rng.uniform(-1, 1, d), chi=rng.uniform(-1.5, 1.5),
                    theta=rng.uniform(-1, 1, d), g=rng.choice([-1, 1]) * rng.uniform(0.3, 2.0))
        vdot, chid, e_v = check(x_v, yh_v, args["nu"], beta_v, args["th"], args["chi"], args["theta"], args["g"])
        vdot, chid = float(vdot), float(chid)
        e_v = np.array(e_v).ravel()
        rhs = (args["g"] * nussbaum_default(args["chi"]) + 1) * chid - float(np.sum(c * e_v ** 2))
        if not (np.isfinite(vdot) and np.isfinite(rhs)):
            continue  # overflow of double at high n (docs/paper-corrections.md); draw another point
        scale = max(abs(vdot), abs(rhs), 1e-300)
        res.append(abs(vdot - rhs) / scale)
    return np.array(res)


@pytest.fixture(scope="module")
def paper_law():
    return synth.derive(synth.load_spec(SPECS / "paper.yaml"))


@pytest.mark.parametrize("agent", range(4))
def test_identity_paper_agents(paper_law, agent):
    rng = np.random.default_rng(100 + agent)
    res = lyapunov_residuals(paper_law.agents[agent], paper_law.design.agents[agent], rng,
                             design=paper_law.design)
    assert res.max() < 1e-9, f"max relative residual {res.max():.3g}"


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_identity_bench_chain(n):
    law = synth.derive(synth.load_spec(SPECS / "bench_chain.yaml"), order=n)
    rng = np.random.default_rng(n)
    res = lyapunov_residuals(law.agents[0], law.design.agents[0], rng, design=law.design)
    assert res.max() < 1e-9, f"n = {n}: max relative residual {res.max():.3g}"


@pytest.mark.parametrize("n", [2, 3])
@pytest.mark.parametrize("mutation", [{"gamma_scale": 1.05}, {"thd_scale": 0.99}])
def test_identity_detects_a_wrong_law(n, mutation):
    """The check is sensitive: a 1-5 % error in the update law breaks the identity."""
    law = synth.derive(synth.load_spec(SPECS / "bench_chain.yaml"), order=n)
    rng = np.random.default_rng(7)
    res = lyapunov_residuals(law.agents[0], law.design.agents[0], rng, points=40,
                             design=law.design, **mutation)
    assert np.median(res) > 1e-6
