"""Outputs that do not mislead: huge numbers readable in the console tables, failure labels that
name the funnel that was left, campaign errors counted apart from failures, warnings on set-ups
that cannot mean what they say."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from synth.numfmt import cell, engineering
from synth.simulate.records import AgentSummary, SolverStats

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.mark.parametrize("v, want", [(1e4, "10e+03"), (12345.6, "12.3e+03"), (999999.9, "1e+06"),
                                     (1.234e15, "1.23e+15"), (-3.2e30, "-3.2e+30"), (2.5e-5, "25e-06")])
def test_engineering_notation_has_an_exponent_that_is_a_multiple_of_three(v, want):
    assert engineering(v) == want


def test_the_simulate_table_keeps_its_columns_for_huge_numbers():
    from synth.simulate.results import format_result
    a = AgentSummary("agent1", 3.7e30, 0.5, 0.61, 2.5e12, 1.234e15, 8.0e7, 1e20, 4.4e9, 1.0)
    b = AgentSummary("agent2", 0.25, 0.5, 0.61, 0.3, 3.5, 0.2, 0.01, 4.0, 1.0)
    case = SimpleNamespace(case="case1", backend="c", verdict="bound broken", failure=None, summary=(a, b),
                           stats=SolverStats("Radau", 1, 1, 1, 1, 0.1))
    text = format_result(SimpleNamespace(cases=(case,), out=None))
    rows = text.splitlines()
    head, r1, r2 = rows[1], rows[2], rows[3]
    assert "3.7e+30" in r1 and "1.23e+15" in r1 and "80e+06" in r1 and "100e+18" in r1, r1
    assert "e+" not in r2
    # every cell of the huge row ends where the ordinary row's cell ends
    assert len(r1.rstrip()) == len(r2.rstrip()) and len(head) >= len(r2.rstrip()), (head, r1, r2)


def test_the_compare_table_writes_huge_numbers_in_engineering_notation():
    from synth.compare.write import table
    doc = {"rows": [{"law": "paper", "case": "case1", "held": False, "peak_u": 3.2e30, "rms_u": 1.5e12,
                     "worst_eps_ratio": 2.0e9, "ise": 12.5}]}
    row = table(doc)[2]
    assert "3.2e+30" in row and "1.5e+12" in row and "2e+09" in row and "12.5" in row, row


def test_an_ordinary_cell_is_unchanged():
    assert cell(0.61, "10.4f") == f"{0.61:10.4f}" and cell(float("inf"), "10.4g") == f"{float('inf'):10.4g}"


# ----------------------------------------------------------------------------- campaigns

CAMPAIGN = """\
samples: 2
seed: 3
horizon: 0.05
cases: [case1]
draws:
  sample_period: 0.001
