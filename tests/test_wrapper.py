"""The generated Python wrapper: statuses, step(), the network call, builds, standalone use."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import synth
from synth import emit
from synth.emit.backends.python.loader import load_wrapper
from synth.errors import SynthRuntimeError
from synth.evaluate import evaluate

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("wrapper") / "paper"
    emit.generate(PAPER, out=out)
    return load_wrapper(out)


@pytest.fixture(scope="module")
def law():
    return synth.derive(synth.load_spec(PAPER))


GOOD = dict(t=0.5, yhat=[0.8, 0.2], y_nbr=[0.7, 0.1], x=[1.0, 0.5], theta_hat=[0.1], chi=0.3)


def test_ok_call_and_status_twin(paper):
    f = paper.paper_agent1_filter(GOOD["t"], GOOD["yhat"], GOOD["y_nbr"])
    status, f2 = paper.paper_agent1_filter_status(GOOD["t"], GOOD["yhat"], GOOD["y_nbr"])
    assert status == paper.OK and f2 == f and abs(f.zeta_filter) < 1
    c = paper.paper_agent1_control(GOOD["t"], GOOD["x"], GOOD["yhat"], GOOD["theta_hat"], GOOD["chi"], f)
    assert c.e.shape == (2,) and c.alpha.shape == (1,) and c.theta_hat_dot.shape == (1,)
    assert c.zbar == f.zbar and c.zeta_filter == f.zeta_filter


@pytest.mark.parametrize("case, status", [
    ("nan_t", 2), ("inf_yhat", 2), ("nan_neighbour", 2), ("filter_funnel", 1),
])
def test_filter_statuses_raise_with_the_status(paper, case, status):
    t, yhat, y_nbr = GOOD["t"], list(GOOD["yhat"]), list(GOOD["y_nbr"])
    if case == "nan_t":
        t = math.nan
    elif case == "inf_yhat":
        yhat[1] = math.inf
    elif case == "nan_neighbour":
        y_nbr[0] = math.nan
    else:
        yhat[0] = 5.0
    with pytest.raises(SynthRuntimeError) as info:
        paper.paper_agent1_filter(t, yhat, y_nbr)
    assert info.value.status == status and info.value.status_name == paper.STATUS_NAMES[status]
    assert isinstance(info.value, synth.errors.SynthRuntimeError)
    got, result = paper.paper_agent1_filter_status(t, yhat, y_nbr)
    assert got == status and result.nu == 0.0
    assert all(math.isfinite(v) for v in result)


@pytest.mark.parametrize("case, status", [
    ("nan_x", 2), ("inf_chi", 2), ("nan_nu", 2), ("track_funnel", 1), ("overflow", 3),
])
def test_control_statuses_raise_with_the_status(paper, case, status):
    x, chi, nu = list(GOOD["x"]), GOOD["chi"], 0.2
    if case == "nan_x":
        x[1] = math.nan
    elif case == "inf_chi":
        chi = math.inf
    elif case == "nan_nu":
        nu = math.nan
    elif case == "track_funnel":
        x[0] = 10.0
    else:
        chi = 30.0            # exp(chi^2) overflows: u would be infinite
    with pytest.raises(SynthRuntimeError) as info:
        paper.paper_agent1_control(GOOD["t"], x, GOOD["yhat"], GOOD["theta_hat"], chi, nu)
    assert info.value.status == status
    got, c = paper.paper_agent1_control_status(GOOD["t"], x, GOOD["yhat"], GOOD["theta_hat"], chi, nu)
    assert got == status
    assert c.u == 0.0 and c.ubar == 0.0 and c.chi_dot == 0.0
    assert not np.any(c.theta_hat_dot) and not np.any(c.e) and not np.any(c.alpha)
    assert all(math.isfinite(v) for v in (c.zbar, c.zeta_filter, c.zeta_track))
    if case == "track_funnel":
        assert c.zeta_track > 1       # the diagnostic says by how much


@pytest.mark.parametrize("field", ["zbar", "zeta_filter"])
def test_control_treats_the_filter_diagnostics_as_inputs(paper, field):
    """B2: a NaN/Inf filter->zbar or zeta_filter is NONFINITE_INPUT, never copied out."""
    args = (1.68, [-0.2344, 0.2614], [-0.4614, -1.3366], [-1.7386], 0.264)
    good = paper.FilterResult(1.3957, 0.2, 0.141)
    assert paper.paper_agent1_control_status(*args, good)[0] == paper.OK
    for bad in (math.nan, math.inf):
        status, c = paper.paper_agent1_control_status(*args, good._replace(**{field: bad}))
        assert status == paper.NONFINITE_INPUT and c.u == 0.0
        assert getattr(c, field) == 0.0 and all(math.isfinite(v) for v in (c.zbar, c.zeta_filter))


def test_step_checks_every_input_before_the_filter(paper):
    """B3: the filter point is outside its funnel, but a NaN/Inf state input is reported first."""
    point = dict(t=7.2370, dt=-0.0, x=[-1.21486, -0.27636], y_nbr=[0.23517, 0.48592],
                 yhat=[-1.21386, 0.40491])
    assert paper.paper_agent1_step_status(theta_hat=[0.0], chi=0.0, **point)[0] == paper.PERFORMANCE_VIOLATED
    for th, chi in (([0.0], math.nan), ([0.0], -math.inf), ([math.nan], 0.0)):
        status, r = paper.paper_agent1_step_status(theta_hat=th, chi=chi, **point)
        assert status == paper.NONFINITE_INPUT and r.control.u == 0.0
        assert list(r.yhat) == point["yhat"]


def test_step_overflow_from_finite_inputs_is_nonfinite_output(paper):
    """B4: a huge finite dt overflows an intermediate RK4 state: the law's overflow, not an input."""
    yhat, th, chi = [1e300, 0.2023], [-1.4097], 1.2313
    status, r = paper.paper_agent2_step_status(2.3113, -1e300, [1e300, 1e6], [1e300, 0.1866], yhat, th, chi)
    assert status == paper.NONFINITE_OUTPUT
    assert list(r.yhat) == yhat and list(r.theta_hat) == th and r.chi == chi and r.control.u == 0.0


