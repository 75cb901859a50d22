"""`synth eval`: the JSON record, its status rules and the CLI's exit codes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import synth
from synth.cli import main
from synth.evaluate import KEYS, evaluate

SPECS = Path(__file__).resolve().parents[1] / "specs"
PAPER = SPECS / "paper.yaml"
POINT = {"t": 0.3, "x": [0.9, 0.2], "yhat": [0.5, 0.4], "neighbors": {"3": [0.4, 0.3]},
         "theta_hat": [0.1], "chi": 0.2}


def run_cli(capsys, *argv: str) -> tuple[int, str, str]:
    rc = main(list(argv))
    out, err = capsys.readouterr()
    return rc, out, err


def test_eval_cli_prints_exactly_the_keys(tmp_path, capsys):
    p = tmp_path / "point.json"
    p.write_text(json.dumps(POINT))
    rc, out, err = run_cli(capsys, "eval", "--plant", str(PAPER), "--agent", "1", "--at", str(p))
    assert rc == 0, err
    rec = json.loads(out)
    assert tuple(rec) == KEYS
    assert rec["status"] == "ok"
    assert len(rec["e"]) == 2 and len(rec["alpha"]) == 1 and len(rec["theta_hat_dot"]) == 1


def test_eval_matches_a_hand_computation_of_the_filter():
    """Agent 1 hears agent 3: z = yhat1 - yhat3, zbar = z' + lambda z, nu = -(c/rho) ln(...)/(1-zf^2)."""
    rec = evaluate(synth.load_spec(PAPER), 1, POINT)
    z0, z1 = 0.5 - 0.4, 0.4 - 0.3
    zbar = z1 + 2 * z0
    rho = 1.97 * math.exp(-0.3) + 0.03
    zf = zbar / rho
    nu = -(4 / rho) * math.log((1 + zf) / (1 - zf)) / (1 - zf ** 2)   # M O (eqs. 9, 12)
    assert rec["zbar"] == pytest.approx(zbar, rel=1e-12)
    assert rec["zeta_filter"] == pytest.approx(zf, rel=1e-12)
    assert rec["nu"] == pytest.approx(nu, rel=1e-12)
    beta = 2.37 * math.exp(-0.3) + 0.03
    assert rec["zeta_track"] == pytest.approx((0.9 - 0.5) / beta, rel=1e-12)


def test_eval_outside_the_funnel_reports_a_status_not_nan():
    beta = 2.37 * math.exp(-0.3) + 0.03
    for x1 in (0.5 + beta, 0.5 - beta, 0.5 + 10 * beta):
        rec = evaluate(synth.load_spec(PAPER), 1, dict(POINT, x=[x1, 0.2]))
        assert rec["status"] == "performance_violated"
        assert rec["u"] == 0.0 and rec["nu"] == 0.0
        assert all(math.isfinite(v) for v in (rec["zeta_track"], rec["zbar"], rec["zeta_filter"]))
        json.dumps(rec, allow_nan=False)


def test_eval_filter_funnel_violation():
    rec = evaluate(synth.load_spec(PAPER), 1, dict(POINT, yhat=[5.0, 0.4]))
    assert rec["status"] == "performance_violated"
    assert abs(rec["zeta_filter"]) >= 1 and rec["u"] == 0.0


def test_eval_nonfinite_input():
    rec = evaluate(synth.load_spec(PAPER), 1, dict(POINT, chi=float("nan")))
    assert rec["status"] == "nonfinite_input"
    json.dumps(rec, allow_nan=False)


def test_eval_nonfinite_output_from_overflow():
    # exp(chi^2) overflows double at chi = 30: the record must say so, not carry inf.
    rec = evaluate(synth.load_spec(PAPER), 1, dict(POINT, chi=30.0))
    assert rec["status"] == "nonfinite_output"
    json.dumps(rec, allow_nan=False)


