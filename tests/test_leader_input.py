"""`leader: input`: the reference is an argument of the generated code (issue 9, section 2).

tests/data/paper_input.yaml is specs/paper.yaml with `leader: input` and
`simulation.reference: sin(t)`; the law it yields, fed y0 = (sin t, cos t, -sin t), must be
the law of specs/paper.yaml, which computes sin(t) inside.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from synth.emit.cache import cached_folder, cached_wrapper
from synth.errors import SpecError
from synth.evaluate.dispatch import evaluate
from synth.evaluate.point import load_point
from synth.law.backstepping import derive
from synth.spec.model import load_spec, loads_spec

ROOT = Path(__file__).resolve().parent.parent
EXPR = ROOT / "specs" / "paper.yaml"
INPUT = ROOT / "tests" / "data" / "paper_input.yaml"


@pytest.fixture(scope="module")
def laws():
    return derive(load_spec(EXPR).at_order()), derive(load_spec(INPUT).at_order())


def _ref(t):
    return [math.sin(t), math.cos(t), -math.sin(t)]


def _points(law, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        for a in law.agents:
            t = float(rng.uniform(0, 5))
            yhat = [math.sin(t) + rng.uniform(-0.1, 0.1), math.cos(t) + rng.uniform(-0.1, 0.1)]
            p = {"t": t, "x": [yhat[0] + rng.uniform(-0.02, 0.02), rng.uniform(-1, 1)], "yhat": yhat,
                 "neighbors": {str(j + 1): [math.sin(t) + rng.uniform(-0.1, 0.1), math.cos(t)]
                               for j in a.neighbors},
                 "theta_hat": [rng.uniform(-1, 1)], "chi": float(rng.uniform(-1, 1))}
            yield a.index + 1, p


def _close(r1, r2, tol=1e-12):
    assert r1["status"] == r2["status"]
    for k, v in r1.items():
        if k == "status":
            continue
        a, b = np.atleast_1d(np.asarray(v, dtype=float)), np.atleast_1d(np.asarray(r2[k], dtype=float))
        assert np.allclose(a, b, rtol=tol, atol=tol), (k, a, b)


def test_spec_flags_and_kernel_signature(laws):
    expr, inp = laws
    assert not expr.design.leader_input and inp.design.leader_input
    assert [a.y0_input for a in inp.agents] == [False, False, True, False]
    k = inp.agents[2].filter_kernel
    assert k.name_in() == ["t", "y0", "yhat", "y_nbr"] and k.size1_in(1) == 3
    assert inp.agents[0].filter_kernel.name_in() == ["t", "yhat", "y_nbr"]


@pytest.mark.parametrize("backend", ["casadi", "sympy", "c"])
@pytest.mark.slow
def test_eval_same_law_either_way(laws, backend):
    expr, inp = laws
    checked = 0
    for agent, p in _points(expr, 6, seed=7):
        r_expr = evaluate(expr, agent, load_point(p, expr.agents[agent - 1]), backend)
        q = dict(p)
        if inp.agents[agent - 1].y0_input:
            q["y0"] = _ref(p["t"])
        r_in = evaluate(inp, agent, load_point(q, inp.agents[agent - 1]), backend)
        _close(r_expr, r_in)
        checked += r_expr["status"] == "ok"
    assert checked >= 12


def test_eval_without_y0_feeds_the_simulation_reference(laws):
    _, inp = laws
    p = {"t": 0.3, "x": [0.3, 0.9], "yhat": [0.29, 0.95], "theta_hat": [0.1], "chi": 0.2}
    fed = evaluate(inp, 3, load_point(dict(p, y0=_ref(0.3)), inp.agents[2]))
    assert fed == evaluate(inp, 3, load_point(p, inp.agents[2]))
    other = evaluate(inp, 3, load_point(dict(p, y0=[1.0, 0.0, 0.0]), inp.agents[2]))
    assert other["nu"] != fed["nu"]


def test_point_y0_key_is_checked(laws):
    _, inp = laws
    p = {"t": 0.3, "x": [0.3, 0.9], "yhat": [0.29, 0.95], "theta_hat": [0.1], "chi": 0.2, "y0": [1, 2]}
    with pytest.raises(SpecError, match="3 numbers"):
        load_point(p, inp.agents[2])
    with pytest.raises(SpecError, match="unknown key"):       # agent 1 is not pinned
        load_point(dict(p, neighbors={"3": [0, 0]}), inp.agents[0])


def test_spec_errors():
    text = INPUT.read_text()
    with pytest.raises(SpecError, match="simulation.reference"):
        loads_spec(text.replace("  reference: sin(t)", "  # no reference")).at_order()
    with pytest.raises(SpecError, match="simulation.reference"):
        loads_spec(EXPR.read_text().replace("  horizon: 20", "  horizon: 20\n  reference: sin(t)"))
    with pytest.raises(SpecError, match="simulation.reference"):
        loads_spec(text.replace("reference: sin(t)", "reference: sin(x1)"))


def test_wrapper_feeds_y0(laws):
    expr, inp = laws
    we, wi = cached_wrapper(expr), cached_wrapper(inp)
    assert wi.LEADER_INPUT and not we.LEADER_INPUT and wi.Y0_LEN == 3
    t, yhat = 0.4, [0.35, 0.9]
    with pytest.raises(ValueError, match="y0"):
        wi.AGENTS[2].filter(t, yhat)
    with pytest.raises(ValueError, match="takes no y0"):
        wi.AGENTS[0].filter(t, yhat, [0.4, 0.9], y0=_ref(t))
    assert wi.AGENTS[2].filter(t, yhat, y0=_ref(t)) == we.AGENTS[2].filter(t, yhat)
    st, res = wi.AGENTS[2].filter_status(t, yhat, y0=[math.nan, 0, 0])
    assert st == wi.NONFINITE_INPUT and res.nu == 0
    yh = np.array([[0.4, 0.9], [0.38, 0.92], [0.36, 0.91], [0.37, 0.9]])
    x = yh + 0.01
    s_e = we.states(yh, [[0.1]] * 4, [0.2] * 4)
    s_i = wi.states(yh, [[0.1]] * 4, [0.2] * 4)
    r_e = we.paper_network_eval(t, x, s_e)
    r_i = wi.paper_input_network_eval(t, x, s_i, y0=_ref(t))
    assert np.array_equal(r_e.u, r_i.u) and np.array_equal(r_e.nu, r_i.nu)
    # step: the degree-2 Taylor polynomial of sin over a 10 ms sample is off by ~h^3/6 = 2e-7,
    # which moves yhat' by 7e-7 (measured) through the filter's gain
    a_e, a_i = we.AGENTS[2], wi.AGENTS[2]
    s1 = a_e.step(t, 0.01, x[2], [], yh[2], [0.1], 0.2)
    s2 = a_i.step(t, 0.01, x[2], [], yh[2], [0.1], 0.2, y0=_ref(t))
    assert s1.control.u == s2.control.u
    assert np.allclose(s1.yhat, s2.yhat, rtol=0, atol=5e-6) and not np.array_equal(s1.yhat, s2.yhat)


@pytest.mark.parametrize("backend", ["casadi", "c"])
@pytest.mark.slow
def test_simulate_same_trajectory(laws, backend):
    from synth.simulate import simulate
    expr, inp = laws
    # Radau for both: the compiled loop does not take a reference input (synth.simulate.cvode_c)
    kw = dict(case="case1", quiet=True, backend=backend, horizon=3.0, method="Radau")
    r_e = simulate(expr.design, law=expr, **kw)
    r_i = simulate(inp.design, law=inp, **kw)
    assert r_e.exit_status == r_i.exit_status == 0
    te, ti = r_e.cases[0].trajectory, r_i.cases[0].trajectory
    assert te.t.shape == ti.t.shape and np.allclose(te.t, ti.t, rtol=0, atol=1e-12)
    for key in ("x", "yhat", "u", "y0"):
        assert np.allclose(te[key], ti[key], rtol=0, atol=1e-9), key


@pytest.mark.slow
def test_sampled_simulation_same_trajectory(laws):
    from synth.simulate import simulate
    expr, inp = laws
    # 0.5 ms: at 2 ms agent3's law overflows near t = 0.96 s with either spec
    # case 2: with the proof's filter, case 1's sampled law overflows near its Nussbaum peak (t ~ 0.8 s)
    kw = dict(case="case2", quiet=True, backend="c", horizon=2.0, sample_period=0.0005)
    r_e, r_i = simulate(expr.design, law=expr, **kw), simulate(inp.design, law=inp, **kw)
    assert r_e.cases[0].failure is None and r_i.cases[0].failure is None
    te, ti = r_e.cases[0].trajectory, r_i.cases[0].trajectory
    ge, gi = te.on_grid, ti.on_grid        # the solver's own steps between samples may differ
    assert np.array_equal(te.t[ge], ti.t[gi])
    # the input spec carries sin(t) over each sample by its Taylor polynomial (O(dt^3)):
    # 8e-7 measured on x over the 2 s
    dev = float(np.max(np.abs(te["x"][ge] - ti["x"][gi])))
    assert 0 < dev < 1e-5, dev


@pytest.mark.parametrize("precision", ["float", "double"])
def test_step_network_feeds_y0_at_the_package_precision(laws, precision):
    # The generated step reads y0 as real*: a float package must get float32 values (a
    # float64 buffer there was read as pairs of floats, and agent3 saw garbage).
    from synth.simulate.adapters.c_runtime import CBackend
    expr, inp = laws
    x = np.array([[2, .6], [1, .5], [0, -.5], [-.8, -.6]])
    yh = np.array([[1, .6], [.6, .4], [.4, .5], [.2, .3]])
    th, chi = np.array([[.1], [.2], [.3], [.4]]), np.array([.1, .2, .3, .4])
    be, bi = CBackend(expr, precision=precision), CBackend(inp, precision=precision)
    assert be.reference(0.3) is None and np.allclose(bi.reference(0.3), _ref(0.3), rtol=0, atol=1e-15)
    re, ri = be.step_network(0.3, 2e-5, x, yh, th, chi), bi.step_network(0.3, 2e-5, x, yh, th, chi)
    assert re[0].tolist() == ri[0].tolist() == [0, 0, 0, 0]
    # sin(t) in the package's real against sin(t) in double, rounded: a few ulps at most
    np.testing.assert_allclose(ri[1], re[1], rtol=1e-5 if precision == "float" else 1e-12)


FIRMWARE = r"""
#include <math.h>
#include <stdio.h>
#include "paper_input.h"

