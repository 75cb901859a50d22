"""The command-filtered law family (Farrell, Polycarpou, Sharma and Dong, IEEE TAC 2009).

The certificate, with v_k = ztilde_k - xi_k the compensated errors and
V = 1/2 sum v_k^2 + 1/2 (theta - thhat)^T Gamma^-1 (theta - thhat): V' = -sum c_k v_k^2 when g = b.
V' is taken here by differentiating V in the whole controller state (x, yhat, the filters' and
compensators' w, thhat) along the closed loop, so every term of the law is checked at once.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import synth
from synth import families
from synth.analysis import render_report
from synth.cli import main
from synth.emit.cache import cached_wrapper
from synth.errors import SpecError
from synth.law import sympy_law
from synth.simulate import simulate
from synth.spec import expr as ex

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))     # derive.py's operation count
SPECS = ROOT / "specs"
FAMILY = "command-filtered"
GAIN = "1.5 + 0.3*cos(x1) + 0.1*sin(t)"


def chain_spec(law: str = FAMILY, gain: str | None = GAIN) -> synth.PlantSpec:
    text = (SPECS / "bench_chain.yaml").read_text().replace("\nagents:", f"\nlaw: {law}\nagents:", 1)
    if gain is not None:
        text = text.replace("    filter_c: 4\n", f"    filter_c: 4\n    gain: {gain}\n", 1)
    return synth.loads_spec(text, "bench_chain.yaml")


# ----------------------------------------------------------------------------- the spec

def test_the_family_is_registered_with_its_states_and_parameters():
    f = families.get(FAMILY)
    assert f.needs_gain and f.adapts and not f.has_chi and not f.has_funnel
    assert f.step_states == ("x_c", "x_c_dot", "xi") and [f.nw(n) for n in (1, 2, 3)] == [0, 3, 6]
    assert set(f.params) == {"omega_n", "zeta"} and all(v > 0 for v in f.params.values())
    assert "v_k" in f.certificate and "g = b" in f.certificate


@pytest.mark.parametrize("law, field", [
    ("{family: command-filtered, omega_n: 0}", "law.omega_n"),
    ("{family: command-filtered, zeta: -0.5}", "law.zeta"),
    ("{family: command-filtered, omega_n: fast}", "law.omega_n"),
    ("{family: command-filtered, wn: 3}", "law.wn"),
])
def test_bad_filter_parameters_are_one_clear_line(law, field):
    with pytest.raises(SpecError) as info:
        chain_spec(law)
    assert info.value.field == field and "\n" not in str(info.value), str(info.value)


def test_the_family_refuses_a_spec_without_gain():
    with pytest.raises(SpecError) as info:
        chain_spec(gain=None)
    assert FAMILY in str(info.value) and "gain" in info.value.field


def test_parameters_reach_the_design():
    d = chain_spec("{family: command-filtered, omega_n: 30, zeta: 0.8}").at_order(2)
    assert dict(d.law_params) == {"omega_n": 30.0, "zeta": 0.8}


# ----------------------------------------------------------------------------- a law by hand, n = 2

HAND = """
name: hand2
order: 2
leader: sin(t)
law: {family: command-filtered, omega_n: 40, zeta: 0.7}
performance:
  rho:   {p0: 2.0, pinf: 0.03}
  beta2: {p0: 2.4, pinf: 0.03}
  iota: 1
  lambda: 2
agents:
  - {name: a, d: 1, phi: {1: [sin(x1)], 2: [x1*x2]}, c: [1.5, 0.7], gamma: 2, filter_c: 4,
     gain: 1 + 0.2*cos(x2**2)}
graph:
  leader: {a: 1}
