"""The tracking-law families (synth.families): spec keys, a hand-written n = 2 law per family,
the Lyapunov identity at n = 1..6, the independent SymPy derivation at n <= 3 and the C.

Certificates, with V = 1/2 sum e_k^2 + 1/2 (theta - thhat)^T Gamma^-1 (theta - thhat):
  Nussbaum families (paper, nussbaum):    V' = (g N(chi) + 1) chi' - sum c_k e_k^2;
  known-gain families (tuning-functions, ppc-known-gain), with g = b:  V' = -sum c_k e_k^2.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from test_lyapunov import lyapunov_residuals
from test_sympy_agreement import _check_design

import synth
from synth import families
from synth.cli import main
from synth.emit.cache import cached_wrapper
from synth.errors import SpecError
from synth.evaluate import evaluate
from synth.law import strategies, sympy_law
from synth.spec import expr as ex

SPECS = Path(__file__).resolve().parents[1] / "specs"
FOUR = ("paper", "tuning-functions", "nussbaum", "ppc-known-gain")
KNOWN_GAIN = ("tuning-functions", "ppc-known-gain")
# every family that divides by the nominal gain b_i (command-filtered: tests/test_families_command_filtered.py)
DIVIDES_BY_GAIN = KNOWN_GAIN + ("command-filtered",)
GAIN = "1.5 + 0.3*cos(x1) + 0.1*sin(t)"


def chain_spec(family: str, gain: str | None = GAIN) -> synth.PlantSpec:
    """specs/bench_chain.yaml under ``law: family`` with the nominal gain ``gain``."""
    text = (SPECS / "bench_chain.yaml").read_text()
    text = text.replace("\nagents:", f"\nlaw: {family}\nagents:", 1)
    if gain is not None:
        text = text.replace("    filter_c: 4\n", f"    filter_c: 4\n    gain: {gain}\n", 1)
    return synth.loads_spec(text, "bench_chain.yaml")


# ----------------------------------------------------------------------------- the spec

def test_the_registry_lists_the_four_families_default_first():
    assert families.names()[:1] == ("paper",)
    assert set(FOUR) <= set(families.names())
    for name in FOUR:
        f = families.get(name)
        assert f.has_chi == (f.channel == "nussbaum") and ("chi" in f.states) == f.has_chi
        assert f.needs_gain == (name in KNOWN_GAIN)
        assert f.certificate and f.steps


def test_law_defaults_to_paper_and_takes_a_string_or_a_mapping():
    text = (SPECS / "bench_chain.yaml").read_text()
    assert synth.loads_spec(text).at_order(2).law == "paper"
    for form in ("nussbaum", "{family: nussbaum}"):
        spec = synth.loads_spec(text.replace("\nagents:", f"\nlaw: {form}\nagents:", 1))
        assert spec.at_order(2).law == "nussbaum"


@pytest.mark.parametrize("law, field, words", [
    ("lowcomplexity", "law", ["unknown law family", "paper", "tuning-functions", "nussbaum", "ppc-known-gain"]),
    ("{family: nope}", "law.family", ["unknown law family", "paper"]),
    ("{gain: 1}", "law.family", ["is missing"]),
    ("{family: nussbaum, k: 2}", "law.k", ["takes no parameters"]),
    ("3", "law", ["unknown law family"]),
])
def test_bad_law_is_one_clear_line(law, field, words):
    text = (SPECS / "bench_chain.yaml").read_text().replace("\nagents:", f"\nlaw: {law}\nagents:", 1)
    with pytest.raises(SpecError) as info:
        synth.loads_spec(text)
    msg = str(info.value)
    assert info.value.field == field and "\n" not in msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize("family", DIVIDES_BY_GAIN)
def test_known_gain_families_refuse_a_spec_without_gain(family):
    with pytest.raises(SpecError) as info:
        chain_spec(family, gain=None)
    msg = str(info.value)
    assert "chain" in msg and family in msg and "gain" in info.value.field and "\n" not in msg


def test_cli_refuses_a_missing_gain_with_exit_2_and_one_line(tmp_path, capsys):
    text = (SPECS / "bench_chain.yaml").read_text().replace("\nagents:", "\nlaw: tuning-functions\nagents:", 1)
    spec = tmp_path / "nogain.yaml"
    spec.write_text(text)
    assert main(["--plant", str(spec), "--order", "2", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "tuning-functions" in err and "chain" in err, err
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("gain, words", [("x9", ["x9"]), ("chi", ["chi"]), ("__import__('os')", [])])
def test_gain_is_parsed_by_the_whitelist(gain, words):
    with pytest.raises(SpecError) as info:
        chain_spec("tuning-functions", gain=gain).at_order(2)
    for w in words:
        assert w in str(info.value)


def test_the_sympy_guard_is_the_law_guard():
    assert (sympy_law.GAIN_MIN, sympy_law.GAIN_MAX) == (strategies.GAIN_MIN, strategies.GAIN_MAX)


# ----------------------------------------------------------------------------- a law by hand, n = 2

PAPER_LIKE = """
name: hand2
order: 2
leader: sin(t)
law: {family}
performance:
  rho:   {{p0: 2.0, pinf: 0.03}}
  beta2: {{p0: 2.4, pinf: 0.03}}
  iota: 1
  lambda: 2
