"""The saturation strategies (law: {family: F, saturation: auxiliary | smooth}): their certificates
at random points (and failing for a perturbed law), each against a law written by hand at n = 2,
SymPy, CasADi and the C agreeing, the refusals, and the strategies through the downstream commands.

Certificates (synth.families.saturation), with V = 1/2 sum e_k^2 + 1/2 theta_tilde^T Gamma^-1 theta_tilde
and e taken on the reference yhat + lambda_1 where the strategy has the auxiliary system:
  auxiliary, Nussbaum channel:   V' = (g N(chi) + 1) chi' - sum c_k e_k^2, for any g;
  auxiliary, known gain (g = b): V' = -sum c_k e_k^2;
  smooth, Nussbaum channel:      V' = (g h N(chi) + 1) chi' - sum c_k e_k^2, h = u / (N(chi) ubar).
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from test_families import PAPER_LIKE, hand_law_n2

import synth
from synth import families
from synth.cli import main
from synth.emit.cache import cached_wrapper
from synth.errors import SpecError
from synth.law.sympy_law import derive_sympy
from synth.spec import expr as ex

ROOT = Path(__file__).resolve().parents[1]
SPECS = ROOT / "specs"
GAIN = "1.5 + 0.3*cos(x1)"
U_MAX = 5.0                      # small, so that a good share of the random points saturate
COVERED = [("paper", "auxiliary"), ("nussbaum", "auxiliary"), ("tuning-functions", "auxiliary"),
           ("ppc-known-gain", "auxiliary"), ("paper", "smooth"), ("nussbaum", "smooth"),
           ("command-filtered", "auxiliary")]
# the tuning-function recursion's strategies (the hand-written base law of tests/test_families.py)
RECURSION = [fs for fs in COVERED if fs[0] != "command-filtered"]


def chain_spec(family: str, saturation: str, u_max: float = U_MAX, extra: str = "") -> synth.PlantSpec:
    text = (SPECS / "bench_chain.yaml").read_text()
    text = text.replace("\nagents:", f"\nu_max: {u_max}\nlaw: {{family: {family}, saturation: {saturation}{extra}}}"
                        "\nagents:", 1)
    text = text.replace("    filter_c: 4\n", f"    filter_c: 4\n    gain: {GAIN}\n", 1)
    return synth.loads_spec(text, "bench_chain.yaml")


def _nussbaum(chi: float) -> float:
    return math.exp(chi * chi) * math.sin(math.pi * chi / 2)


# ----------------------------------------------------------------------------- the certificates

# long: one closed-loop vector field (plant, filter reference, funnel, estimator, chi and w) and its random points.
def residuals(law: synth.DerivedLaw, rng: np.random.Generator, points: int = 60, *, w_scale: float = 1.0,
              chi_scale: float = 1.0) -> tuple[np.ndarray, float]:
    """Relative residuals of the strategy's certificate at random points, and the share of points
    where the strategy acts. ``w_scale`` / ``chi_scale`` perturb the law's lambda' and chi'."""
    a, design = law.agents[0], law.design
    family = families.of(design.law, design.law_saturation)
    n, d = law.n, a.d
    x, yh, nu = ca.SX.sym("x", n), ca.SX.sym("y", n), ca.SX.sym("nu")
    beta, th, chi, t = ca.SX.sym("b", n + 1), ca.SX.sym("th", d), ca.SX.sym("chi"), ca.SX.sym("t")
    w = ca.SX.sym("w", a.nw)
    theta, gs = ca.SX.sym("theta", d), ca.SX.sym("g")
    extra = {"w": w} if a.nw else {}
    out = a.control_raw(x=x, yhat=yh, nu=nu, beta=beta, theta_hat=th, chi=chi, t=t, **extra)
    e = out["e"]
    tt = theta - th
    V = 0.5 * ca.dot(e, e) + 0.5 * ca.mtimes([tt.T, ca.DM(np.linalg.inv(np.array(a.gamma))), tt])
    env = {f"x{k + 1}": x[k] for k in range(n)}
    phi = [ca.vertcat(*[ex.to_casadi(p, env) for p in row]) for row in design.agents[0].phi]
    # the known-gain certificate holds with g = b; the Nussbaum ones for any g
    g = ex.to_casadi(design.agents[0].gain, {**env, "t": t}) if family.needs_gain else gs
    xdot = [x[k + 1] + ca.dot(theta, phi[k]) for k in range(n - 1)] + [g * out["u"] + ca.dot(theta, phi[n - 1])]
    state = ca.vertcat(x, yh, beta, th, chi, w)
    field = ca.vertcat(*xdot, *[yh[k + 1] for k in range(n - 1)], nu, *[beta[j + 1] for j in range(n)], 0,
                       out["theta_hat_dot"], out["chi_dot"],
                       w_scale * out["w_dot"] if a.nw else ca.SX(0, 1))
    f = ca.Function("check", [x, yh, nu, beta, th, chi, w, theta, gs, t],
                    [ca.jtimes(V, state, field), e, out["chi_dot"], out["u"], out["ubar"],
                     e[n - 1] * out["ubar"]])
    c = np.array(a.c)
    res, saturated = [], 0
    while len(res) < points:
        tv = rng.uniform(0.0, 1.0)
        bv = np.array([design.beta2.value(tv, design.iota, j) for j in range(n + 1)])
        yv, xv = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
        wv = rng.uniform(-0.3, 0.3, a.nw)
        xv[0] = yv[0] + (wv[-n] if family.saturation == "auxiliary" else 0.0) + rng.uniform(-0.95, 0.95) * bv[0]
        chiv, gv = rng.uniform(-1.5, 1.5), rng.choice([-1, 1]) * rng.uniform(0.3, 2.0)
        vdot, ev, chid, u, ubar, scale = (np.array(v, float).ravel()
                                          for v in f(xv, yv, rng.uniform(-3, 3), bv, rng.uniform(-1, 1, d), chiv,
                                                     wv, rng.uniform(-1, 1, d), gv, tv))
        # V does not read chi: a wrong chi' shows in the certificate's right-hand side
        vdot, chid, u, ubar = float(vdot[0]), chi_scale * float(chid[0]), float(u[0]), float(ubar[0])
        cross = -float(np.sum(c * ev ** 2))
        if family.needs_gain:
            rhs = cross
        else:
            v = _nussbaum(chiv) * ubar
            h = u / v if family.saturation == "smooth" and v != 0 else 1.0
            rhs = (gv * h * _nussbaum(chiv) + 1) * chid + cross
        if not (np.isfinite(vdot) and np.isfinite(rhs)):
            continue
        saturated += abs(u) >= 0.5 * design.u_max          # where the strategy acts (tanh: well off its linear part)
        res.append(abs(vdot - rhs) / max(abs(vdot), abs(rhs), abs(float(scale[0])), 1e-300))
    return np.array(res), saturated / points