def test_eval_generic_order(tmp_path, capsys):
    n = 4
    rng = np.random.default_rng(0)
    t = 0.5
    leader = np.array([math.sin(t), math.cos(t), -math.sin(t), -math.cos(t)])
    yhat = (leader + rng.uniform(-0.01, 0.01, n)).tolist()
    point = {"t": t, "x": [yhat[0] + 0.2, 0.1, 0.0, -0.1], "yhat": yhat, "neighbors": {},
             "theta_hat": [0.0, 0.1], "chi": 0.1}
    p = tmp_path / "p.json"
    p.write_text(json.dumps(point))
    rc, out, err = run_cli(capsys, "eval", "--plant", str(SPECS / "bench_chain.yaml"), "--order", "4",
                           "--agent", "1", "--at", str(p))
    assert rc == 0, err
    rec = json.loads(out)
    assert rec["status"] == "ok" and len(rec["e"]) == 4 and len(rec["alpha"]) == 3


@pytest.mark.parametrize("change, field", [
    ({"x": [1.0]}, "x"),
    ({"neighbors": {}}, "neighbors.3"),
    ({"neighbors": {"3": [0.4, 0.3], "2": [0, 0]}}, "neighbors.2"),
    ({"theta_hat": "0.1"}, "theta_hat"),
    ({"bogus": 1}, "bogus"),
])
def test_eval_bad_point_exits_2_and_names_the_field(tmp_path, capsys, change, field):
    p = tmp_path / "point.json"
    p.write_text(json.dumps(dict(POINT, **change)))
    rc, out, err = run_cli(capsys, "eval", "--plant", str(PAPER), "--agent", "1", "--at", str(p))
    assert rc == 2 and out == ""
    assert f"'{field}'" in err and err.count("\n") == 1


def test_eval_bad_agent_and_backend(tmp_path, capsys):
    p = tmp_path / "point.json"
    p.write_text(json.dumps(POINT))
    rc, _, err = run_cli(capsys, "eval", "--plant", str(PAPER), "--agent", "9", "--at", str(p))
    assert rc == 2 and "1..4" in err
    rc, _, err = run_cli(capsys, "eval", "--plant", str(PAPER), "--agent", "1", "--at", str(tmp_path / "no.json"))
    assert rc == 2 and "cannot read" in err


def test_cli_bad_spec_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(PAPER.read_text().replace("lambda: 2", "lambda: 0.5"))
    rc, out, err = run_cli(capsys, "bounds", "--plant", str(bad))
    assert rc == 2 and out == ""
    assert "performance.lambda" in err and "bad.yaml" in err and err.count("\n") == 1


def test_cli_order_contradiction_exits_2(tmp_path, capsys):
    p = tmp_path / "point.json"
    p.write_text(json.dumps(POINT))
    rc, _, err = run_cli(capsys, "eval", "--plant", str(PAPER), "--order", "3", "--agent", "1", "--at", str(p))
    assert rc == 2 and "--order 3" in err


def test_eval_backends_casadi_and_sympy_agree():
    spec = synth.load_spec(PAPER)
    a = evaluate(spec, 1, POINT, backend="casadi")
    b = evaluate(spec, 1, POINT, backend="sympy")
    assert a["status"] == b["status"] == "ok"
    for key in KEYS[:-1]:
        np.testing.assert_allclose(a[key], b[key], rtol=1e-10, atol=1e-14)


def test_report_cli_writes_markdown(tmp_path, capsys):
    out = tmp_path / "r.md"
    rc, _, err = run_cli(capsys, "report", "--plant", str(PAPER), "--out", str(out))
    assert rc == 0, err
    text = out.read_text()
    assert text.startswith("# ") and "$$" in text and "agent4" in text