/* A firmware-style loop: agent3 is the pinned node; it gets its reference from its own
 * setpoint ramp, y0(t) = 0.5 t (y0' = 0.5, y0'' = 0), and steps at 1 kHz with a double
 * integrator standing in for its plant (its regressors are unknown to this loop). */
int main(void)
{
    paper_input_state s = { {0.1, 0.5}, {0.0}, 0.0 };   /* 0.1 off the ramp */
    paper_input_control_out out;
    double x[PAPER_INPUT_N] = {0.1, 0.5};
    const double dt = 1e-3;
    long k;
    for (k = 0; k < 3000; ++k) {
        double t = (double)k * dt;
        const double y0[PAPER_INPUT_Y0_LEN] = {0.5 * t, 0.5, 0.0};
        paper_input_status st = paper_input_agent3_step(t, dt, y0, x, NULL, &s, &out);
        if (st != PAPER_INPUT_OK) {
            printf("status %d at k = %ld\n", (int)st, k);
            return 1;
        }
        /* the plant of agent3 in the paper, case 1: x1' = x2 + theta phi1, x2' = g u + theta phi2 */
        x[0] += dt * (x[1] + 0.5 * sin(x[0]));
        x[1] += dt * ((-0.5 - 0.1 * sin(x[0] * x[1])) * out.u + 0.5 * x[0] * x[1]);
    }
    printf("%.9f %.9f %.9f\n", s.yhat[0], x[0], 0.5 * 3000 * dt);
    return 0;
}
"""


def test_firmware_loop_feeds_the_reference(laws, tmp_path):
    _, inp = laws
    folder = cached_folder(inp)
    (tmp_path / "main.c").write_text(FIRMWARE)
    exe = tmp_path / "fw"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(folder),
                    str(tmp_path / "main.c"), str(folder / "paper_input_agent3.c"), "-lm", "-o", str(exe)],
                   check=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    yhat0, x1, ramp = (float(v) for v in out)
    # measured: yhat = 1.50024, x1 = 1.50038 at t = 3 s; fed y0 = 0 instead, both end near 0.001
    assert abs(yhat0 - ramp) < 0.03          # the filter follows the fed ramp inside rho's limit
    assert abs(x1 - yhat0) < 0.03            # and the plant follows the filter inside beta_2's


def _ramp_specs():
    """The paper's network with the ramp leader 0.5 t, as an expression and as an input."""
    text = EXPR.read_text()
    expr = text.replace("leader: sin(t)", "leader: 0.5*t")
    inp = (text.replace("name: paper", "name: paper_ramp").replace("leader: sin(t)", "leader: input")
           .replace("  horizon: 20", "  horizon: 20\n  reference: 0.5*t"))
    return loads_spec(expr, "ramp.yaml").at_order(), loads_spec(inp, "ramp_input.yaml").at_order()