"""


def hand_law_n2(x, yh, th, nu, w):
    """HAND's agent written out: w = (x_2^c, xdot_2^c, xi_1), phi_1 = sin x1, phi_2 = x1 x2,
    c = (1.5, 0.7), Gamma = 2, b = 1 + 0.2 cos(x2^2), omega_n = 40, zeta = 0.7."""
    c1, c2, G, wn, z = 1.5, 0.7, 2.0, 40.0, 0.7
    x1, x2 = x
    xc2, xcd2, xi1 = w
    zt1 = x1 - yh[0]
    v1 = zt1 - xi1
    alpha1 = -c1 * zt1 - th * math.sin(x1) + yh[1]
    v2 = x2 - xc2
    ubar = c2 * v2 + th * x1 * x2 - xcd2 + v1
    u = -ubar / (1 + 0.2 * math.cos(x2 * x2))
    thd = G * (math.sin(x1) * v1 + x1 * x2 * v2)
    w_dot = [xcd2, wn * wn * (alpha1 - xc2) - 2 * z * wn * xcd2, -c1 * xi1 + (xc2 - alpha1)]
    return np.array([u, ubar, 0.0, thd, v1, v2, alpha1, 0.0, *w_dot])


def _flat(values) -> np.ndarray:
    return np.concatenate([np.array(v, dtype=float).ravel() for v in values])


def test_derived_law_equals_the_law_written_by_hand():
    law = synth.derive(synth.loads_spec(HAND, "hand2.yaml")).agents[0]
    assert law.nw == 3
    rng = np.random.default_rng(17)
    for _ in range(60):
        t, x, yh, w = rng.uniform(0, 3), rng.normal(size=2), rng.normal(size=2), rng.normal(size=3)
        th, chi, nu = rng.normal(), rng.normal(), rng.normal()
        got = _flat(law.control(t, x, yh, [th], chi, nu, w))
        want = hand_law_n2(x, yh, th, nu, w)
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


def test_the_filters_start_at_the_raw_virtual_controls():
    law = synth.derive(synth.loads_spec(HAND, "hand2.yaml")).agents[0]
    x, yh, th = np.array([0.3, -0.2]), np.array([0.1, 0.5]), 0.4
    w0 = np.array(law.w0(0.0, x, yh, [th])).ravel()
    alpha1 = hand_law_n2(x, yh, th, 0.0, [0, 0, 0])[6]
    np.testing.assert_allclose(w0, [alpha1, 0.0, 0.0], rtol=1e-14)


# ----------------------------------------------------------------------------- the certificate

def residuals(law, agent, rng, points=60, g_scale=1.0):
    """Relative residuals of V' = -sum c_k v_k^2 along the loop with g = g_scale * b(x, t)."""
    n, d, nw = law.n, law.d, law.nw
    x, yh, nu, t = ca.SX.sym("x", n), ca.SX.sym("y", n), ca.SX.sym("nu"), ca.SX.sym("t")
    th, theta, w = ca.SX.sym("th", d), ca.SX.sym("theta", d), ca.SX.sym("w", nw)
    args = [t, x, yh, th, 0, nu] + ([w] if nw else [])
    out = dict(zip(law.control.name_out(), law.control(*args)))
    v = out["e"]
    tt = theta - th
    V = 0.5 * ca.dot(v, v) + 0.5 * ca.mtimes([tt.T, ca.DM(np.linalg.inv(np.array(law.gamma))), tt])
    env = {f"x{k + 1}": x[k] for k in range(n)}
    phi = [ca.vertcat(*[ex.to_casadi(p, env) for p in row]) for row in agent.phi]
    g = g_scale * ex.to_casadi(agent.gain, {**env, "t": t})
    xdot = [x[k + 1] + ca.dot(theta, phi[k]) for k in range(n - 1)] + [g * out["u"] + ca.dot(theta, phi[-1])]
    state = ca.vertcat(x, yh, w, th)
    field = ca.vertcat(*xdot, *[yh[k + 1] for k in range(n - 1)], nu, out["w_dot"] if nw else ca.SX(0, 1),
                       out["theta_hat_dot"])
    # v_n ubar: the size of the terms that cancel (g u = -ubar), what the residual is measured against
    check = ca.Function("check", [t, x, yh, nu, th, theta, w],
                        [ca.jtimes(V, state, field), v, v[n - 1] * out["ubar"]])
    c = np.array(law.c)
    res = []
    while len(res) < points:
        vdot, vv, scale = check(rng.uniform(0, 2), rng.uniform(-1, 1, n), rng.uniform(-1, 1, n),
                                   rng.uniform(-3, 3), rng.uniform(-1, 1, d), rng.uniform(-1, 1, d),
                                   rng.uniform(-1, 1, nw))
        vdot, vv, scale = float(vdot), np.array(vv).ravel(), float(scale)
        rhs = -float(np.sum(c * vv ** 2))
        res.append(abs(vdot - rhs) / max(abs(vdot), abs(rhs), abs(scale), 1e-300))
    return np.array(res)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_identity_in_the_compensated_errors(n):
    law = synth.derive(chain_spec(), order=n)
    res = residuals(law.agents[0], law.design.agents[0], np.random.default_rng(n))
    assert res.max() < 1e-12, f"n = {n}: max relative residual {res.max():.3g}"


