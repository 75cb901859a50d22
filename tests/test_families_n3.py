"""`synth eval` of the law families against an independent implementation, at n = 3.

tests/data/families_n3.yaml: three third-order agents on a cycle (1 -> 2 -> 3 -> 1), agent 1
pinned, each with a nominal gain b_i(x, t). Its `law:` is set to tuning-functions, nussbaum and
ppc-known-gain in turn, and `synth eval` (the CLI, backends casadi and c) must print u,
theta_hat_dot, nu (and chi_dot for nussbaum only) equal to the implementation below to 1e-9.

The implementation below is written from the formulas of the tracking-law families (the
paper's Table I, corrected, with e_1 = x_1 - yhat and mu = 1 for the identity transform, and
u = -ubar / b for the known gain): the regressors, gains and graph are typed in again by hand,
every quantity is one explicit SymPy expression and every partial one ``sympy.diff``. It shares
no code with synth (not its spec parser, its expression IR or its SymPy derivation).
"""

from __future__ import annotations

import json
import math
from functools import cache
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from synth.cli import main

SPEC = Path(__file__).resolve().parent / "data" / "families_n3.yaml"
FAMILIES = ("tuning-functions", "nussbaum", "ppc-known-gain")
N = 3
RHO = (3.0, 0.05)           # p0, pinf of rho(t)
BETA = (2.5, 0.05)          # of beta_2(t)
IOTA, LAM = 1.0, 2.0


def _agents():
    """The spec's agents, by hand: phi_k(x) (lists of d entries), c, Gamma, b(x, t), filter gain."""
    return [
        dict(phi=lambda x: [[sp.sin(x[0])], [x[1]], [x[0] * x[2]]], c=[1, 1.5, 2], G=[[0.5]],
             gain=lambda x, t: 1 + 0.2 * sp.cos(x[0] * x[1]), filter_c=3.0, nbrs={3: 1.3}, b=1.0),
        dict(phi=lambda x: [[sp.sin(x[0]), x[0]], [x[1], sp.cos(x[0])], [x[2], x[1] * x[0]]],
             c=[1.2, 1, 0.8], G=[[0.5, 0.1], [0.1, 0.3]],
             gain=lambda x, t: -0.8 - 0.1 * sp.sin(x[2] + t), filter_c=3.0, nbrs={1: 1.0}, b=0.0),
        dict(phi=lambda x: [[x[0] ** 2], [x[0] * x[1]], [sp.sin(x[2])]], c=[1, 1, 1], G=[[2.0]],
             gain=lambda x, t: 2 + sp.exp(-t) * x[0] ** 2, filter_c=3.0, nbrs={2: 0.7}, b=0.0),
    ]


def _funnel(p, t, j=0):
    """p(t) = (p0 - pinf) exp(-iota t) + pinf and its j-th derivative."""
    return (p[0] - p[1]) * (-IOTA) ** j * math.exp(-IOTA * t) + (p[1] if j == 0 else 0.0)


@cache
def independent_law_of(index: int, family: str):
    return independent_law(_agents()[index], family)