@pytest.mark.slow
def test_step_carries_a_polynomial_reference_exactly():
    """A reference of degree <= n is its own Taylor polynomial: step must then agree with the
    expression leader to rounding (a wrong coefficient of reference_at would not)."""
    de, di = _ramp_specs()
    we, wi = cached_wrapper(derive(de)), cached_wrapper(derive(di))
    for t, dt in ((0.0, 0.01), (1.3, 0.05), (2.0, 0.02)):
        yh = [0.5 * t + 0.05, 0.45]
        x = [0.5 * t + 0.06, 0.5]
        s1 = we.AGENTS[2].step(t, dt, x, [], yh, [0.1], 0.2)
        s2 = wi.AGENTS[2].step(t, dt, x, [], yh, [0.1], 0.2, y0=[0.5 * t, 0.5, 0.0])
        assert np.allclose(s1.yhat, s2.yhat, rtol=1e-13, atol=1e-15), (t, s1.yhat, s2.yhat)
        assert abs(s1.chi - s2.chi) < 1e-13 and np.allclose(s1.theta_hat, s2.theta_hat, rtol=1e-13)
        # a wrong y0' is seen by the step
        s3 = wi.AGENTS[2].step(t, dt, x, [], yh, [0.1], 0.2, y0=[0.5 * t, 0.6, 0.0])
        assert not np.allclose(s1.yhat, s3.yhat, rtol=1e-9)