def test_identity_detects_a_wrong_gain():
    """Not vacuous: the true g 2 % off the nominal b breaks the identity."""
    law = synth.derive(chain_spec(), order=3)
    res = residuals(law.agents[0], law.design.agents[0], np.random.default_rng(1), points=30, g_scale=1.02)
    assert np.median(res) > 1e-4


# ----------------------------------------------------------------------------- SymPy, n <= 3

@pytest.mark.parametrize("n", [1, 2, 3])
def test_sympy_derivation_agrees(n):
    design = chain_spec().at_order(n)
    law = synth.derive(design)
    rng = np.random.default_rng(40 + n)
    for s_agent, c_agent in zip(sympy_law.derive_sympy(design), law.agents):
        assert len(s_agent.w_dot) == c_agent.nw == 3 * (n - 1)
        for _ in range(25):
            point = (rng.uniform(0, 2), rng.normal(size=n), rng.normal(size=n), rng.normal(size=c_agent.d),
                     0.0, rng.normal())
            w = (rng.normal(size=c_agent.nw),) if c_agent.nw else ()
            got, want = _flat(s_agent.control(*point, *w)), _flat(c_agent.control(*point, *w))
            np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-13 * np.abs(want).max())


# ----------------------------------------------------------------------------- the C

def family_n3(law: str = FAMILY) -> synth.DerivedLaw:
    text = (ROOT / "tests" / "data" / "families_n3.yaml").read_text()
    return synth.derive(synth.loads_spec(text.replace("law: tuning-functions", f"law: {law}", 1), "fam3.yaml"))


def test_c_matches_casadi():
    law = family_n3()
    mod = cached_wrapper(law)
    assert mod.NW == 6 and "w" in mod.STATE_DTYPE.names and "w_dot" in mod.CONTROL_DTYPE.names
    assert "chi" not in mod.STATE_DTYPE.names
    rng = np.random.default_rng(11)
    worst = 0.0
    for a, cw in zip(law.agents, mod.AGENTS):
        for _ in range(40):
            t, x, yh, w = rng.uniform(0, 2), rng.normal(size=3), rng.normal(size=3), rng.normal(size=a.nw)
            th, nu = rng.normal(size=a.d), rng.normal()
            want = [np.array(v, dtype=float).ravel() for v in a.control(t, x, yh, th, 0.0, nu, w)]
            st, got = cw.control_status(t, x, yh, th, 0.0, nu, w)
            assert st == 0
            for g, wv in [(got.u, want[0]), (got.ubar, want[1]), (got.theta_hat_dot, want[3]), (got.e, want[4]),
                          (got.alpha, want[5]), (got.w_dot, want[7])]:
                g = np.atleast_1d(np.asarray(g, float))
                worst = max(worst, float(np.max(np.abs(g - wv) / np.maximum(np.abs(wv), 1e-12))))
    assert worst < 1e-12, worst


def test_c_step_advances_w_and_refuses_a_nonfinite_w():
    law = family_n3()
    cw = cached_wrapper(law).AGENTS[0]
    a = law.agents[0]
    x, yh, th, nbr = [0.5, 0.2, 0.0], [0.0, 1.0, 0.0], [0.1], [0.0, 1.0, 0.0]
    w0 = np.array(a.w0(0.0, x, yh, th)).ravel()
    w = w0 + np.array([0.0, 0.3, 0.1, 0.0, -0.2, 0.05])
    st, r = cw.step_status(0.0, 1e-5, x, nbr, yh, th, 0.0, w=w)
    assert st == 0
    w_dot = np.array(a.control(0.0, x, yh, th, 0.0, float(a.filter(0.0, yh, nbr)[0]), w)[7]).ravel()
    # one RK4 step of 10 us moves w by dt * w_dot to first order (omega_n dt = 5e-4)
    np.testing.assert_allclose(r.w - w, 1e-5 * w_dot, rtol=2e-3, atol=1e-7)
    for bad in (math.nan, math.inf):
        st, r = cw.step_status(0.0, 1e-3, x, nbr, yh, th, 0.0, w=[bad, 0, 0, 0, 0, 0])
        assert st == 2 and r.control.u == 0.0 and np.all(r.control.w_dot == 0.0), (st, r)
        st, c = cw.control_status(0.0, x, yh, th, 0.0, 0.1, [0, 0, 0, 0, bad, 0])
        assert st == 2 and c.u == 0.0