def independent_law(agent: dict, family: str):
    """The tracking law of one agent as a numeric function of (t, x, yhat, theta_hat, chi, nu)."""
    ppc = family == "ppc-known-gain"
    nussbaum = family == "nussbaum"
    t, chi, nu = sp.symbols("t chi nu", real=True)
    x = sp.symbols("x1:4", real=True)
    yh = sp.symbols("yh0:3", real=True)
    be = sp.symbols("be0:4", real=True)         # beta^(0..3), independent, d/dt be_j = be_{j+1}
    G = sp.Matrix(agent["G"])
    d = G.shape[0]
    th = sp.Matrix(sp.symbols(f"th1:{d + 1}", real=True))
    phi = [sp.Matrix(row) for row in agent["phi"](x)]
    c = agent["c"]
    eps = x[0] - yh[0]
    if ppc:
        zeta = eps / be[0]
        e = [sp.log((1 + zeta) / (1 - zeta))]
        mu = 2 / (be[0] * (1 - zeta ** 2))
        drift = zeta * be[1]
    else:
        e, mu, drift = [eps], sp.Integer(1), sp.Integer(0)
    alpha = [-c[0] * e[0] / mu - (th.T * phi[0])[0] + drift]
    tau = [mu * e[0] * phi[0]]
    dth = []
    ubar = None
    for k in range(2, N + 1):
        a = alpha[-1]
        dx = [sp.diff(a, x[j]) for j in range(k - 1)]
        dy = [sp.diff(a, yh[j]) for j in range(k - 1)]
        db = [sp.diff(a, be[j]) for j in range(k)]
        dt_ = sp.Matrix([sp.diff(a, v) for v in th])
        ek = x[k - 1] - a - yh[k - 1]
        om = phi[k - 1] - sum((dx[j] * phi[j] for j in range(k - 1)), sp.zeros(d, 1))
        tk = tau[-1] + om * ek
        known = (sum(dx[j] * x[j + 1] for j in range(k - 1)) + sum(dy[j] * yh[j + 1] for j in range(k - 1))
                 + sum(db[j] * be[j + 1] for j in range(k)))
        couple = mu * e[0] if k == 2 else e[-1]
        cross = sum(((dth[j - 2].T * G * om)[0] * e[j - 1] for j in range(2, k)), sp.Integer(0))
        adapt = (dt_.T * G * tk)[0]
        if k < N:
            alpha.append(-c[k - 1] * ek - couple - (th.T * om)[0] + known + adapt + cross)
        else:       # ubar = -alpha_n - nu, the cross term with the sign of -alpha_n
            ubar = c[k - 1] * ek + couple + (th.T * om)[0] - known - adapt - cross - nu
        e.append(ek)
        tau.append(tk)
        dth.append(dt_)
    if nussbaum:
        u = sp.exp(chi ** 2) * sp.sin(sp.pi * chi / 2) * ubar
        chi_dot = e[-1] * ubar
    else:
        u = -ubar / agent["gain"](x, t)
        chi_dot = sp.Integer(0)
    thd = G * tau[-1]
    f = sp.lambdify([t, x, yh, be, list(th), chi, nu], [u, *thd, chi_dot], modules="math", cse=True)

    def law(tv, xv, yv, thv, chiv, nuv):
        bev = [_funnel(BETA, tv, j) for j in range(4)]
        out = f(tv, list(xv), list(yv), bev, list(thv), chiv, nuv)
        return {"u": out[0], "theta_hat_dot": list(out[1:1 + d]), "chi_dot": out[-1]}
    return law


def independent_nu(agent: dict, t: float, yhat, nbr: dict) -> float:
    """The filter input nu_i = -(c_i/rho) M O (the proof's form), with y0 = sin t."""
    z = []
    for m in range(N):
        zm = sum(w * (yhat[m] - nbr[j][m]) for j, w in agent["nbrs"].items())
        zm += agent["b"] * (yhat[m] - math.sin(t + m * math.pi / 2))
        z.append(zm)
    zbar = sum(math.comb(N - 1, k) * LAM ** k * z[N - 1 - k] for k in range(N))
    rho = _funnel(RHO, t)
    zf = zbar / rho
    return -(agent["filter_c"] / rho) * math.log((1 + zf) / (1 - zf)) / (1 - zf ** 2)


def _points(rng, count):
    """Points inside both funnels (|zbar/rho| < 1 checked by the caller through nu)."""
    for _ in range(count):
        t = float(rng.uniform(0.0, 2.0))
        ref = [math.sin(t + m * math.pi / 2) for m in range(N)]
        states = {j: [r + 0.05 * float(rng.normal()) for r in ref] for j in (1, 2, 3)}
        yield t, states