agents:
  - {{name: a, d: 1, phi: {{1: [sin(x1)], 2: [x1*x2]}}, c: [1.5, 0.7], gamma: 2, filter_c: 4,
     gain: 1 + 0.2*cos(x2**2)}}
graph:
  leader: {{a: 1}}
"""


def hand_law_n2(family: str, t, x, yh, th, chi, nu):
    """The law of PAPER_LIKE's agent, written out by hand (Table I, corrected, at n = 2):
    phi_1 = sin x1, phi_2 = x1 x2, c = (1.5, 0.7), Gamma = 2, b = 1 + 0.2 cos(x2^2)."""
    c1, c2, G = 1.5, 0.7, 2.0
    ppc = family in ("paper", "ppc-known-gain")
    nuss = family in ("paper", "nussbaum")
    dec = 2.37 * math.exp(-t)
    b0, b1, b2 = dec + 0.03, -dec, dec          # beta_2 and its derivatives
    x1, x2 = x
    eps = x1 - yh[0]
    if ppc:
        z = eps / b0
        L = math.log((1 + z) / (1 - z))
        e1, mu = L, 2 / (b0 * (1 - z * z))
        f = (1 - z * z) * L / 2                 # e1 / (mu b0)
        alpha1 = -c1 * e1 / mu - th * math.sin(x1) + z * b1
        # d(e1/mu)/d eps = 1 - z L; d(e1/mu)/d beta = f - z (1 - z L); drift z beta' = eps beta'/beta
        da_dx1 = -c1 * (1 - z * L) - th * math.cos(x1) + b1 / b0
        da_dy = c1 * (1 - z * L) - b1 / b0
        da_db0 = -c1 * (f - z * (1 - z * L)) - z * b1 / b0
        da_db1 = z
    else:
        e1, mu = eps, 1.0
        alpha1 = -c1 * e1 - th * math.sin(x1)
        da_dx1 = -c1 - th * math.cos(x1)
        da_dy, da_db0, da_db1 = c1, 0.0, 0.0
    da_dth = -math.sin(x1)
    e2 = x2 - alpha1 - yh[1]
    om2 = x1 * x2 - da_dx1 * math.sin(x1)
    tau2 = mu * e1 * math.sin(x1) + om2 * e2
    known = da_dx1 * x2 + da_dy * yh[1] + da_db0 * b1 + da_db1 * b2
    ubar = c2 * e2 + mu * e1 + th * om2 - known - da_dth * G * tau2 - nu
    if nuss:
        u, chi_dot = math.exp(chi * chi) * math.sin(math.pi * chi / 2) * ubar, e2 * ubar
    else:
        u, chi_dot = -ubar / (1 + 0.2 * math.cos(x2 * x2)), 0.0
    return np.array([u, ubar, chi_dot, G * tau2, e1, e2, alpha1])


@pytest.mark.parametrize("family", FOUR)
def test_derived_law_equals_the_law_written_by_hand(family):
    law = synth.derive(synth.loads_spec(PAPER_LIKE.format(family=family), "hand2.yaml")).agents[0]
    rng = np.random.default_rng(5)
    for _ in range(60):
        t = rng.uniform(0, 3)
        beta = 2.37 * math.exp(-t) + 0.03
        yh = rng.normal(size=2)
        x = np.array([yh[0] + beta * rng.uniform(-0.9, 0.9), rng.normal()])
        th, chi, nu = rng.normal(), rng.uniform(-1.5, 1.5), rng.normal()
        u, ubar, chid, thd, e, alpha, _ = law.control(t, x, yh, [th], chi, nu)
        got = np.array([float(u), float(ubar), float(chid), float(thd), *np.array(e).ravel(), float(alpha)])
        want = hand_law_n2(family, t, x, yh, th, chi, nu)
        np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())


def test_hand_law_tells_the_families_apart():
    """Not vacuous: the four hand-written laws differ at a generic point."""
    pt = (0.4, np.array([0.3, -0.2]), np.array([0.1, 0.5]), 0.3, 0.6, 0.2)
    us = {f: hand_law_n2(f, *pt)[0] for f in FOUR}
    assert len({round(v, 9) for v in us.values()}) == 4, us


# ----------------------------------------------------------------------------- the certificate

def known_gain_residuals(law, agent, design, rng, points=60, g_scale=1.0):
    """Relative residuals of V' = -sum c_k e_k^2 along the loop with g = g_scale * b(x, t)."""
    n, d = law.n, law.d
    f = law.control_raw
    x, yh, nu = ca.SX.sym("x", n), ca.SX.sym("y", n), ca.SX.sym("nu")
    beta, th, chi, t = ca.SX.sym("b", n + 1), ca.SX.sym("th", d), ca.SX.sym("chi"), ca.SX.sym("t")
    theta = ca.SX.sym("theta", d)
    out = f(x=x, yhat=yh, nu=nu, beta=beta, theta_hat=th, chi=chi, t=t)
    e = out["e"]
    Ginv = ca.DM(np.linalg.inv(np.array(law.gamma)))
    tt = theta - th
    V = 0.5 * ca.dot(e, e) + 0.5 * ca.mtimes([tt.T, Ginv, tt])
    env = {f"x{k + 1}": x[k] for k in range(n)}
    phi = [ca.vertcat(*[ex.to_casadi(p, env) for p in row]) for row in agent.phi]
    g = g_scale * ex.to_casadi(agent.gain, {**env, "t": t})
    xdot = [x[k + 1] + ca.dot(theta, phi[k]) for k in range(n - 1)]
    xdot.append(g * out["u"] + ca.dot(theta, phi[n - 1]))
    state = ca.vertcat(x, yh, beta, th)
    field = ca.vertcat(*xdot, *[yh[k + 1] for k in range(n - 1)], nu,
                       *[beta[j + 1] for j in range(n)], 0, out["theta_hat_dot"])
    # g u + ubar = 0 cancels e_n (g u + ubar) in V': the residual is measured against that term's size.
    check = ca.Function("check", [x, yh, nu, beta, th, chi, theta, t],
                        [ca.jtimes(V, state, field), e, e[n - 1] * out["ubar"]])
    c = np.array(law.c)
    res = []
    perf, iota = design.beta2, design.iota
    while len(res) < points:
        tv = rng.uniform(0.0, 1.0)
        bv = np.array([perf.value(tv, iota, j) for j in range(n + 1)])
        yv = rng.uniform(-1, 1, n)
        xv = rng.uniform(-1, 1, n)
        xv[0] = yv[0] + rng.uniform(-0.95, 0.95) * bv[0]
        vdot, ev, cancel = check(xv, yv, rng.uniform(-3, 3), bv, rng.uniform(-1, 1, d), 0.0,
                                 rng.uniform(-1, 1, d), tv)
        vdot, ev, cancel = float(vdot), np.array(ev).ravel(), float(cancel)
        rhs = -float(np.sum(c * ev ** 2))
        if not (np.isfinite(vdot) and np.isfinite(rhs)):
            continue
        res.append(abs(vdot - rhs) / max(abs(vdot), abs(rhs), abs(cancel), 1e-300))
    return np.array(res)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("family", ["nussbaum", "paper"])