@pytest.mark.parametrize("backend", ["casadi", "c", "sympy"])
def test_synth_eval_prints_u_theta_hat_dot_nu_and_w_dot(backend, tmp_path, capsys):
    """synth eval on tests/data/families_n3.yaml against the law written out by hand here."""
    spec = tmp_path / "cf3.yaml"
    spec.write_text((ROOT / "tests" / "data" / "families_n3.yaml").read_text().replace(
        "law: tuning-functions", "law: command-filtered", 1))
    rng = np.random.default_rng(3)
    c, G = [1.0, 1.5, 2.0], 0.5
    for p in range(2):
        t = float(rng.uniform(0, 2))
        ref = [math.sin(t + m * math.pi / 2) for m in range(3)]
        yh, nb = [r + 0.05 * float(rng.normal()) for r in ref], [r + 0.05 * float(rng.normal()) for r in ref]
        x, th, w = [float(v) for v in rng.normal(size=3)], [float(rng.normal())], [float(v) for v in rng.normal(size=6)]
        point = tmp_path / f"p{p}.json"
        point.write_text(json.dumps({"t": t, "x": x, "yhat": yh, "theta_hat": th, "w": w, "neighbors": {"3": nb}}))
        assert main(["eval", "--plant", str(spec), "--agent", "1", "--at", str(point), "--backend", backend]) == 0
        rec = json.loads(capsys.readouterr().out)
        assert rec["status"] == "ok" and "chi_dot" not in rec, rec
        # agent1: phi = (sin x1, x2, x1 x3), b = 1 + 0.2 cos(x1 x2), omega_n = 50, zeta = 1
        phi = [math.sin(x[0]), x[1], x[0] * x[2]]
        xc, xcd, xi = [yh[0], w[0], w[3]], [yh[1], w[1], w[4]], [w[2], w[5], 0.0]
        v, alpha = [], []
        for k in range(3):
            alpha.append(-c[k] * (x[k] - xc[k]) - th[0] * phi[k] + xcd[k] - (v[-1] if v else 0.0))
            v.append(x[k] - xc[k] - xi[k])
        u = alpha[2] / (1 + 0.2 * math.cos(x[0] * x[1]))
        w_dot = []
        for k in range(2):
            w_dot += [xcd[k + 1], 2500 * (alpha[k] - xc[k + 1]) - 100 * xcd[k + 1],
                      -c[k] * xi[k] + xi[k + 1] + xc[k + 1] - alpha[k]]
        np.testing.assert_allclose(rec["u"], u, rtol=1e-9)
        np.testing.assert_allclose(rec["theta_hat_dot"], [G * sum(f * vk for f, vk in zip(phi, v))], rtol=1e-9)
        np.testing.assert_allclose(rec["w_dot"], w_dot, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(rec["e"], v, rtol=1e-9, atol=1e-12)
        assert math.isfinite(rec["nu"]) and rec["nu"] != 0.0


# ----------------------------------------------------------------------------- closed loop

def paper_spec(tmp_path, law: str = FAMILY) -> Path:
    """specs/paper.yaml under ``law``, each agent with a nominal gain of case 1's sign and 30 %
    above the magnitude of its true gain's mean (-0.5, -0.6, 1, 1)."""
    text = (SPECS / "paper.yaml").read_text().replace("nussbaum: exp(chi**2)*sin(pi*chi/2)\n", f"law: {law}\n")
    for name, b in (("agent1", -0.65), ("agent2", -0.78), ("agent3", 1.3), ("agent4", 1.3)):
        text = text.replace(f"  - {{name: {name}, ", f"  - {{name: {name}, gain: {b}, ")
    path = tmp_path / "paper_cf.yaml"
    path.write_text(text)
    return path


def test_the_paper_plant_tracks_under_a_30_percent_gain_error(tmp_path):
    """20 s of case 1 through the generated C: every controller status OK, the filter's funnels
    (the family keeps the paper's filter) hold, and x_1 settles onto yhat. The law has no funnel
    of its own, so |eps| is held to a tolerance of the gain error's size, not to beta_2."""
    r = simulate(paper_spec(tmp_path), case="case1", quiet=True, figures=False)
    c = r.cases[0]
    assert c.failure is None, c.failure
    for a in c.summary:
        assert a.zbar_over_rho < 1 and a.delta_over_beta1 < 1, a
        assert 0 < a.peak_u < 20, a            # measured: 10.65 (agent1); the paper's law: 3.5e10
    t, eps = c.trajectory.t, c.trajectory["eps"]
    assert np.abs(eps[t > 15]).max() < 0.2, np.abs(eps[t > 15]).max(axis=0)
    assert np.all(np.isfinite(c.trajectory["u"]))


@pytest.mark.parametrize("options", [
    {"backend": "casadi"},
    {"sample_period": 1e-3},
    {"sample_period": 1e-3, "backend": "casadi"},
    {"sample_period": 1e-3, "network": {"delay": 1.0e-4, "seed": 2}},
])
def test_every_loop_integrates_the_controller_states(tmp_path, options):
    """The continuous loop through the C's w_dot and the sampled loops through step() give the
    loop of the CasADi law; a loop that froze w (the filters) would not track at all."""
    spec = paper_spec(tmp_path)
    ref = simulate(spec, case="case1", horizon=1.0, quiet=True, figures=False).cases[0]
    got = simulate(spec, case="case1", horizon=1.0, quiet=True, figures=False, **options).cases[0]
    assert got.failure is None
    tol = 1e-6 if "sample_period" not in options else 5e-3
    for a, b in zip(ref.summary, got.summary):
        assert abs(a.peak_u - b.peak_u) <= tol * a.peak_u, (a.peak_u, b.peak_u)
    np.testing.assert_allclose(got.trajectory["x"][-1], ref.trajectory["x"][-1], rtol=tol * 10, atol=tol)


# ----------------------------------------------------------------------------- report and size

@pytest.mark.parametrize("n", [1, 3])
def test_report_states_the_equations_and_the_certificate(n):
    text = render_report(chain_spec("{family: command-filtered, omega_n: 30, zeta: 0.8}"), order=n)
    f = families.get(FAMILY)
    assert "## The tracking law: `command-filtered`" in text and f.certificate_tex in text
    assert r"\omega_n^2 (\alpha_{i,k}^0 - x_{i,k+1}^c)" in text and r"\dot\xi_{i,k}" in text
    assert r"\omega_n = 30" in text and r"\zeta = 0.8" in text and "(omega_n = 30, zeta = 0.8)" in text
    assert "1.5 + 0.3" in text or r"0.3 \cos" in text           # the agent's nominal gain b_i


def test_the_control_call_grows_linearly_with_the_order():
    """One control call (u, theta_hat_dot, w_dot) costs a constant more per order (measured: 21);
    benchmarks/derive.py prints the same count for n = 1..8."""
    import derive as bench
    ops = []
    for n in range(1, 7):
        f = synth.derive(chain_spec(), order=n).agents[0].control_raw
        ops.append(bench.operations(f, ("u", "theta_hat_dot", "w_dot") if n > 1 else ("u", "theta_hat_dot")))
    steps = np.diff(ops[1:])
    assert np.all(steps == steps[0]) and 0 < steps[0] < 40, ops


# ----------------------------------------------------------------------------- synth.control

def test_synth_control_carries_the_controller_states(tmp_path):
    control = pytest.importorskip("control")
    from synth.control import closed_loop, controller, initial_state, state_at
    spec = paper_spec(tmp_path)
    design = synth.load_spec(spec).at_order()
    law = synth.derive(design)
    sys_ = controller(design, "agent1", law=law)
    assert sys_.state_labels == ["yhat0", "yhat1", "theta_hat1", "chi", "x_c1", "x_c_dot1", "xi1"]
    w = cached_wrapper(law).AGENTS[0]
    s = np.array([0.3, 0.2, 0.1, 0.0, 0.4, -0.2, 0.05])
    v = np.array([0.5, 0.1, 0.2, 0.4])
    filt = w.filter(0.5, s[:2], v[2:])
    ctrl = w.control(0.5, v[:2], s[:2], s[2:3], 0.0, filt, s[4:])
    assert sys_.output(0.5, s, v)[0] == ctrl.u
    assert np.array_equal(sys_.dynamics(0.5, s, v), [s[1], filt.nu, ctrl.theta_hat_dot[0], 0.0, *ctrl.w_dot])
    # the interconnection starts where synth simulate starts, and its field there is the simulator's
    x0 = initial_state(design, law=law)
    cl = closed_loop(design, "case1", law=law)
    assert cl.nstates == x0.size == 4 * (2 * 2 + 1 + 1 + 3)
    run = simulate(design, case="case1", horizon=0.2, quiet=True, figures=False, law=law).cases[0]
    np.testing.assert_allclose(state_at(run, 0.0), x0, rtol=1e-12, atol=1e-12)
    assert np.all(np.isfinite(cl.dynamics(0.0, x0, [])))
    assert control is not None


# ----------------------------------------------------------------------------- PIL

def test_the_protocol_carries_the_controller_states():
    from synth.pil.protocol import decode_reply, encode_sample
    w = np.array([[0.1, -2.5, 3.0], [1e-3, 7.0, -0.25]])
    req = encode_sample("double", 0.5, 1e-3, np.zeros((2, 2)), np.ones((2, 2)), np.zeros((2, 1)), np.zeros(2), w=w)
    vals = [int(v, 16) for v in req.decode().split()[1:]]
    assert len(vals) == 2 + 2 * (2 + 2 + 1 + 1 + 3)
    assert np.array(vals[2 + 6:2 + 9], dtype=np.uint64).view(np.float64).tolist() == w[0].tolist()
    bits = [f"{int(v):016x}" for v in np.array([1.0, 0, 0, 0, 0, 0, 0, *w[1]]).view(np.uint64)]
    r = decode_reply("double", "R " + " ".join(["0", "40", *bits] * 2), 2, 2, 1, nw=3)
    assert r.w.tolist() == [w[1].tolist()] * 2 and r.u.tolist() == [1.0, 1.0]


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not on PATH")
def test_pil_steps_the_controller_states_on_the_target(tmp_path):
    out = tmp_path / "pil"
    assert main(["pil", "--plant", str(paper_spec(tmp_path)), "--case", "case1", "--sample-period", "1e-3",
                 "--horizon", "0.05", "--precision", "double", "--out", str(out), "--quiet"]) == 0
    c = json.loads((out / "summary.json").read_text())["pil"]["cases"]["case1"]
    assert c["failure"] is None and c["agreement"]["samples_compared"] == 50
    for name, v in c["agreement"]["agents"].items():
        assert v["u"]["rel"] <= 1e-9, (name, v["u"])     # double on both sides; measured 0


# ----------------------------------------------------------------------------- DDS nodes

def _have_dds() -> bool:
    from synth.emit.nodes import require_dds
    try:
        require_dds()
    except Exception:
        return False
    return shutil.which("cc") is not None or shutil.which("gcc") is not None


@pytest.mark.skipif(not _have_dds(), reason="Cyclone DDS (Debian: cyclonedds-dev) or a C compiler missing")
def test_dds_nodes_carry_the_controller_states_bit_for_bit(tmp_path):
    """Every node starts its w where the host starts it and steps it in its own process: the
    lock-step run equals the host's sampled run to the bit, w included in the compared state."""
    out = tmp_path / "dep"
    assert main(["deploy-test", "--plant", str(paper_spec(tmp_path)), "--case", "case1", "--sample-period", "1e-3",
                 "--horizon", "0.03", "--out", str(out), "--timeout", "120"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agree"] is True and summary["samples"] == 30
    for name, a in summary["agents"].items():
        assert a["max_du"] == 0.0 and a["max_dstate"] == 0.0, (name, a)
    first = (out / "agent1_out.log").read_text().split("\n", 1)[0].split()
    assert len(first) == 3 + 2 + 1 + 3, first           # k, status, u, yhat (2), theta_hat (1), w (3)


def test_sample_period_search_runs_the_controller_states(tmp_path, capsys):
    spec = tmp_path / "cf3.yaml"
    spec.write_text((ROOT / "tests" / "data" / "families_n3.yaml").read_text().replace(
        "law: tuning-functions", "law: command-filtered", 1))
    assert main(["sample-period", "--plant", str(spec), "--quiet", "--horizon", "0.3", "--max-simulations", "12",
                 "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["sample_period"] > 0, rec
