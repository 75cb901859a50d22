"""synth sample-period says what it will cost: an impossible horizon is refused up front, naming
--horizon; every simulation is announced with its samples and an estimate; a warning names
--horizon past WARN_SECONDS; --time-budget refuses; progress comes in simulated time."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import synth
from synth.cli import main
from synth.errors import SpecError
from synth.simulate import cost, period
from synth.simulate.options import sample_count
from synth.simulate.records import AgentSummary, CaseResult, Failure, SolverStats

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.fixture(scope="module")
def design():
    return synth.load_spec(PAPER).at_order()


class _Law:
    def __init__(self, design):
        self.design = design


@pytest.fixture
def fake(monkeypatch):
    """A simulator that holds below 1e-3 s, takes 50 us per sample and reports progress."""
    calls: list = []

    def run_case(design, law, options):
        ts = options.sample_period
        K = int(round(20.0 / ts))
        calls.append((options.case, ts, options.progress))
        if options.progress is not None:
            options.progress(10.0)
            options.progress(20.0)
        stats = SolverStats("fake", K, 0, 0, K, K * 5e-5)
        s = AgentSummary("a1", 0.5, 0.1, 0.5, 0.1, 1.0, 0.1, 0.01)
        if ts <= 1e-3:
            return CaseResult(options.case, "fake", stats, None, None, (s,))  # type: ignore[arg-type]
        f = Failure("funnel left", "a1", 0.25, "zeta_track = eps/beta_2", "a funnel was left")
        return CaseResult(options.case, "fake", stats, f, None, ())  # type: ignore[arg-type]

    def stiffness(law, case, T):
        return period.Stiffness(case, 1e3, 0.5, "a1", "x2", 2.785e-3)
    monkeypatch.setattr(period, "run_case", run_case)
    monkeypatch.setattr(period, "case_stiffness", stiffness)
    return calls


def test_a_horizon_no_period_can_simulate_is_refused_before_any_work(design, monkeypatch):
    # The continuous-time stiffness run over 1e300 s used to take minutes before the refusal,
    # which then named --sample-period; it must name --horizon, before anything runs.
    def never(*a, **k):
        raise AssertionError("the search started")
    monkeypatch.setattr(period, "case_stiffness", never)
    monkeypatch.setattr(period, "run_case", never)
    with pytest.raises(SpecError) as err:
        period.find_sample_period(design, _Law(design), horizon=1e300, backend=object())
    assert err.value.field == "--horizon" and "at most 2000 s" in str(err.value)


def test_the_cli_refuses_the_horizon_in_one_line(capsys, monkeypatch):
    def never(*a, **k):
        raise AssertionError("the search started")
    monkeypatch.setattr(period, "case_stiffness", never)
    rc = main(["sample-period", "--plant", str(PAPER), "--case", "case2", "--horizon", "1e300"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--horizon" in err[0] and "--sample-period" not in err[0]


def test_every_simulation_is_announced_with_its_samples_and_an_estimate(design, fake):
    lines: list[str] = []
    r = period.find_sample_period(design, _Law(design), case="case2", horizon=20.0, backend=object(),
                                  quiet=False, report=lines.append, start=4e-3)
    assert r.refusal is None and len(lines) == r.simulations == len(fake)
    first, second = lines[0], lines[1]
    assert first.startswith("case2 at Ts = 0.004 s: 5000 samples (40 plant substeps each), about ")
    assert "us/sample assumed" in first
    # after one run the estimate is the measured 50 us per sample, scaled by the substeps
    assert "us/sample measured" in second
    assert [p.samples for p in r.probes] == [sample_count(p.sample_period, 20.0) for p in r.probes]
    assert all("samples" in p for p in r.to_json()["probes"])


def test_a_long_simulation_is_a_warning_that_names_horizon(design, fake, monkeypatch):
    monkeypatch.setattr(period, "WARN_SECONDS", 0.0)
    lines: list[str] = []
    period.find_sample_period(design, _Law(design), case="case2", horizon=20.0, backend=object(),
                              quiet=True, report=lines.append, start=4e-3)
    assert lines and all(x.startswith("warning: ") and "--horizon (now 20 s)" in x for x in lines)


def test_quiet_announces_nothing_but_warnings(design, fake):
    lines: list[str] = []
    period.find_sample_period(design, _Law(design), case="case2", horizon=20.0, backend=object(),
                              quiet=True, report=lines.append, start=4e-3)
    assert lines == []


def test_the_time_budget_refuses_before_the_simulation_runs(design, fake):
    # the first (4e-3 s, 5000 samples) is estimated at 0.16 s from the prior and runs; then 50 us
    # per sample measured at 40 substeps makes 1e-3 s (20000 samples, 10 substeps) about 0.42 s
    r = period.find_sample_period(design, _Law(design), case="case2", horizon=20.0, backend=object(),
                                  start=4e-3, time_budget=0.3)
    assert r.sample_period is None and r.exit_status == 1
    assert "--time-budget" in r.refusal and "shorten --horizon (now 20 s)" in r.refusal
    assert "samples" in r.refusal
    assert len(fake) == r.simulations == 1                 # refused before the second simulation
    with pytest.raises(SpecError):
        period.find_sample_period(design, _Law(design), horizon=20.0, backend=object(), time_budget=-1.0)


def test_each_simulation_reports_progress_in_simulated_time(design, fake):
    period.find_sample_period(design, _Law(design), case="case2", horizon=20.0, backend=object(), start=4e-3)
    assert fake and all(callable(p) for _c, _ts, p in fake)


def test_the_estimate_scales_with_the_plant_substeps():
    c = cost.Cost(agents=4)
    r = CaseResult("c", "fake", SolverStats("fake", 0, 0, 0, 1000, 0.01), None, None, ())  # type: ignore[arg-type]
    c.measured(r, 1, 0.5)
    est1, how = c.estimate(1000, 1)
    assert est1 == pytest.approx(0.49 + 0.01) and "10 us/sample measured" in how
    est10, _ = c.estimate(1000, 10)
    assert est10 > est1
    # a short run at 1000 us/sample (a failure after 10 samples) is pooled, not taken alone
    short = CaseResult("c", "fake", SolverStats("fake", 0, 0, 0, 10, 0.01), None, None, ())  # type: ignore[arg-type]
    c.measured(short, 1, 0.02)
    _est, how = c.estimate(1000, 1)
    assert "19.8 us/sample measured" in how


def test_the_json_of_a_real_search_lists_the_probe_sizes(capsys):
    rc = main(["sample-period", "--plant", str(PAPER), "--case", "case2", "--horizon", "0.05", "--json",
               "--quiet", "--max-simulations", "3"])
    out = json.loads(capsys.readouterr().out)
    assert rc in (0, 1) and out["probes"]
    assert all(p["samples"] == sample_count(p["sample_period"], 0.05) for p in out["probes"])