"""


def test_a_campaign_refuses_up_front_a_network_period_that_simulate_refuses(tmp_path, monkeypatch):
    """network.period 1.5 ms over Ts = 1 ms: simulate refuses it; the campaign did too, but sample by
    sample, storing each as a failed sample ("1/2 held", exit 0). Now: one line before anything runs."""
    import synth.campaign.run as run
    from synth.campaign import load_config, run_campaign
    from synth.errors import SpecError
    cfg = tmp_path / "c.yaml"
    cfg.write_text(CAMPAIGN + "sweep:\n  parameters:\n    network.period: [0.002, 0.0015]\n")
    monkeypatch.setattr(run, "derive", lambda *a: pytest.fail("derived before the refusal"))
    with pytest.raises(SpecError) as info:
        run_campaign(PAPER, load_config(cfg), tmp_path / "out", workers=1, quiet=True)
    msg = str(info.value)
    assert info.value.field == "sweep.parameters.network.period", msg
    assert "network.period = 0.0015" in msg and "not a whole multiple" in msg and "use 0.002 s" in msg, msg
    assert not (tmp_path / "out").exists()


def test_a_sample_period_swept_under_the_specs_network_period_is_refused_too(tmp_path):
    from synth.campaign.config import parse_config
    from synth.campaign.run import plan
    from synth.errors import SpecError
    from synth.spec.yamlio import loads_yaml
    spec = tmp_path / "p.yaml"
    spec.write_text(PAPER.read_text().replace("  horizon: 20\n", "  horizon: 20\n  network: {period: 0.002}\n"))
    assert "network: {period: 0.002}" in spec.read_text()
    swept = "sweep:\n  parameters:\n    sample_period: [0.001, 0.0015]\n"
    text = CAMPAIGN.replace("draws:\n  sample_period: 0.001\n", swept)
    with pytest.raises(SpecError) as info:
        plan(spec, parse_config(loads_yaml(text.encode(), "c.yaml"), "c.yaml"))
    assert info.value.field == "sweep.parameters.sample_period" and "sample_period = 0.0015" in str(info.value)


@pytest.fixture(scope="module")
def tiny_campaign(tmp_path_factory):
    from synth.campaign import load_config, run_campaign
    tmp = tmp_path_factory.mktemp("camp")
    cfg = tmp / "c.yaml"
    cfg.write_text(CAMPAIGN)
    run_campaign(PAPER, load_config(cfg), tmp / "out", workers=1, quiet=True)
    return tmp / "out"


def test_errors_and_failures_are_separate_counts(tiny_campaign, tmp_path, capsys):
    import shutil
    import sqlite3

    from synth.cli import main
    camp = tmp_path / "camp"
    shutil.copytree(tiny_campaign, camp, symlinks=True)
    db = sqlite3.connect(camp / "campaign.sqlite")
    db.execute("UPDATE samples SET held = 0, failure_kind = 'error', message = 'field x: refused' WHERE j = 0")
    db.execute("UPDATE samples SET held = 1, failure_kind = NULL WHERE j = 1")
    db.commit()
    db.close()
    assert main(["campaign", "report", str(camp)]) == 1
    out, err = capsys.readouterr()
    import json
    s = json.loads((camp / "summary.json").read_text())
    assert (s["samples"], s["held"], s["failed"], s["errors"], s["hold_rate"]) == (2, 1, 0, 1, 1.0), s
    assert s["failures"] == {} and s["error_messages"] == ["field x: refused"]
    assert s["per_design"][0]["errors"] == 1 and s["per_design"][0]["hold_rate"] == 1.0
    assert out.startswith("1/1 samples held (100.0%") and "1 sample could not run (errors, not counted)" in out, out
    assert "field x: refused" in err


# ----------------------------------------------------------------------------- gain: that vanishes

COMPARE = ROOT / "specs" / "compare"


@pytest.mark.parametrize("spec, gain, where", [
    ("low-complexity.yaml", "0", "at t = 0, x = (2, 0.6)"),
    ("ppc-known-gain.yaml", "0", "at t = 0, x = (2, 0.6)"),
    ("ppc-known-gain.yaml", "x1 - 2", "at t = 0, x = (2, 0.6)"),       # agent1 starts at x1 = 2
])
def test_a_gain_that_vanishes_where_the_agent_starts_is_refused(spec, gain, where):
    import re

    import synth
    from synth.errors import SpecError
    text = (COMPARE / spec).read_text()
    text, k = re.subn(r"(name: agent1,.*gain: )[^}]+}", lambda m: m.group(1) + gain + "}", text, count=1)
    assert k == 1
    line = next(i for i, ln in enumerate(text.splitlines(), 1) if "name: agent1," in ln)
    with pytest.raises(SpecError) as info:
        synth.loads_spec(text, spec).at_order()
    e = info.value
    assert e.field == "agents[0] (agent1).gain" and e.line == line and e.path == spec, str(e)
    assert where in e.reason and ("sign(0)" in e.reason) == spec.startswith("low"), e.reason


def test_a_gain_that_does_not_vanish_where_the_agents_start_is_accepted():
    import synth
    for spec in ("low-complexity.yaml", "ppc-known-gain.yaml"):
        synth.loads_spec((COMPARE / spec).read_text(), spec).at_order()


def test_a_constant_zero_gain_is_refused_without_a_simulation_section():
    import synth
    from synth.errors import SpecError
    text = (COMPARE / "ppc-known-gain.yaml").read_text().replace("gain: -0.65", "gain: 0.0")
    text = text[:text.index("simulation:")]
    with pytest.raises(SpecError) as info:
        synth.loads_spec(text, "k.yaml").at_order()
    assert info.value.field == "agents[0] (agent1).gain" and "is 0 at t = 0" in info.value.reason


# ----------------------------------------------------------------------------- failure labels

@pytest.mark.parametrize("ts", [None, 0.001])
def test_a_low_complexity_failure_names_the_step_funnel_that_was_left(ts):
    """The n = 3 chain of tests/test_families_low_complexity.py leaves a funnel near t = 2.17 s
    while |eps|/beta_2 stays near 0.53: the label blamed zeta_track = eps/beta_2. It is xi_3's."""
    import math
    import sys
    sys.path.insert(0, str(ROOT / "tests"))
    from test_families_low_complexity import FUNNELS, C, spec

    from synth.simulate import simulate
    r = simulate(spec(3), quiet=True, backend="c", sample_period=ts, figures=False)
    c = r.cases[0]
    f = c.failure
    assert f is not None and f.kind == "funnel left" and c.summary[0].eps_over_beta2 < 0.6, (f, c.summary)
    assert f.signal == "xi_3 = (x_3 - alpha_2)/rho_3", f
    assert "zeta_track" not in f.message and "step 3's funnel (law: low-complexity)" in f.message, f.message
    # by hand, at the last row: steps 1 and 2 inside, step 3 at (or past) its edge
    tr = c.trajectory
    t, x, target = float(tr.t[-1]), tr["x"][-1, 0, :], float(tr["yhat_d"][-1, 0, 0])
    xis = []
    for k in range(3):
        p0, pinf = FUNNELS[k]
        xi = (x[k] - target) / ((p0 - pinf) * math.exp(-t) + pinf)
        xis.append(abs(xi))
        target = -C[k] * math.log((1 + xi) / (1 - xi)) if abs(xi) < 1 else math.nan
    assert xis[0] < 1 and xis[1] < 1 and xis[2] > 0.99, xis