@pytest.mark.parametrize("n", [1, 2, 3])
@pytest.mark.parametrize("family,saturation", COVERED)
def test_the_certificate_holds_at_random_points(family, saturation, n):
    law = synth.derive(chain_spec(family, saturation, u_max=1.0), order=n)
    res, share = residuals(law, np.random.default_rng(10 * n + len(family)))
    assert res.max() < 1e-9, f"{family} + {saturation} n = {n}: max relative residual {res.max():.3g}"
    assert share > 0.15, f"only {share:.0%} of the points saturate: the test would not see the strategy"


@pytest.mark.parametrize("family,saturation,perturb", [
    ("paper", "auxiliary", {"w_scale": 1.02}), ("paper", "auxiliary", {"chi_scale": 1.02}),
    ("tuning-functions", "auxiliary", {"w_scale": 1.02}), ("nussbaum", "smooth", {"chi_scale": 1.02}),
    ("command-filtered", "auxiliary", {"w_scale": 1.02})])
def test_the_certificate_check_fails_for_a_perturbed_law(family, saturation, perturb):
    law = synth.derive(chain_spec(family, saturation), order=2)
    res, _ = residuals(law, np.random.default_rng(3), points=30, **perturb)
    assert np.median(res) > 1e-6


def test_the_auxiliary_guard_is_what_carries_the_certificate():
    """Without the windup guard (chi' = e_n ubar, not e_n q) the identity fails where u saturates."""
    law = synth.derive(chain_spec("paper", "auxiliary"), order=2)
    a = law.agents[0]
    rng = np.random.default_rng(4)
    hits = 0
    for _ in range(40):
        t, yh, x = 0.3, rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)
        x[0] = yh[0] + 0.5 * law.design.beta2.value(t, law.design.iota)
        u, ubar, chid, *_ = a.control(t, x, yh, [0.1, 0.2], 1.2, 0.4, [0.0, 0.0])
        e2 = float(a.control(t, x, yh, [0.1, 0.2], 1.2, 0.4, [0.0, 0.0])[4][1])
        if abs(float(u)) >= U_MAX * 0.999:
            hits += 1
            assert abs(float(chid)) < abs(e2 * float(ubar)) * 0.999      # chi' is scaled down while clamped
            assert abs(float(u)) <= U_MAX * (1 + 1e-15)
    assert hits > 5