def test_identity_nussbaum_families(family, n):
    law = synth.derive(chain_spec(family), order=n)
    res = lyapunov_residuals(law.agents[0], law.design.agents[0], np.random.default_rng(n), points=60,
                             design=law.design)
    assert res.max() < 1e-9, f"{family} n = {n}: max relative residual {res.max():.3g}"


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
@pytest.mark.parametrize("family", KNOWN_GAIN)
def test_identity_known_gain_families(family, n):
    law = synth.derive(chain_spec(family), order=n)
    res = known_gain_residuals(law.agents[0], law.design.agents[0], law.design, np.random.default_rng(n))
    assert res.max() < 1e-9, f"{family} n = {n}: max relative residual {res.max():.3g}"


@pytest.mark.parametrize("family", KNOWN_GAIN)
def test_known_gain_identity_detects_a_wrong_gain(family):
    """The check is sensitive: the true g 2 % off the nominal b breaks V' = -sum c e^2."""
    law = synth.derive(chain_spec(family), order=3)
    res = known_gain_residuals(law.agents[0], law.design.agents[0], law.design, np.random.default_rng(1),
                               points=30, g_scale=1.02)
    assert np.median(res) > 1e-6


# ----------------------------------------------------------------------------- SymPy, n <= 3

@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("family", FOUR[1:])
def test_sympy_derivation_agrees(family, n):
    _check_design(chain_spec(family).at_order(n), seed=30 + n)


# ----------------------------------------------------------------------------- the C

def _family_n3(family: str) -> synth.DerivedLaw:
    text = (Path(__file__).resolve().parent / "data" / "families_n3.yaml").read_text()
    return synth.derive(synth.loads_spec(text.replace("law: tuning-functions", f"law: {family}", 1),
                                         "fam3.yaml"))