def _rk4_reference(a, t, dt, x, y_nbr, yhat, th, chi):
    def f(tt, s):
        nu = float(a.filter(tt, s[:2], y_nbr)[0])
        out = a.control(tt, x, s[:2], s[2:3], s[3], nu)
        return np.array([s[1], nu, float(out[3]), float(out[2])])
    s = np.array([*yhat, *th, chi], dtype=float)
    k1 = f(t, s)
    k2 = f(t + dt / 2, s + dt / 2 * k1)
    k3 = f(t + dt / 2, s + dt / 2 * k2)
    k4 = f(t + dt, s + dt * k3)
    return s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_step_is_rk4_holding_x_and_neighbours(paper, law):
    a = law.agents[0]
    dt = 1e-3
    r = paper.paper_agent1_step(GOOD["t"], dt, GOOD["x"], GOOD["y_nbr"], GOOD["yhat"], GOOD["theta_hat"],
                                GOOD["chi"])
    want = _rk4_reference(a, GOOD["t"], dt, np.array(GOOD["x"]), GOOD["y_nbr"], GOOD["yhat"],
                          GOOD["theta_hat"], GOOD["chi"])
    got = np.array([*r.yhat, *r.theta_hat, r.chi])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    c = paper.paper_agent1_control(GOOD["t"], GOOD["x"], GOOD["yhat"], GOOD["theta_hat"], GOOD["chi"],
                                   paper.paper_agent1_filter(GOOD["t"], GOOD["yhat"], GOOD["y_nbr"]))
    assert r.control.u == c.u      # the u to hold over the sample is the one at t


def test_step_failure_leaves_state_unchanged(paper):
    yhat, th, chi = [0.8, 0.2], [0.1], 0.3
    # a sample so long that a later RK4 stage leaves the funnel
    status, r = paper.paper_agent1_step_status(GOOD["t"], 50.0, GOOD["x"], GOOD["y_nbr"], yhat, th, chi)
    assert status != paper.OK
    assert list(r.yhat) == yhat and list(r.theta_hat) == th and r.chi == chi
    assert r.control.u == 0.0
    status, r = paper.paper_agent1_step_status(GOOD["t"], math.nan, GOOD["x"], GOOD["y_nbr"], yhat, th, chi)
    assert status == paper.NONFINITE_INPUT and list(r.yhat) == yhat
    with pytest.raises(SynthRuntimeError):
        paper.paper_agent1_step(GOOD["t"], 50.0, GOOD["x"], GOOD["y_nbr"], yhat, th, chi)


def test_network_eval_equals_the_agent_calls(paper):
    rng = np.random.default_rng(5)
    yhat = 0.05 * rng.normal(size=(4, 2)) + [0.8, 0.3]
    th = rng.normal(size=(4, 1))
    chi = rng.uniform(-1, 1, size=4)
    x = yhat.copy()
    x[:, 1] = rng.normal(size=4)
    t = 0.3
    res = paper.paper_network_eval(t, x, paper.states(yhat, th, chi))
    for i, a in enumerate(paper.AGENTS):
        y_nbr = np.concatenate([yhat[j] for j in a.neighbors]) if a.neighbors else []
        f = a.filter(t, yhat[i], y_nbr)
        c = a.control(t, x[i], yhat[i], th[i], chi[i], f)
        assert res.nu[i] == f.nu and res.u[i] == c.u and res.chi_dot[i] == c.chi_dot
        assert np.array_equal(res.e[i], c.e) and res.theta_hat_dot[i, 0] == c.theta_hat_dot[0]
    assert list(res.status) == [0, 0, 0, 0]
    x[2, 0] = 50.0                       # agent3 leaves its tracking funnel
    status, res = paper.paper_network_eval_status(t, x, paper.states(yhat, th, chi))
    assert status == paper.PERFORMANCE_VIOLATED and list(res.status) == [0, 0, 1, 0] and res.u[2] == 0.0
    with pytest.raises(SynthRuntimeError, match="agent3"):
        paper.paper_network_eval(t, x, paper.states(yhat, th, chi))