@pytest.mark.parametrize("change", [{}, {"x": [5.0, 0.2]}, {"chi": float("inf")}, {"yhat": [5.0, 0.4]}])
def test_eval_c_backend_matches_casadi(change):
    spec = synth.load_spec(PAPER)
    point = dict(POINT, **change)
    a = evaluate(spec, 1, point, backend="casadi")
    c = evaluate(spec, 1, point, backend="c")
    assert tuple(c) == KEYS
    assert a["status"] == c["status"]
    for key in KEYS[:-1]:
        np.testing.assert_allclose(c[key], a[key], rtol=1e-12, atol=1e-15)


@pytest.mark.slow
def test_eval_c_and_casadi_agree_on_random_points_inside_and_outside_the_funnels():
    spec = synth.load_spec(PAPER)
    rng = np.random.default_rng(3)
    law = synth.derive(spec)
    statuses = set()
    for _ in range(60):
        agent = int(rng.integers(1, 5))
        point = {"t": float(rng.uniform(0, 3)), "x": rng.normal(0, 1.5, 2).tolist(),
                 "yhat": rng.normal(0, 1, 2).tolist(), "theta_hat": rng.normal(0, 1, 1).tolist(),
                 "chi": float(rng.uniform(-2, 2)),
                 "neighbors": {"1": [0, 0], "2": rng.normal(0, 1, 2).tolist(), "3": rng.normal(0, 1, 2).tolist()}}
        point["neighbors"] = {k: v for k, v in point["neighbors"].items()
                              if int(k) - 1 in law.agents[agent - 1].neighbors}
        a = evaluate(spec, agent, point, backend="casadi")
        c = evaluate(spec, agent, point, backend="c")
        assert a["status"] == c["status"], point
        statuses.add(a["status"])
        for key in KEYS[:-1]:
            np.testing.assert_allclose(c[key], a[key], rtol=1e-12, atol=1e-12)
    assert {"ok", "performance_violated"} <= statuses


def test_actuator_limit_is_the_same_in_every_eval_backend():
    """u_max saturates u (only u) in the CasADi and SymPy records exactly as in the C."""
    text = PAPER.read_text().replace("nussbaum:", "u_max: 0.5\nnussbaum:", 1)
    assert "u_max: 0.5" in text
    limited = synth.loads_spec(text, "limited.yaml")
    free = evaluate(synth.load_spec(PAPER), 1, POINT, backend="casadi")
    assert free["status"] == "ok" and abs(free["u"]) > 0.5        # the limit is active here
    recs = {b: evaluate(limited, 1, POINT, backend=b) for b in ("casadi", "sympy", "c")}
    for b, rec in recs.items():
        assert rec["status"] == "ok", b
        assert rec["u"] == math.copysign(0.5, free["u"]), b
        assert rec["ubar"] == pytest.approx(free["ubar"], rel=1e-12), b
        assert rec["chi_dot"] == pytest.approx(free["chi_dot"], rel=1e-12), b
        for key in KEYS[:-1]:
            np.testing.assert_allclose(rec[key], recs["c"][key], rtol=1e-10, atol=1e-12, err_msg=(b, key))
    # The simulator's per-agent CasADi backend applies the same limit.
    from synth.simulate.adapters.casadi_law import CasadiBackend
    law = synth.derive(limited)
    a = law.agents[0]
    nu = recs["c"]["nu"]
    c = CasadiBackend(law).control(0, POINT["t"], POINT["x"], POINT["yhat"], POINT["theta_hat"],
                                   POINT["chi"], nu)
    assert c.status == 0 and c.u == math.copysign(0.5, free["u"]) and a.index == 0
    assert c.ubar == pytest.approx(free["ubar"], rel=1e-12)


@pytest.mark.parametrize("backend", ["casadi", "c"])
def test_point_errors_name_the_file_in_every_backend(tmp_path, capsys, backend):
    p = tmp_path / "bad_point.json"
    p.write_text(json.dumps(dict(POINT, x=[0.9])))
    rc, _, err = run_cli(capsys, "eval", "--plant", str(PAPER), "--agent", "1", "--at", str(p),
                         "--backend", backend)
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "bad_point.json" in err and "'x'" in err