# ----------------------------------------------------------------------------- a law by hand, n = 2

def hand_saturated_n2(family: str, saturation: str, u_max: float, c_lam: float, t, x, yh, th, chi, nu, lam):
    """PAPER_LIKE's agent under ``saturation``, written by hand on the hand-written n = 2 law of
    tests/test_families.py: (u, ubar, chi', thhat', e1, e2, alpha1, lambda')."""
    nuss = family in ("paper", "nussbaum")
    if saturation == "smooth":
        out = hand_law_n2(family, t, x, yh, th, chi, nu)
        out[0] = u_max * math.tanh(out[0] / u_max)
        return out, np.zeros(0)
    l1, l2 = lam
    # the reference yhat + lambda_1: lambda_1' = -c l1 + l2, lambda_1'' = c^2 l1 - 2 c l2 (+ the deficit)
    yh_m = [yh[0] + l1, yh[1] - c_lam * l1 + l2]
    nu_m = nu + c_lam ** 2 * l1 - 2 * c_lam * l2
    out = hand_law_n2(family, t, x, yh_m, th, chi, nu_m)
    v, ubar, e2 = out[0], out[1], out[5]
    s = 1.0 if abs(v) <= u_max else u_max / abs(v)
    out[0] = s * v
    out[2] = e2 * s * ubar if nuss else 0.0
    return out, np.array([-c_lam * l1 + l2, -c_lam * l2 + ubar - s * ubar])


@pytest.mark.parametrize("family,saturation", RECURSION)
def test_the_derived_law_equals_the_law_written_by_hand(family, saturation):
    u_max, c_lam = 3.0, 1.7
    text = PAPER_LIKE.format(family=f"{{family: {family}, saturation: {saturation}"
                             + (f", c_lambda: {c_lam}}}" if saturation == "auxiliary" else "}"))
    law = synth.derive(synth.loads_spec(text.replace("order: 2\n", f"order: 2\nu_max: {u_max}\n"), "hand2.yaml"))
    a = law.agents[0]
    rng = np.random.default_rng(8)
    clamped = 0
    for _ in range(60):
        t = rng.uniform(0, 3)
        beta = 2.37 * math.exp(-t) + 0.03
        yh, lam = rng.normal(size=2), rng.normal(scale=0.3, size=2)
        x = np.array([yh[0] + (lam[0] if saturation == "auxiliary" else 0) + beta * rng.uniform(-0.9, 0.9),
                      rng.normal()])
        th, chi, nu = rng.normal(), rng.uniform(-1.5, 1.5), rng.normal()
        extra = (lam,) if a.nw else ()
        got = [np.array(v, float).ravel() for v in a.control(t, x, yh, [th], chi, nu, *extra)]
        want, w_dot = hand_saturated_n2(family, saturation, u_max, c_lam, t, x, yh, th, chi, nu, lam)
        flat = np.concatenate(got[:6])
        np.testing.assert_allclose(flat, want, rtol=1e-10, atol=1e-12 * np.abs(want).max())
        if a.nw:
            np.testing.assert_allclose(got[7], w_dot, rtol=1e-10, atol=1e-12)
        clamped += abs(want[0]) >= 0.999 * u_max
    assert clamped >= 10