def test_none_means_no_neighbours_as_null_does_in_c(paper):
    """agent3 hears only the leader: the C takes y_nbr = NULL, so the wrapper takes None (and [])."""
    t, yhat, x, th, chi = 0.5, [0.4, 0.5], [0.45, 0.5], [0.1], 0.3
    assert paper.paper_agent3_filter(t, yhat, None) == paper.paper_agent3_filter(t, yhat, [])
    assert paper.paper_agent3_filter_status(t, yhat, None)[0] == paper.OK
    r_none = paper.paper_agent3_step(t, 1e-3, x, None, yhat, th, chi)
    r_empty = paper.paper_agent3_step(t, 1e-3, x, [], yhat, th, chi)
    assert r_none.chi == r_empty.chi and np.array_equal(r_none.yhat, r_empty.yhat)
    # An agent that has in-neighbours still needs their states: None is not a way to skip them.
    with pytest.raises(ValueError, match="y_nbr needs 2 entries .*got None"):
        paper.paper_agent1_filter(t, yhat, None)
    with pytest.raises(ValueError, match="y_nbr needs 2 entries .*got None"):
        paper.paper_agent1_step(t, 1e-3, x, None, yhat, th, chi)


def test_status_names_from_c(paper):
    assert [paper.status_name(s) for s in range(5)] == ["ok", "performance_violated", "nonfinite_input",
                                                        "nonfinite_output", "unknown"]


def test_builds_on_first_use_and_works_standalone(tmp_path):
    out = tmp_path / "paper"
    emit.generate(PAPER, out=out)
    assert not (out / "build").exists()
    # A fresh interpreter in which synth cannot be imported: the wrapper still loads, builds
    # lib paper, and raises its own SynthRuntimeError.
    script = f"""
import sys, importlib.util
sys.modules['synth'] = None
spec = importlib.util.spec_from_file_location('paper', {str(out / 'paper.py')!r})
m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m)
f = m.paper_agent3_filter(0.5, [0.4, 0.5])
try:
    m.paper_agent3_filter(float('nan'), [0.4, 0.5])
except m.SynthRuntimeError as e:
    print('raised', e.status, e.status_name, type(e).__mro__[1].__module__)
print('nu', f.nu)
"""
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "raised 2 nonfinite_input" in proc.stdout and "synth" not in proc.stdout.split("raised")[1].split()[2]
    assert (out / "build" / "libpaper.so").exists()


def test_missing_build_tools_say_how(tmp_path, monkeypatch):
    out = tmp_path / "paper"
    emit.generate(PAPER, out=out)
    m = load_wrapper(out)
    monkeypatch.setenv("PATH", str(tmp_path / "nothing"))
    with pytest.raises(m.BuildError, match="make -C"):
        m.build()


POINT = {"t": 0.5, "x": [1.0, 0.5], "yhat": [0.8, 0.2], "neighbors": {"3": [0.7, 0.1]},
         "theta_hat": [0.1], "chi": 0.3}


@pytest.mark.parametrize("change", [None, ("x", [9.0, 0.5]), ("chi", 30.0), ("t", float("nan")),
                                    ("yhat", [4.0, 0.2])])
def test_evaluate_c_matches_the_casadi_backend(tmp_path, monkeypatch, change):
    monkeypatch.setenv("SYNTH_CACHE_DIR", str(tmp_path / "cache"))
    point = json.loads(json.dumps(POINT))
    if change:
        point[change[0]] = change[1]
    got = evaluate(str(PAPER), 1, point, backend="c")
    want = evaluate(synth.load_spec(PAPER), 1, point)
    assert list(got) == list(want)
    assert got["status"] == want["status"]
    for k in want:
        if k != "status":
            np.testing.assert_allclose(got[k], want[k], rtol=1e-12, atol=0, err_msg=k)
    via_cli_path = evaluate(synth.load_spec(PAPER), 1, point, backend="c")
    assert via_cli_path["status"] == want["status"]


def test_actuator_limit_saturates_u_only(tmp_path, paper):
    spec = tmp_path / "limited.yaml"
    spec.write_text(PAPER.read_text().replace("nussbaum:", "u_max: 0.5\nnussbaum:", 1))
    r = emit.generate(spec, out=tmp_path / "limited")
    assert "#define PAPER_U_MAX 0.5" in (r.out_dir / "paper.h").read_text()
    limited = load_wrapper(r.out_dir)
    args = (GOOD["t"], GOOD["x"], GOOD["yhat"], GOOD["theta_hat"], GOOD["chi"], 0.2)
    free, capped = paper.paper_agent1_control(*args), limited.paper_agent1_control(*args)
    assert abs(free.u) > 0.5 and capped.u == math.copysign(0.5, free.u)
    assert capped.ubar == free.ubar and capped.chi_dot == free.chi_dot