def _close(got, want, what):
    got, want = np.atleast_1d(np.asarray(got, float)), np.atleast_1d(np.asarray(want, float))
    err = np.abs(got - want) / np.maximum(np.abs(want), 1e-300 + 1e-12 * np.max(np.abs(want)))
    assert np.all(np.isfinite(got)) and err.max() < 1e-9, f"{what}: got {got}, want {want} (rel {err.max():.2e})"


@pytest.fixture(scope="module")
def specs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fam3")
    out = {}
    for family in FAMILIES:
        path = tmp / f"fam3_{family.replace('-', '_')}.yaml"
        path.write_text(SPEC.read_text().replace("law: tuning-functions", f"law: {family}", 1))
        out[family] = path
    return out


@pytest.mark.parametrize("backend", ["casadi", "c"])
@pytest.mark.parametrize("family", FAMILIES)
def test_synth_eval_matches_an_independent_implementation(specs, family, backend, tmp_path, capsys):
    agents = _agents()
    rng = np.random.default_rng(17)
    laws = [independent_law_of(i, family) for i in range(len(agents))]
    checked = 0
    for p, (t, states) in enumerate(_points(rng, 2)):
        for i, agent in enumerate(agents, 1):
            x = [states[i][0] + 0.3 * float(rng.uniform(-1, 1)), float(rng.normal()), float(rng.normal())]
            th = [float(v) for v in rng.normal(size=len(agent["G"]))]
            chi = float(rng.uniform(-1, 1))
            point = {"t": t, "x": x, "yhat": states[i], "theta_hat": th, "chi": chi,
                     "neighbors": {str(j): states[j] for j in agent["nbrs"]}}
            path = tmp_path / f"p{p}_{i}.json"
            path.write_text(json.dumps(point))
            rc = main(["eval", "--plant", str(specs[family]), "--agent", str(i), "--at", str(path),
                       "--backend", backend])
            captured = capsys.readouterr()
            assert rc == 0, captured.err
            rec = json.loads(captured.out)
            assert rec["status"] == "ok", rec
            assert ("chi_dot" in rec) == (family == "nussbaum"), sorted(rec)
            nu = independent_nu(agent, t, states[i], {j: states[j] for j in agent["nbrs"]})
            want = laws[i - 1](t, x, states[i], th, chi, nu)
            where = f"{family} {backend} agent {i} point {p}"
            _close(rec["nu"], nu, f"{where} nu")
            _close(rec["u"], want["u"], f"{where} u")
            _close(rec["theta_hat_dot"], want["theta_hat_dot"], f"{where} theta_hat_dot")
            if family == "nussbaum":
                _close(rec["chi_dot"], want["chi_dot"], f"{where} chi_dot")
            checked += 1
    assert checked == 6


def test_the_independent_implementation_can_fail(specs, tmp_path, capsys):
    """The comparison is not vacuous: the paper's law (PPC and Nussbaum) differs from each."""
    agent = _agents()[0]
    t, states = next(_points(np.random.default_rng(3), 1))
    point = {"t": t, "x": [states[1][0] + 0.1, 0.2, -0.3], "yhat": states[1], "theta_hat": [0.3], "chi": 0.4,
             "neighbors": {"3": states[3]}}
    path = tmp_path / "p.json"
    path.write_text(json.dumps(point))
    spec = tmp_path / "paper_fam3.yaml"
    spec.write_text(SPEC.read_text().replace("law: tuning-functions", "law: paper", 1))
    assert main(["eval", "--plant", str(spec), "--agent", "1", "--at", str(path)]) == 0
    rec = json.loads(capsys.readouterr().out)
    nu = independent_nu(agent, t, states[1], {3: states[3]})
    for family in FAMILIES:
        want = independent_law_of(0, family)(t, point["x"], states[1], [0.3], 0.4, nu)
        assert abs(rec["u"] - want["u"]) > 1e-3 * abs(want["u"]), family