def test_command_filtered_under_the_limit_equals_the_law_written_by_hand():
    """Farrell et al.'s magnitude limit on PAPER_LIKE's agent, n = 2: w = (x_2^c, xdot_2^c, xi_1, xi_2)."""
    u_max, c1, c2, G = 1.0, 1.5, 0.7, 2.0
    text = PAPER_LIKE.format(family="{family: command-filtered, saturation: auxiliary}")
    a = synth.derive(synth.loads_spec(text.replace("order: 2\n", f"order: 2\nu_max: {u_max}\n"), "h.yaml")).agents[0]
    assert a.nw == 4
    rng = np.random.default_rng(9)
    clamped = 0
    for _ in range(40):
        t, x, yh, th, nu = rng.uniform(0, 3), rng.normal(size=2), rng.normal(size=2), rng.normal(), rng.normal()
        w = rng.normal(size=4)
        b = 1 + 0.2 * math.cos(x[1] ** 2)
        v1 = x[0] - yh[0] - w[2]
        alpha1 = -c1 * (x[0] - yh[0]) - th * math.sin(x[0]) + yh[1]
        v2 = x[1] - w[0] - w[3]
        alpha2 = -c2 * (x[1] - w[0]) - th * x[0] * x[1] + w[1] - v1
        u0 = alpha2 / b
        u = min(max(u0, -u_max), u_max)
        w_dot = [w[1], 2500 * (alpha1 - w[0]) - 100 * w[1], -c1 * w[2] + w[3] + (w[0] - alpha1),
                 -c2 * w[3] + b * (u - u0)]
        got = [np.array(o, float).ravel() for o in a.control(t, x, yh, [th], 0.0, nu, w)]
        want = [u, -alpha2, 0.0, G * (math.sin(x[0]) * v1 + x[0] * x[1] * v2), v1, v2, alpha1]
        np.testing.assert_allclose(np.concatenate(got[:6]), want, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(got[7], w_dot, rtol=1e-10, atol=1e-12)
        clamped += abs(u0) > u_max
    assert clamped >= 10


# ----------------------------------------------------------------------------- SymPy, CasADi, C

def _points(law, rng, count):
    a, design = law.agents[0], law.design
    for _ in range(count):
        t = rng.uniform(0, 2)
        beta = design.beta2.value(t, design.iota)
        yh, lam = rng.normal(scale=0.8, size=law.n), rng.normal(scale=0.3, size=a.nw)
        x = rng.normal(scale=0.8, size=law.n)
        x[0] = yh[0] + (lam[0] if design.law_saturation == "auxiliary" else 0) + beta * rng.uniform(-0.9, 0.9)
        yield t, x, yh, rng.normal(size=a.d), rng.uniform(-1.5, 1.5), rng.normal(), lam


# n = 3: slow; and the PPC transform with the auxiliary system (paper, ppc-known-gain) is left at n <= 2:
# SymPy needs about 4 minutes each to lambdify its law on the moved reference (the certificate test
# above covers them at n = 3).
_PPC_AUX = {("paper", "auxiliary"), ("ppc-known-gain", "auxiliary")}
SYMPY_CASES = ([(f, s, 1) for f, s in COVERED]
               + [pytest.param(f, s, 2, marks=pytest.mark.slow) if (f, s) in _PPC_AUX else (f, s, 2)
                  for f, s in COVERED]
               + [pytest.param(f, s, 3, marks=pytest.mark.slow) for f, s in COVERED
                  if (f, s) not in _PPC_AUX])


@pytest.mark.parametrize("family,saturation,n", SYMPY_CASES)
def test_sympy_and_casadi_agree(family, saturation, n):
    design = chain_spec(family, saturation).at_order(n)
    law, sym = synth.derive(design), derive_sympy(design)[0]
    for t, x, yh, th, chi, nu, lam in _points(law, np.random.default_rng(n), 25):
        extra = (lam,) if law.agents[0].nw else ()
        want = np.concatenate([np.array(v, float).ravel()
                               for v in law.agents[0].control(t, x, yh, th, chi, nu, *extra)])
        got = np.concatenate([np.atleast_1d(np.array(v, float)).ravel()
                              for v in sym.control(t, x, yh, th, chi, nu, *extra)])
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12 * max(1.0, np.abs(want).max()))