def test_cli_eval_reads_y0_from_the_point(tmp_path, capsys):
    import json

    from synth.cli import main
    p = {"t": 0.3, "x": [0.3, 0.9], "yhat": [0.29, 0.95], "theta_hat": [0.1], "chi": 0.2,
         "y0": _ref(0.3)}
    (tmp_path / "p.json").write_text(json.dumps(p))
    assert main(["eval", "--plant", str(INPUT), "--agent", "3", "--at", str(tmp_path / "p.json")]) == 0
    got = json.loads(capsys.readouterr().out)
    del p["y0"]
    (tmp_path / "q.json").write_text(json.dumps(p))
    assert main(["eval", "--plant", str(EXPR), "--agent", "3", "--at", str(tmp_path / "q.json")]) == 0
    want = json.loads(capsys.readouterr().out)
    _close(got, want)


def test_eval_without_reference_needs_y0():
    text = INPUT.read_text()
    spec = loads_spec(text[:text.index("simulation:")], "no_sim.yaml").at_order()
    assert spec.simulation is None and spec.leader_input
    law = derive(spec)
    p = {"t": 0.3, "x": [0.3, 0.9], "yhat": [0.29, 0.95], "theta_hat": [0.1], "chi": 0.2}
    with pytest.raises(SpecError, match="y0"):
        evaluate(law, 3, load_point(p, law.agents[2]))
    r = evaluate(law, 3, load_point(dict(p, y0=_ref(0.3)), law.agents[2]))
    assert r["status"] == "ok"


@pytest.mark.parametrize("precision", ["double", "float"])
def test_input_package_is_strict_c99(tmp_path, precision):
    from synth import emit
    law = derive(load_spec(INPUT).at_order())
    for name, text in emit.render(law, precision).files.items():
        if name.endswith((".c", ".h")):
            (tmp_path / name).write_text(text)
    for c in sorted(tmp_path.glob("*.c")):
        subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
                        "-Wshadow", "-Wcast-qual", "-c", str(c), "-o", str(c.with_suffix(".o"))], check=True)


@pytest.mark.slow
def test_input_package_keeps_to_misra_but_the_documented_deviations(tmp_path):
    import shutil

    if shutil.which("cppcheck") is None:
        pytest.skip("cppcheck not installed")
    from test_misra import DEVIATIONS, misra_findings

    from synth import emit
    law = derive(load_spec(INPUT).at_order())
    for name, text in emit.render(law, "double").files.items():
        if name.endswith((".c", ".h")):
            (tmp_path / name).write_text(text)
    found = misra_findings(tmp_path)
    assert any(rule == "15.5" for _, _, rule in found), "the MISRA add-on reported nothing: did it run?"
    assert not sorted({f"{r} at {p.name}:{ln}" for p, ln, r in found if r not in DEVIATIONS})


def test_report_names_the_leader_an_input():
    from synth.analysis import render_report
    text = render_report(load_spec(INPUT).at_order())
    assert "input (simulated with $\\sin" in text
    assert "input (simulated" not in render_report(load_spec(EXPR).at_order())
