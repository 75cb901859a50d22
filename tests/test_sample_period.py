"""synth sample-period: the largest safe sample period, bisected on the sampled loop and confirmed.

The search logic is tested against a fake simulator with a known threshold (fast, any shape
of "holds"), the real thing on the paper's spec over a short horizon, through the C.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import synth
from synth.cli import main
from synth.errors import SpecError
from synth.simulate import period, sample_period, simulate
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.records import AgentSummary, CaseResult, Failure, SolverStats

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
H = 0.5                         # short, and before case 1's Nussbaum peak near t = 0.8 s (proof filter)


@pytest.fixture(scope="module")
def design():
    return synth.load_spec(PAPER).at_order()


@pytest.fixture(scope="module")
def law(design):
    return synth.derive(design)


@pytest.fixture(scope="module")
def found(design, law):
    return sample_period(design, case="case1", law=law, horizon=H)


# ----------------------------------------------------------------------------- a fake simulator

def _fake(holds, calls):
    """run_case for a loop that holds at Ts iff holds(Ts)."""
    def run_case(design, law, options):
        ts = options.sample_period
        calls.append((options.case, ts))
        stats = SolverStats("fake", 0, 0, 0, 0, 0.0)
        if holds(ts):
            s = AgentSummary("a1", 0.5, 0.1, min(0.9, 0.5 + ts), 0.1, 1.0, 0.1, 0.01)
            return CaseResult(options.case, "fake", stats, None, None, (s,))  # type: ignore[arg-type]
        f = Failure("funnel left", "a1", 0.25, "zeta_track = eps/beta_2", "a funnel was left")
        return CaseResult(options.case, "fake", stats, f, None, ())  # type: ignore[arg-type]
    return run_case


@pytest.fixture
def fake(monkeypatch, design):
    calls: list = []

    def install(holds, lam=1e3):
        monkeypatch.setattr(period, "run_case", _fake(holds, calls))
        monkeypatch.setattr(period, "case_stiffness",
                            lambda law, case, T: period.Stiffness(case, lam, 0.5, "a1", "x2", 2.785 / lam))
        return calls
    return install


class _Law:
    def __init__(self, design):
        self.design = design


@settings(max_examples=40, deadline=None)
@given(threshold=st.floats(1e-5, 0.5), lam=st.floats(1.0, 1e5), tol=st.sampled_from([0.05, 0.1, 0.3]))
def test_bisection_brackets_a_threshold_within_the_tolerance(design, threshold, lam, tol):
    calls: list = []
    old_run, old_st = period.run_case, period.case_stiffness
    period.run_case = _fake(lambda ts: ts <= threshold, calls)
    period.case_stiffness = lambda law, case, T: period.Stiffness(case, lam, 0.5, "a1", "x2", 2.785 / lam)
    try:
        r = period.find_sample_period(design, _Law(design), horizon=20.0, tolerance=tol, backend=object(),
                                      min_period=1e-5, max_simulations=200)
    finally:
        period.run_case, period.case_stiffness = old_run, old_st
    assert r.refusal is None, r.refusal
    assert r.sample_period <= threshold < r.failing_period
    assert r.failing_period / r.sample_period <= 1 + tol + 1e-12
    # every reported period was run directly and held, in every case
    held = {ts for _c, ts in calls if ts <= threshold}
    assert r.sample_period in held and all(c in held for c in r.confirmed)
    assert {c for c, ts in calls if ts == r.sample_period} == {"case1", "case2"}
    assert r.simulations == len(calls) <= 200
    assert r.first_failure is not None and r.first_failure.case in ("case1", "case2")


def test_non_monotone_holding_is_refused(design, fake):
    # holds on [8e-4, 1e-3] only: the confirmation below the answer (answer/sqrt(2)) fails
    fake(lambda ts: 8e-4 <= ts <= 1e-3, lam=1e3)
    r = period.find_sample_period(design, _Law(design), horizon=20.0, backend=object(), min_period=1e-5)
    assert r.sample_period is None and r.exit_status == 1
    assert "not monotone" in r.refusal


def test_the_budget_bounds_the_search_and_refuses(design, fake):
    calls = fake(lambda ts: ts <= 1e-4, lam=1.0)
    r = period.find_sample_period(design, _Law(design), horizon=20.0, backend=object(), max_simulations=5)
    assert r.sample_period is None and "--max-simulations 5" in r.refusal
    assert len(calls) == 5


def test_nothing_holds_down_to_the_minimum_period(design, fake):
    fake(lambda ts: False)
    r = period.find_sample_period(design, _Law(design), horizon=20.0, backend=object(), min_period=1e-4)
    assert r.sample_period is None and "--min-period" in r.refusal
    assert r.failing_period == pytest.approx(1e-4)


def test_a_refusal_at_the_minimum_names_the_failing_case_s_stiffness(design, fake):
    # nothing holds: the refusal says why (the failing case's fastest eigenvalue, RK4's step limit)
    fake(lambda ts: False, lam=1.07e9)
    r = period.find_sample_period(design, _Law(design), case="case1", horizon=2.0, backend=object())
    assert r.sample_period is None and r.failing_period == pytest.approx(1e-6)
    assert "case1's fastest closed-loop eigenvalue is 1.07e+09 1/s at t = 0.5 s (agent a1, x2)" in r.refusal
    assert "explicit RK4 would need Ts <= 2.6e-09 s" in r.refusal
    # 2 s / 1e-6 s is the sample cap: lowering --min-period would only be refused
    assert r.refusal.endswith("widen the funnels, or shorten the horizon: at 1e-06 s --min-period is as low as "
                              "the sample cap (2000000 samples) lets it go")
    assert "lower --min-period" not in r.refusal


def test_a_refusal_above_the_floor_says_how_far_min_period_may_go(design, fake):
    fake(lambda ts: False)
    r = period.find_sample_period(design, _Law(design), horizon=20.0, backend=object(), min_period=1e-4)
    assert r.refusal.endswith("lower --min-period (to as little as 1e-05 s, the horizon over 2000000 samples) "
                              "or widen the funnels")


def test_a_min_period_past_the_sample_cap_is_refused_naming_min_period(capsys):
    # It was accepted, and the first probe at 1e-6 s failed naming --sample-period, an option
    # sample-period does not have.
    rc = main(["sample-period", "--plant", str(PAPER), "--min-period", "1e-6", "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "field '--min-period'" in err and "--sample-period" not in err
    assert "2e+07 samples of 1e-06 s over 20 s exceed the cap of 2000000; use a --min-period of at least 1e-05 s" in err


def test_holding_up_to_the_horizon_has_no_failing_period(design, fake):
    fake(lambda ts: True, lam=1.0)
    r = period.find_sample_period(design, _Law(design), horizon=2.0, backend=object())
    assert r.sample_period == 2.0 and r.failing_period is None and r.first_failure is None


def test_the_failing_case_is_run_first(design, fake):
    calls = fake(lambda ts: ts <= 1e-3, lam=1e3)
    period.find_sample_period(design, _Law(design), horizon=20.0, backend=object())
    # once case1 has failed at some Ts, every later probe begins with case1
    first_fail = next(k for k, (_c, ts) in enumerate(calls) if ts > 1e-3)
    starts = [calls[k][0] for k in range(first_fail + 1, len(calls))
              if calls[k - 1][1] != calls[k][1]]
    assert set(starts) == {"case1"}


@pytest.mark.parametrize("kw, field", [
    (dict(max_simulations=0), "--max-simulations"), (dict(tolerance=0.0), "--tolerance"),
    (dict(factor=1.0), "--factor"), (dict(min_period=-1.0), "--min-period"),
    (dict(start=float("nan")), "--start"), (dict(precision="half"), "--precision"),
    (dict(case="case9"), "--case"),
])
def test_bad_options_name_the_field(design, kw, field):
    with pytest.raises(SpecError, match=field):
        period.find_sample_period(design, _Law(design), backend=object(), **kw)


# ----------------------------------------------------------------------------- the real loop

@pytest.mark.slow
def test_the_found_period_is_confirmed_by_simulate(design, law, found):
    r = found
    assert r.refusal is None and r.sample_period is not None
    assert 0 < r.worst_ratio < 1
    ok = simulate(design, case="case1", law=law, horizon=H, sample_period=r.sample_period, quiet=True)
    assert ok.exit_status == 0
    bad = simulate(design, case="case1", law=law, horizon=H, sample_period=r.failing_period, quiet=True)
    assert bad.exit_status == 1
    assert r.failing_period / r.sample_period <= 1.1 + 1e-12
    f = r.first_failure
    assert f.case == "case1" and f.agent in bad.agents and f.time is not None and 0 <= f.time <= H


@pytest.mark.slow
def test_the_fastest_eigenvalue_is_the_jacobians(design, law, found):
    s = found.stiffness[0]
    assert s.case == "case1" and s.max_abs_eigenvalue > 10
    assert s.rk4_limit == pytest.approx(2.785 / s.max_abs_eigenvalue)
    assert s.agent in [a.name for a in design.agents]
    # at the initial state the Jacobian's spectral radius is at most the peak along the run
    cl = build_closed_loop(law, "case1")
    lam0 = np.max(np.abs(np.linalg.eigvals(np.asarray(cl.jac(0.0, cl.x0).full()))))
    assert lam0 <= s.max_abs_eigenvalue * (1 + 1e-9)


@pytest.mark.slow
def test_to_json_is_strict_json(found):
    d = json.loads(json.dumps(found.to_json(), allow_nan=False))
    for k in ("sample_period", "worst_ratio", "failing_period", "first_failure"):
        assert k in d
    assert set(d["first_failure"]) >= {"case", "agent", "signal", "time"}
    assert d["simulations"] == found.simulations == sum(p.simulations for p in found.probes)


@pytest.mark.slow
def test_cli_sample_period_json(capsys):
    rc = main(["sample-period", "--plant", str(PAPER), "--case", "case2", "--horizon", "0.5",
               "--json", "--quiet"])
    out = capsys.readouterr().out
    assert rc == 0, out
    d = json.loads(out)
    assert d["cases"] == ["case2"] and d["sample_period"] > 0 and d["failing_period"] > d["sample_period"]
    assert math.isfinite(d["worst_ratio"]) and d["first_failure"]["case"] == "case2"


@pytest.mark.slow
def test_cli_sample_period_text_and_bad_option(capsys):
    rc = main(["sample-period", "--plant", str(PAPER), "--case", "case2", "--horizon", "0.5", "--quiet",
               "--precision", "float"])
    out = capsys.readouterr().out
    assert rc == 0 and "largest safe sample period" in out and "fastest closed-loop eigenvalue" in out
    rc = main(["sample-period", "--plant", str(PAPER), "--max-simulations", "0", "--quiet"])
    assert rc == 2 and "--max-simulations" in capsys.readouterr().err


@pytest.mark.slow
def test_cli_refusal_exits_1(capsys):
    rc = main(["sample-period", "--plant", str(PAPER), "--case", "case1", "--horizon", "0.5", "--quiet",
               "--max-simulations", "1"])
    cap = capsys.readouterr()
    assert rc == 1 and "no safe sample period confirmed" in cap.err
    # the reason is printed once (it was on stdout and again on stderr)
    assert (cap.out + cap.err).count("--max-simulations 1") == 1 and "--max-simulations 1" in cap.out
    rc = main(["sample-period", "--plant", str(PAPER), "--case", "case1", "--horizon", "0.5", "--quiet",
               "--max-simulations", "1", "--json"])
    cap = capsys.readouterr()
    assert rc == 1 and cap.err.count("--max-simulations 1") == 1       # stdout is JSON: the reason is on stderr


@pytest.mark.slow
def test_float_build_sampled_loop_passes_float_buffers(design, law):
    # The C step of a float build was handed float64 buffers (x, neighbours) as float*:
    # garbage states and |eps/beta_2| ~ 1e8 at the first sample.
    from synth.simulate.adapters.c_runtime import CBackend
    runs = {p: simulate(design, case="case2", law=law, horizon=0.05, sample_period=1e-3, quiet=True,
                        backend=CBackend(law, precision=p)) for p in ("double", "float")}
    assert runs["float"].exit_status == 0, runs["float"].messages()
    a, b = (runs[p].cases[0].trajectory["x"][-1] for p in ("double", "float"))
    assert np.allclose(a, b, rtol=1e-3, atol=1e-4)


# ----------------------------------------------------------------------------- recorded in the package

@pytest.mark.slow
def test_generate_records_the_result_in_manifest_and_header(tmp_path, found, capsys):
    res = tmp_path / "sp.json"
    res.write_text(json.dumps(found.to_json()))
    out = tmp_path / "pkg"
    rc = main(["--plant", str(PAPER), "--out", str(out), "--sample-period-result", str(res)])
    assert rc == 0, capsys.readouterr().err
    m = json.loads((out / "manifest.json").read_text())
    rec = m["sample_period"]
    assert rec["sample_period"] == found.sample_period and rec["cases"] == ["case1"]
    assert rec["failing_period"] == found.failing_period and rec["precision"] == "double"
    header = (out / "paper.h").read_text()
    assert f"measured safe up to {found.sample_period:.4g} s" in header
    assert f"at {found.failing_period:.4g} s a funnel is left" in header
    # without it, the package is the committed one: nothing recorded
    plain = synth.emit.render(synth.derive(synth.load_spec(PAPER).at_order()))
    assert "sample_period" not in plain.manifest and "Sample period:" not in plain.files["paper.h"]


@pytest.mark.parametrize("edit, msg", [
    (lambda d: d.update(spec_digest="0" * 64), "spec_digest"),
    (lambda d: d.update(precision="float"), "precision"),
    (lambda d: d.update(design="other"), "design"),
    (lambda d: d.update(sample_period=None, refusal="budget"), "no confirmed sample period"),
    (lambda d: d.update(sample_period=float("inf")), "sample_period"),
    (lambda d: d.update(cases=["case1 */ int x; /*"]), "cases"),
    # a record that contradicts itself or the spec: it would be printed into the header as measured
    (lambda d: d.update(worst_ratio=5), "'worst_ratio' 5 is not below 1"),
    (lambda d: d.update(worst_ratio=1.0), "'worst_ratio' 1 is not below 1"),
    (lambda d: d.update(failing_period=d["sample_period"] / 2), "is not above the 'sample_period'"),
    (lambda d: d.update(sample_period=1.0, failing_period=None, horizon=0.05), "longer than the 'horizon'"),
    (lambda d: d.update(failing_period=d["horizon"] * 2), "'failing_period'"),
    (lambda d: d.update(cases=["nosuch"]), "'cases' names nosuch, not a case of this spec"),
    (lambda d: d.update(cases=["case1", "case1"]), "names a case twice"),
    (lambda d: d.update(confirmed=[d["sample_period"] * 2]), "'confirmed' holds a period above"),
    (lambda d: d["probes"].append({"sample_period": d["sample_period"] / 3, "holds": False}),
     "at or below the 'sample_period'"),
    (lambda d: d["probes"].append({"sample_period": d["sample_period"] / 3, "holds": True, "worst_ratio": 3}),
     "not below 1"),
    (lambda d: d.update(probes="all held"), "'probes' must be a list"),
])
@pytest.mark.slow
def test_a_stale_or_foreign_result_is_refused(tmp_path, found, capsys, edit, msg):
    d = found.to_json()
    edit(d)
    res = tmp_path / "sp.json"
    res.write_text(json.dumps(d))
    out = tmp_path / "pkg"
    rc = main(["--plant", str(PAPER), "--out", str(out), "--sample-period-result", str(res)])
    err = capsys.readouterr().err
    assert rc == 2 and "--sample-period-result" in err and msg in err
    assert not out.exists()


def test_a_non_json_result_is_refused(tmp_path, capsys):
    res = tmp_path / "sp.json"
    res.write_text("sample_period: 1e-3\n")
    rc = main(["--plant", str(PAPER), "--out", str(tmp_path / "pkg"), "--sample-period-result", str(res)])
    assert rc == 2 and "not valid JSON" in capsys.readouterr().err