@pytest.mark.parametrize("family,saturation", [("paper", "auxiliary"), ("tuning-functions", "auxiliary"),
                                               ("paper", "smooth"), ("command-filtered", "auxiliary")])
def test_c_matches_casadi(family, saturation):
    law = synth.derive(chain_spec(family, saturation), order=2)
    mod = cached_wrapper(law)
    a, cw = law.agents[0], mod.AGENTS[0]
    assert ("w" in mod.STATE_DTYPE.names) == (saturation == "auxiliary")
    assert ("chi" in mod.STATE_DTYPE.names) == (family == "paper")
    worst = 0.0
    for t, x, yh, th, chi, nu, lam in _points(law, np.random.default_rng(5), 30):
        want = [np.array(v, float).ravel() for v in a.control(t, x, yh, th, chi, nu, *((lam,) if a.nw else ()))]
        st, got = cw.control_status(t, x, yh, th, chi, nu, **({"w": lam} if a.nw else {}))
        assert st == 0
        pairs = [(got.u, want[0]), (got.ubar, want[1]), (got.chi_dot, want[2]), (got.theta_hat_dot[:2], want[3]),
                 (got.e, want[4])] + ([(got.w_dot, want[7])] if a.nw else [])
        for g, wv in pairs:
            g = np.atleast_1d(np.asarray(g, float))
            worst = max(worst, float(np.max(np.abs(g - wv) / np.maximum(np.abs(wv), 1e-12))))
        assert abs(got.u) <= U_MAX
    assert worst < 1e-12, worst


# ----------------------------------------------------------------------------- refusals

@pytest.mark.parametrize("family,saturation,words", [
    ("low-complexity", "auxiliary", "law family low-complexity cannot take saturation: auxiliary"),
    ("command-filtered", "smooth", "law family command-filtered cannot take saturation: smooth"),
    ("tuning-functions", "smooth", "law family tuning-functions cannot take saturation: smooth"),
    ("paper", "clamp", "expected one of auxiliary, smooth"),
])
def test_a_combination_no_proof_covers_is_refused(family, saturation, words, tmp_path, capsys):
    with pytest.raises(SpecError, match="law.saturation") as err:
        chain_spec(family, saturation)
    assert words in str(err.value) and "\n" not in str(err.value)
    spec = tmp_path / "bad.yaml"
    text = (SPECS / "paper.yaml").read_text().replace("name: paper\n", "name: paper\nu_max: 100\n"
                                                      f"law: {{family: {family}, saturation: {saturation}}}\n", 1)
    spec.write_text(text)
    assert main(["simulate", "--plant", str(spec), "--quiet", "--out", str(tmp_path / "o")]) == 2
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(lines) == 1 and "law.saturation" in lines[0], lines


def test_a_strategy_needs_u_max_and_a_positive_c_lambda():
    text = (SPECS / "bench_chain.yaml").read_text().replace(
        "\nagents:", "\nlaw: {family: paper, saturation: smooth}\nagents:", 1)
    with pytest.raises(SpecError, match="law.saturation.*u_max"):
        synth.loads_spec(text, "b.yaml")
    # agents' own limits alone: the message says where the spec's limit goes, not to add one given
    own = text.replace("    filter_c: 4\n", "    filter_c: 4\n    u_max: 5\n")
    with pytest.raises(SpecError, match="at the top of the spec.*agents\\[i\\].u_max"):
        synth.loads_spec(own, "b.yaml")
    with pytest.raises(SpecError, match="law.c_lambda"):
        chain_spec("paper", "auxiliary", extra=", c_lambda: -1")
    with pytest.raises(SpecError, match="law.c_lambda"):        # only the auxiliary system has it
        chain_spec("paper", "smooth", extra=", c_lambda: 1")
    assert dict(chain_spec("paper", "auxiliary", extra=", c_lambda: 7").at_order(1).law_params)["c_lambda"] == 7.0