# ----------------------------------------------------------------------------- compare

def test_compare_searches_no_sample_period_for_a_law_that_broke_in_continuous_time(monkeypatch, tmp_path):
    """The search of a law whose continuous run already broke a bound only finds failing periods
    (13.6 min for three laws, almost all on such a law): skipped, with the reason in the notes."""
    from dataclasses import replace

    import synth.compare as cmp
    from synth.simulate.records import Failure
    searched = []
    def safe_period(law, case, horizon):
        searched.append(law.design.law)
        return 0.01, None
    monkeypatch.setattr(cmp.target, "safe_period", safe_period)
    real = cmp.simulate

    def simulate(design, **kw):     # the nussbaum law's run breaks its bound (a funnel left at 0.1 s)
        r = real(design, **kw)
        if design.law != "nussbaum":
            return r
        broken = Failure("funnel left", "agent1", 0.1, "zeta_filter = zbar/rho", "a funnel was left at t = 0.1 s")
        return replace(r, cases=tuple(replace(c, failure=broken) for c in r.cases))
    monkeypatch.setattr(cmp, "simulate", simulate)
    specs = [COMPARE / "paper.yaml", COMPARE / "nussbaum.yaml"]
    r = cmp.compare(specs, case="case1", horizon=0.2, sample_period_search=True, on_target=False)
    rows = {row["law"]: row for row in r.doc["rows"]}
    assert searched == ["paper"], searched
    assert rows["paper"]["safe_ts"] == 0.01 and rows["nussbaum"]["safe_ts"] is None
    note = rows["nussbaum"]["notes"]["safe_ts"]
    assert note.startswith("not searched: the continuous-time run is bound broken") and "t = 0.1 s" in note, note


# ----------------------------------------------------------------------------- set-ups warned