@pytest.mark.parametrize("family", FOUR)
def test_c_matches_casadi(family):
    law = _family_n3(family)
    mod = cached_wrapper(law)
    has_chi = families.get(family).has_chi
    assert ("chi" in mod.STATE_DTYPE.names) == has_chi
    assert ("chi_dot" in mod.CONTROL_DTYPE.names) == has_chi
    rng = np.random.default_rng(11)
    worst = 0.0
    for a, w in zip(law.agents, mod.AGENTS):
        for _ in range(40):
            t = rng.uniform(0, 2)
            beta = law.design.beta2.value(t, law.design.iota)
            yh = rng.normal(size=3)
            x = np.array([yh[0] + beta * rng.uniform(-0.9, 0.9), *rng.normal(size=2)])
            th, chi, nu = rng.normal(size=a.d), rng.uniform(-1, 1), rng.normal()
            want = [np.array(v, dtype=float).ravel() for v in a.control(t, x, yh, th, chi, nu)]
            st, got = w.control_status(t, x, yh, th, chi, nu)
            assert st == 0
            pairs = [(got.u, want[0]), (got.ubar, want[1]), (got.chi_dot, want[2]),
                     (got.theta_hat_dot, want[3]), (got.e, want[4]), (got.alpha, want[5])]
            for g, wv in pairs:
                g, wv = np.atleast_1d(np.asarray(g, float)), np.atleast_1d(wv)
                scale = np.maximum(np.abs(wv), 1e-300)
                worst = max(worst, float(np.max(np.abs(g - wv) / np.maximum(scale, 1e-12))))
    assert worst < 1e-12, worst


@pytest.mark.parametrize("family", DIVIDES_BY_GAIN)
def test_c_withdraws_u_where_the_known_gain_vanishes(family, tmp_path):
    """b_i = x1: at x1 = 0 (or tiny) the C returns NONFINITE_OUTPUT with u = 0, never NaN."""
    text = (SPECS / "bench_chain.yaml").read_text().replace("\nagents:", f"\nlaw: {family}\nagents:", 1)
    text = text.replace("    filter_c: 4\n", "    filter_c: 4\n    gain: x1\n", 1)
    law = synth.derive(synth.loads_spec(text, "bench_chain.yaml"), order=2)
    w = cached_wrapper(law).AGENTS[0]
    for x1 in (0.0, 1e-9, -1e-7):
        st, got = w.control_status(0.5, [x1, 0.1], [x1 + 0.01, 0.0], [0.1, 0.2], 0.0, 0.3)
        assert st == 3 and got.u == 0.0 and got.ubar == 0.0, (x1, st, got)
    st, got = w.control_status(0.5, [0.2, 0.1], [0.21, 0.0], [0.1, 0.2], 0.0, 0.3)
    assert st == 0 and math.isfinite(got.u) and got.u != 0.0
    # a non-finite gain (exp overflows) is withdrawn too, not applied as u = -ubar/inf = 0
    inf_law = synth.derive(synth.loads_spec(text.replace("gain: x1", "gain: exp(x2**2)"), "bench_chain.yaml"),
                           order=2)
    st, got = cached_wrapper(inf_law).AGENTS[0].control_status(0.5, [0.2, 30.0], [0.21, 0.0], [0.1, 0.2], 0.0, 0.3)
    assert st == 3 and got.u == 0.0, (st, got)
    # synth eval agrees, with every backend
    for backend in ("casadi", "sympy", "c"):
        point = {"t": 0.5, "x": [0.0, 0.1], "yhat": [math.sin(0.5), math.cos(0.5)], "theta_hat": [0.1, 0.2]}
        rec = evaluate(law.design, 1, point, backend=backend)
        assert rec["status"] == "nonfinite_output" and rec["u"] == 0.0 and "chi_dot" not in rec, (backend, rec)


# ----------------------------------------------------------------------------- report, benchmark

@pytest.mark.parametrize("family", KNOWN_GAIN + ("nussbaum",))
def test_report_states_the_family_and_its_certificate(family):
    from synth.analysis.report import render_report
    law = synth.derive(chain_spec(family), order=2)
    text = render_report(law, samples=5)
    f = families.get(family)
    assert f"## The tracking law: `{family}`" in text and f.certificate_tex in text
    agent = text.split("## Agent 1")[1]
    assert (r"u_{1} = -\frac{\bar u_{1}}{b_{1}}" in agent) == f.needs_gain
    assert (r"u_{1} = N(\chi_{1})" in agent) == f.has_chi
    assert (r"\zeta_{1} =" in agent) == f.has_funnel


def test_derive_benchmark_prints_a_row_per_family():
    import subprocess
    import sys
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, str(root / "benchmarks" / "derive.py"), "--max-order", "2", "--naive-max", "0",
                        "--family-max", "2"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    rows = [line for line in r.stdout.splitlines() if line.startswith("| ") and "n = 1" not in line]
    for name in families.names():
        assert any(row.startswith(f"| {name} |") for row in rows), r.stdout