def test_the_family_states_its_strategy_and_certificate():
    f = families.of("paper", "auxiliary")
    assert f.saturation == "auxiliary" and f.nw(3) == 3 and f.w_names(2) == ("lambda1", "lambda2")
    cf = families.of("command-filtered", "auxiliary")
    assert cf.nw(3) == 7 and cf.w_names(2) == ("x_c1", "x_c_dot1", "xi1", "xi2") and "b (u - u^0)" in cf.certificate
    assert "chi' = e_n q" in f.certificate and families.of("paper") is families.get("paper")
    smooth = families.of("nussbaum", "smooth")
    assert "h in (0, 1]" in smooth.certificate and smooth.nw(3) == 0


# ----------------------------------------------------------------------------- downstream

def paper_u(tmp_path: Path, law: str, u_max: float = 1000.0) -> Path:
    spec = tmp_path / "paper_sat.yaml"
    spec.write_text((SPECS / "paper.yaml").read_text().replace(
        "name: paper\n", f"name: paper_sat\nu_max: {u_max}\nlaw: {law}\n", 1))
    return spec


@pytest.mark.parametrize("saturation", ["auxiliary", "smooth"])
@pytest.mark.parametrize("options", [{}, {"sample_period": 1e-3}, {"sample_period": 1e-3, "sampled_loop": "python"},
                                     {"sample_period": 1e-3, "network": {"delay": 1.0e-4, "seed": 2}}])
def test_a_saturated_law_runs_in_every_loop(saturation, options, tmp_path):
    from synth.simulate import simulate
    spec = paper_u(tmp_path, f"{{family: paper, saturation: {saturation}}}", u_max=100.0)
    r = simulate(spec, case="case2", horizon=0.05, quiet=True, figures=False, **options)
    assert r.cases and all(c.failure is None for c in r.cases)
    for c in r.cases:
        assert all(0 < a.peak_u <= 100.0 for a in c.summary)