def test_a_network_delay_past_the_horizon_is_warned(tmp_path, capsys):
    from synth.cli import main
    net = tmp_path / "late.yaml"
    net.write_text("delay: 30\n")
    main(["simulate", "--plant", str(PAPER), "--case", "case1", "--sample-period", "0.01", "--network", str(net),
          "--horizon", "0.05", "--quiet", "--no-figures", "--out", str(tmp_path / "r")])
    err = capsys.readouterr().err
    warned = [ln for ln in err.splitlines() if ln.startswith("synth: warning: case1: the network's delay of edge")]
    assert len(warned) == 3 and "agent3->agent1 (30 s fixed)" in err and "horizon (0.05 s)" in err, err


def test_a_network_delay_within_the_horizon_is_not_warned():
    from synth.simulate.setup_warnings import delay_warnings
    from synth.spec.network import Delay
    edge = SimpleNamespace(sender=0, receiver=1, delay=Delay(fixed=0.5))
    assert delay_warnings(SimpleNamespace(edges=(edge,)), 1.0, ("a", "b")) == []
    assert len(delay_warnings(SimpleNamespace(edges=(edge,)), 0.5, ("a", "b"))) == 1


def test_a_pil_sample_period_far_above_the_recorded_safe_period_is_warned(monkeypatch, tmp_path, capsys):
    import synth.emit.period_record as pr
    import synth.pil as pil
    from synth.cli import main
    from synth.errors import SynthError
    seen = []
    monkeypatch.setattr(pr, "load_sample_period_record", lambda path, design, precision: (
        seen.append((design.name, precision)), {"sample_period": 0.001})[1])

    def stop(*a, **k):
        raise SynthError("stopped before the run")
    monkeypatch.setattr(pil, "pil", stop)
    rec = tmp_path / "sp.json"
    for ts, warned in (("0.01", True), ("0.0015", False)):
        rc = main(["pil", "--plant", str(PAPER), "--sample-period", ts, "--sample-period-result", str(rec)])
        err = capsys.readouterr().err
        assert rc == 2 and ("synth: warning: --sample-period 0.01 s is 10 times the safe sample period 0.001 s "
                            f"recorded in {rec}" in err) == warned, err
    assert seen == [("paper", "float")] * 2


# ----------------------------------------------------------------------------- deploy-test --free-run

def _deploy(faults, samples=(50, 50)):
    from synth.nodes.deploy import AgentAgreement, DeployResult
    agents = tuple(AgentAgreement(name=f"agent{i + 1}", samples=s, max_du=0.0, max_rel_du=0.0, max_dstate=0.0,
                                  max_dx=0.0, first_fault=f, status=0 if f is None else f[1])
                   for i, (s, f) in enumerate(zip(samples, faults)))
    return DeployResult(design="paper", case="case2", sample_period=2e-3, horizon=0.1, samples=50, processes=3,
                        free_run=True, wall_per_sample=1e-4, agents=agents, host_failure=None)


def test_a_free_run_says_whether_the_funnels_held():
    from synth.nodes.deploy import format_deploy
    ok = _deploy([None, None])
    assert ok.held and ok.to_json()["held"] is True
    assert "the funnels held in the free-running loop: every node ran all 50 samples" in format_deploy(ok)
    bad = _deploy([None, (12, 1)])
    assert not bad.held and bad.to_json()["agents"]["agent2"]["first_fault"] == {"sample": 12,
                                                                                 "status": "performance_violated"}
    assert ("a funnel was NOT held in the free-running loop: agent agent2 reported performance_violated at "
            "sample 12 (t = 0.024 s)") in format_deploy(bad)
    short = _deploy([None, None], samples=(50, 30))
    assert not short.held and "NOT decided: agent agent2 ran 30 of the 50 samples" in format_deploy(short)


def test_a_free_run_whose_funnels_broke_exits_1(monkeypatch, capsys):
    import synth.nodes.deploy as dep
    from synth.cli import main
    for faults, rc in (([None, None], 0), (([None, (3, 1)]), 1)):
        monkeypatch.setattr(dep, "deploy_test", lambda *a, f=faults, **k: _deploy(f))
        assert main(["deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", "2e-3",
                     "--horizon", "0.1", "--free-run"]) == rc
        capsys.readouterr()