@pytest.mark.parametrize("backend", ["casadi", "c", "sympy"])
def test_synth_eval_takes_and_prints_lambda(backend, tmp_path, capsys):
    spec = paper_u(tmp_path, "{family: paper, saturation: auxiliary}", u_max=5.0)
    point = tmp_path / "p.json"
    point.write_text(json.dumps({"t": 0.2, "x": [0.9, 0.1], "yhat": [0.4, 0.3], "theta_hat": [0.2], "chi": 1.1,
                                 "w": [0.1, -0.2], "neighbors": {"3": [0.5, 0.2]}}))
    assert main(["eval", "--plant", str(spec), "--agent", "1", "--at", str(point), "--backend", backend]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["status"] == "ok" and abs(rec["u"]) <= 5.0 and len(rec["w_dot"]) == 2, rec


@pytest.mark.slow
def test_campaign_and_compare_run_a_saturated_law(tmp_path):
    spec = paper_u(tmp_path, "{family: paper, saturation: auxiliary}", u_max=1000.0)
    plain = tmp_path / "plain.yaml"
    plain.write_text((SPECS / "paper.yaml").read_text().replace("name: paper\n", "name: paper\nu_max: 1000\n", 1))
    out = tmp_path / "cmp"
    assert main(["compare", str(plain), str(spec), "--case", "case2", "--horizon", "0.05", "--out", str(out),
                 "--quiet", "--host-only"]) == 0
    assert "saturation" in (out / "compare.md").read_text() or (out / "compare.json").exists()
    camp = tmp_path / "camp.yaml"
    camp.write_text("samples: 2\nseed: 1\nhorizon: 0.05\nbackend: c\nmax_steps: 5000\n"
                    "draws:\n  theta: {dist: uniform, spread: 0.1}\n")
    assert main(["campaign", "--plant", str(spec), "--config", str(camp), "--out", str(tmp_path / "c"),
                 "--workers", "1", "--quiet"]) in (0, 1)
    assert (tmp_path / "c" / "summary.json").exists()


def test_the_report_states_the_strategy_and_its_certificate(tmp_path):
    from synth.analysis.report import render_report
    law = synth.derive(synth.load_spec(paper_u(tmp_path, "{family: paper, saturation: auxiliary}", 100.0)))
    text = render_report(law, samples=3)
    assert "## The tracking law: `paper` with saturation: auxiliary" in text
    assert families.of("paper", "auxiliary").certificate_tex in text and "c_lambda = 2" in text


def test_sample_period_search_runs_a_saturated_law(tmp_path, capsys):
    spec = paper_u(tmp_path, "{family: paper, saturation: auxiliary}", 100.0)
    assert main(["sample-period", "--plant", str(spec), "--case", "case2", "--quiet", "--horizon", "0.3",
                 "--max-simulations", "12", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["sample_period"] > 0


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not on PATH")
def test_pil_steps_lambda_on_the_target(tmp_path):
    out = tmp_path / "pil"
    spec = paper_u(tmp_path, "{family: paper, saturation: auxiliary}", 100.0)
    assert main(["pil", "--plant", str(spec), "--case", "case2", "--sample-period", "1e-3", "--horizon", "0.05",
                 "--precision", "double", "--out", str(out), "--quiet"]) == 0
    c = json.loads((out / "summary.json").read_text())["pil"]["cases"]["case2"]
    assert c["failure"] is None and c["agreement"]["samples_compared"] == 50
    for name, v in c["agreement"]["agents"].items():
        assert v["u"]["rel"] <= 1e-9, (name, v["u"])


def _have_dds() -> bool:
    from synth.emit.nodes import require_dds
    try:
        require_dds()
    except Exception:
        return False
    return shutil.which("cc") is not None or shutil.which("gcc") is not None


@pytest.mark.slow
@pytest.mark.skipif(not _have_dds(), reason="Cyclone DDS (Debian: cyclonedds-dev) or a C compiler missing")
def test_dds_nodes_carry_chi_and_lambda_bit_for_bit(tmp_path):
    out = tmp_path / "dep"
    spec = paper_u(tmp_path, "{family: paper, saturation: auxiliary}", 100.0)
    assert main(["deploy-test", "--plant", str(spec), "--case", "case2", "--sample-period", "1e-3",
                 "--horizon", "0.03", "--out", str(out), "--timeout", "120"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agree"] is True and summary["samples"] == 30
    for name, a in summary["agents"].items():
        assert a["max_du"] == 0.0 and a["max_dstate"] == 0.0, (name, a)
    first = (out / "agent1_out.log").read_text().split("\n", 1)[0].split()
    assert len(first) == 3 + 2 + 1 + 1 + 2, first       # k, status, u, yhat (2), theta_hat, chi, lambda (2)


# ----------------------------------------------------------------------------- the study (docs/saturation.md)

@pytest.mark.slow
@pytest.mark.parametrize("spec", ["paper_u1000.yaml", "paper_u100.yaml"])
def test_the_shipped_specs_hold_both_cases_within_the_limit(spec):
    from synth.simulate import simulate
    r = simulate(SPECS / spec, case="all", quiet=True, figures=False)
    u_max = synth.load_spec(SPECS / spec).u_max
    assert r.exit_status == 0 and [c.verdict for c in r.cases] == ["ok", "ok"]
    for c in r.cases:
        assert all(a.peak_u <= u_max and a.peak_chi < 5.0 for a in c.summary), c.summary   # no windup


@pytest.mark.slow
def test_the_auxiliary_system_holds_where_the_clamp_winds_chi_up(tmp_path):
    """u_max = 30, case 1, N at half speed: the clamp alone lets chi wind up until exp overflows
    (chi 52.9 at 0.36 s, docs/saturation.md); the auxiliary system keeps chi at 4.5 and holds."""
    from synth.simulate import simulate
    text = (SPECS / "paper_u100.yaml").read_text().replace("u_max: 100\n", "u_max: 30\n", 1)
    aux, clamp = tmp_path / "aux.yaml", tmp_path / "clamp.yaml"
    aux.write_text(text)
    clamp.write_text(text.replace("law: {family: paper, saturation: auxiliary}", "law: paper", 1))
    held = simulate(aux, case="case1", horizon=2.0, quiet=True, figures=False).cases[0]
    wound = simulate(clamp, case="case1", horizon=2.0, quiet=True, figures=False).cases[0]
    assert held.verdict == "ok" and max(a.peak_chi for a in held.summary) < 5.0
    assert wound.verdict != "ok" and max(a.peak_chi for a in wound.summary) > 20.0


@pytest.mark.parametrize("options", [{}, {"sample_period": 1e-3}])
def test_command_filtered_under_the_limit_runs(options, tmp_path):
    """The paper's plant under command-filtered with nominal gains 30 % off (case 1's signs), |u| <= 5."""
    from synth.simulate import simulate
    text = (SPECS / "paper.yaml").read_text().replace(
        "name: paper\n", "name: paper_cf\nu_max: 5\nlaw: {family: command-filtered, saturation: auxiliary}\n", 1)
    for name, b in (("agent1", -0.65), ("agent2", -0.78), ("agent3", 1.3), ("agent4", 1.3)):
        text = text.replace(f"  - {{name: {name}, ", f"  - {{name: {name}, gain: {b}, ")
    spec = tmp_path / "cf.yaml"
    spec.write_text(text)
    r = simulate(spec, case="case1", horizon=0.2, quiet=True, figures=False, **options)
    assert r.cases[0].failure is None
    assert max(a.peak_u for a in r.cases[0].summary) == pytest.approx(5.0)      # the limit is reached


def test_command_filtered_takes_no_c_lambda():
    text = PAPER_LIKE.format(family="{family: command-filtered, saturation: auxiliary, c_lambda: 3}")
    with pytest.raises(SpecError, match="law.c_lambda"):
        synth.loads_spec(text.replace("order: 2\n", "order: 2\nu_max: 5\n"), "h.yaml")


# ----------------------------------------------------------------------------- a limit of the agent's own

@pytest.mark.parametrize("family,saturation", [("paper", "auxiliary"), ("paper", "smooth"),
                                               ("command-filtered", "auxiliary")])
def test_a_saturated_law_respects_each_agents_own_limit(family, saturation):
    """agents[i].u_max over the global u_max: the law (CasADi, SymPy and C) saturates at the
    agent's own limit, so its auxiliary states see the shortfall the actuator really has."""
    own = 2.0
    text = (SPECS / "bench_chain.yaml").read_text()
    text = text.replace("\nagents:", f"\nu_max: {U_MAX}\nlaw: {{family: {family}, saturation: {saturation}}}"
                        "\nagents:", 1)
    text = text.replace("    filter_c: 4\n", f"    filter_c: 4\n    gain: {GAIN}\n    u_max: {own}\n", 1)
    spec = synth.loads_spec(text, "bench_chain.yaml")
    design = spec.at_order(1)
    assert design.u_max_of(0) == own and design.u_max == U_MAX
    law, sym = synth.derive(design), derive_sympy(design)[0]
    mod = cached_wrapper(law)
    a, cw = law.agents[0], mod.AGENTS[0]
    at_limit = 0
    for t, x, yh, th, chi, nu, lam in _points(law, np.random.default_rng(11), 40):
        extra = (lam,) if a.nw else ()
        want = [np.array(v, float).ravel() for v in a.control(t, x, yh, th, chi, nu, *extra)]
        got = [np.atleast_1d(np.array(v, float)).ravel() for v in sym.control(t, x, yh, th, chi, nu, *extra)]
        for g, wv in zip(got, want):
            np.testing.assert_allclose(g, wv, rtol=1e-9, atol=1e-12 * max(1.0, float(np.abs(wv).max(initial=0))))
        assert abs(want[0][0]) <= own * (1 + 1e-12)
        at_limit += abs(want[0][0]) > 0.9 * own       # smooth: tanh comes near the limit, never on it
        st, c = cw.control_status(t, x, yh, th, chi, nu, **({"w": lam} if a.nw else {}))
        assert st == 0 and abs(c.u) <= own
        np.testing.assert_allclose(c.u, want[0][0], rtol=1e-12, atol=1e-300)
        if a.nw:
            np.testing.assert_allclose(np.asarray(c.w_dot, float), want[7], rtol=1e-12, atol=1e-12)
    assert at_limit >= 3, at_limit          # the points reach the agent's own limit, not only the global one
