"""The actuator limit in the loop (issue 24, section 1; issue 23's peak_u item).

``u_max`` (global, and per agent: ``agents[i].u_max`` over the global one) is applied by the
generated C and by every loop that drives the plant; every summary reports per agent the peak
of the law's command before the limit (``peak_u_command``) and the share of the time u sat at the
limit (``u_saturated_fraction``); u in every record is what the C applied (0 after a non-OK
status), so peak_u is finite and agrees across summary.json, the campaign store and compare.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from synth import cli
from synth.simulate import simulate
from synth.simulate.saturation import window_fractions
from synth.simulate.signals import saturated_time
from synth.spec.model import loads_spec
from synth.spec.schema import spec_schema

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
AGENT1 = "c: [1, 1],     gamma: 0.5, filter_c: 4}"
HORIZON = 0.5
# agent1 under its own limit 5 (it saturates and its law overflows within 0.5 s in case 2), the
# others under the global 100
LIMITS = np.array([5.0, 100.0, 100.0, 100.0])


def paper_text(u_max: float | None = 100.0, agent1: float | None = 5.0, network: str = "") -> str:
    text = PAPER.read_text()
    if u_max is not None:
        text = text.replace("\nagents:", f"\nu_max: {u_max!r}\nagents:", 1)
    if agent1 is not None:
        text = text.replace(AGENT1, AGENT1[:-1] + f", u_max: {agent1!r}}}", 1)
    if network:
        text = text.replace("simulation:\n  horizon: 20\n", f"simulation:\n  horizon: 20\n  network: {network}\n", 1)
    return text


def design(**kw):
    return loads_spec(paper_text(**kw), "limited.yaml").at_order()


def _refused(tmp_path, capsys, text: str) -> str:
    spec = tmp_path / "bad.yaml"
    spec.write_text(text)
    assert cli.main(["bounds", "--plant", str(spec)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


# ----------------------------------------------------------------------------- the spec

def test_an_agents_own_limit_overrides_the_global_one():
    d = design()
    assert d.u_limits == (5.0, 100.0, 100.0, 100.0)
    assert design(u_max=None).u_limits == (5.0, None, None, None)
    assert design(agent1=None).u_limits == (100.0,) * 4
    assert not design(u_max=None, agent1=None).has_u_max


@pytest.mark.parametrize("value, words", [("0", "must be positive"), ("-3", "must be positive"),
                                          ("abc", "expected a number"), ("null", "is empty"),
                                          ("1e300", "finite number")])
def test_a_bad_agent_limit_is_refused_in_one_line_naming_the_field(tmp_path, capsys, value, words):
    err = _refused(tmp_path, capsys, PAPER.read_text().replace(AGENT1, AGENT1[:-1] + f", u_max: {value}}}", 1))
    assert "agents[0] (agent1).u_max" in err and words in err


def test_the_schema_knows_the_agent_limit():
    agent = spec_schema()["properties"]["agents"]["items"]
    assert agent["properties"]["u_max"]["exclusiveMinimum"] == 0


# ----------------------------------------------------------------------------- the C

def test_the_header_defines_each_agents_limit_and_the_command(tmp_path):
    spec = tmp_path / "limited.yaml"
    spec.write_text(paper_text())
    assert cli.main(["--plant", str(spec), "--out", str(tmp_path / "code")]) == 0
    h = (tmp_path / "code" / "limited.h").read_text() if (tmp_path / "code" / "limited.h").exists() \
        else (tmp_path / "code" / "paper.h").read_text()
    assert "#define PAPER_U_MAX 100.0" in h
    assert "#define PAPER_AGENT1_U_MAX 5.0" in h and "#define PAPER_AGENT2_U_MAX 100.0" in h
    assert "u_command;" in h
    c1 = (tmp_path / "code" / "paper_agent1.c").read_text()
    assert "PAPER_AGENT1_U_MAX" in c1 and "out->u_command = out->u;" in c1 and "out->u_command = 0;" in c1


def test_without_a_limit_the_control_result_has_no_command(tmp_path):
    assert cli.main(["--plant", str(PAPER), "--out", str(tmp_path / "code")]) == 0
    h = (tmp_path / "code" / "paper.h").read_text()
    assert "u_command" not in h and "U_MAX" not in h


@pytest.mark.parametrize("backend", ["c", "casadi", "sympy"])
def test_eval_applies_the_agents_own_limit_and_reports_the_command(backend):
    from synth.evaluate import evaluate
    point = {"t": 0.3, "x": [0.9, 0.2], "yhat": [0.5, 0.4], "neighbors": {"3": [0.4, 0.3]},
             "theta_hat": [0.1], "chi": 0.2}
    spec = loads_spec(paper_text(u_max=100.0, agent1=0.5), "limited.yaml")
    rec = evaluate(spec, 1, point, backend=backend)
    assert rec["status"] == "ok" and abs(rec["u_command"]) > 0.5
    assert rec["u"] == math.copysign(0.5, rec["u_command"])
    assert list(rec)[:3] == ["nu", "u", "u_command"]
    # agent 2 is under the global 100, which this point does not reach: u is the command
    rec2 = evaluate(spec, 2, dict(point, neighbors={"3": [0.4, 0.3]}), backend=backend)
    assert rec2["u"] == rec2["u_command"]
    free = evaluate(loads_spec(PAPER.read_text(), "paper.yaml"), 1, point, backend=backend)
    assert "u_command" not in free and free["u"] == pytest.approx(rec["u_command"], rel=1e-12)


# ----------------------------------------------------------------------------- the summary's measures

def test_saturated_time_is_time_weighted_with_each_row_held():
    t = np.array([0.0, 1.0, 1.5, 3.5])
    u = np.array([5.0, 5.0, 1.0, 5.0])
    cmd = np.array([9.0, 5.0, 1.0, 7.0])        # clipped at rows 0 and 3 only
    assert saturated_time(t, u, cmd) == 1.0    # row 0 held for 1 s; the last row holds for nothing
    width, share = window_fractions(t, u[:, None], cmd[:, None], 4.0)
    assert width == pytest.approx(0.4) and share[0] == pytest.approx(1.0)     # the last row held to t_fail


# ----------------------------------------------------------------------------- every loop

LOOPS = {
    "continuous C": {},
    "continuous CasADi": {"backend": "casadi"},
    "sampled compiled": {"sample_period": 1e-3},
    "sampled Python": {"sample_period": 1e-3, "sampled_loop": "python"},
}


def _check_run(c):
    u = c.trajectory["u"]
    assert np.isfinite(u).all()                                     # u as applied: never NaN
    assert np.all(np.abs(u) <= LIMITS)                              # each agent's own limit
    s = {a.agent: a for a in c.summary}
    assert s["agent1"].peak_u == 5.0 and s["agent1"].peak_u_command > 5.0
    assert 0.9 < s["agent1"].u_saturated_fraction <= 1.0
    assert s["agent3"].u_saturated_fraction == 0.0 and s["agent3"].peak_u_command == s["agent3"].peak_u
    assert all(math.isfinite(a.peak_u) for a in c.summary)
    # it broke at the limit, and its failure line says so
    assert c.failure is not None and "sat at its limit u_max = 5" in c.failure.message
    assert c.failure.saturated_agent == "agent1"


@pytest.mark.parametrize("loop", list(LOOPS))
def test_every_loop_honours_each_agents_limit(loop):
    r = simulate(design(), case="case2", horizon=HORIZON, quiet=True, figures=False, **LOOPS[loop])
    _check_run(r.cases[0])


@pytest.mark.parametrize("network", ["{seed: 1, delay: 2.0e-3, loss: 0.1}",
                                     "{seed: 1, delay: 2.0e-3, agents: {agent2: {sample_period: 2.0e-3}}}"],
                         ids=["one clock (compiled)", "own clocks (event loop)"])
def test_a_networked_run_honours_each_agents_limit(network):
    r = simulate(design(network=network), case="case2", horizon=HORIZON, quiet=True, figures=False,
                 sample_period=1e-3)
    assert r.cases[0].network is not None
    _check_run(r.cases[0])


def test_the_casadi_and_c_loops_agree_on_the_measures():
    a, b = (simulate(design(), case="case2", horizon=0.3, quiet=True, figures=False, backend=be).cases[0]
            for be in ("c", "casadi"))
    for x, y in zip(a.summary, b.summary):
        assert x.peak_u == pytest.approx(y.peak_u, rel=1e-6)
        assert x.u_saturated_fraction == pytest.approx(y.u_saturated_fraction, abs=0.02)


def test_a_loop_without_limit_reports_the_command_as_u():
    r = simulate(design(u_max=None, agent1=None), case="case2", horizon=0.2, quiet=True, figures=False)
    for a in r.cases[0].summary:
        assert a.peak_u_command == a.peak_u and a.u_saturated_fraction == 0.0


# ----------------------------------------------------------------------------- done when: synth simulate

def test_simulate_on_the_paper_with_u_max_100_applies_the_limit(tmp_path, capsys):
    """Issue 24's done-when, on a short horizon: applied |u| <= 100 in every record, the summary
    (summary.json and the console) reports u_saturated_fraction, and case 1 breaks at the limit
    (chi winds up while u sits there) and says so."""
    spec = tmp_path / "paper.yaml"
    spec.write_text(paper_text(u_max=100.0, agent1=None))
    out = tmp_path / "out"
    code = cli.main(["simulate", "--plant", str(spec), "--case", "all", "--horizon", "1.2", "--out", str(out),
                     "--quiet", "--no-figures"])
    assert code == 1
    console = capsys.readouterr()
    assert "u sat %" in console.out and "peak |cmd|" in console.out
    summary = json.loads((out / "summary.json").read_text())
    for case in ("case1", "case2"):
        npz = np.load(out / f"{case}.npz")
        assert np.all(np.abs(npz["u"]) <= 100.0) and np.isfinite(npz["u"]).all()
        with open(out / f"{case}.csv") as fh:
            header = fh.readline().strip().split(",")
            rows = np.loadtxt(fh, delimiter=",")
        cols = [k for k, h in enumerate(header) if h.startswith("u_")]
        assert np.all(np.abs(rows[:, cols]) <= 100.0)
        for a in summary["cases"][case]["agents"].values():
            assert 0.0 <= a["u_saturated_fraction"] <= 1.0 and a["peak_u"] <= 100.0
            assert a["peak_u_command"] >= a["peak_u"]
    one = summary["cases"]["case1"]
    assert one["agents"]["agent1"]["u_saturated_fraction"] > 0.1
    assert "sat at its limit u_max = 100" in one["failure"]["message"]
    assert "sat at its limit u_max = 100" in console.err


def test_a_run_that_fails_without_a_limit_has_a_finite_u_and_peak(tmp_path):
    """u after the non-OK status is the C's 0, so peak_u is finite (it was inf before)."""
    r = simulate(design(u_max=None, agent1=None), case="case1", horizon=3.0, quiet=True, figures=False,
                 sample_period=1e-3)
    c = r.cases[0]
    assert c.failure is not None
    assert np.isfinite(c.trajectory["u"]).all() and all(math.isfinite(a.peak_u) for a in c.summary)


# ----------------------------------------------------------------------------- campaign and compare

CAMPAIGN = """\
samples: 1
seed: 3
horizon: 0.5
backend: c
cases: [case2]
draws:
  sample_period: 0.001
sweep:
  parameters:
    u_max: [5]
"""


@pytest.mark.slow
def test_a_campaign_sweeps_the_limit_over_every_agent_and_stores_the_measures(tmp_path):
    from synth.campaign import load_config, run_campaign, write_report
    from synth.campaign.store import Store
    spec = tmp_path / "limited.yaml"
    spec.write_text(paper_text(u_max=100.0, agent1=7.0))   # the sweep's value replaces agent1's own 7 too
    cfg = tmp_path / "c.yaml"
    cfg.write_text(CAMPAIGN)
    out = tmp_path / "camp"
    run_campaign(spec, load_config(cfg), out, workers=1, quiet=True)
    report = write_report(out)
    st = Store(out)
    rows = {r.point: r for r in st.rows()}
    st.close()
    assert rows[0].peak_u == 5.0 and rows[0].peak_u_command > 5.0 and rows[0].u_saturated_fraction > 0.9
    # peak_u agrees with synth simulate of the same design point
    d = loads_spec(paper_text(u_max=5.0, agent1=None), "limited.yaml").at_order()
    sim = simulate(d, case="case2", horizon=0.5, quiet=True, figures=False, sample_period=1e-3).cases[0]
    assert rows[0].peak_u == max(a.peak_u for a in sim.summary)
    assert rows[0].peak_u_command == pytest.approx(max(a.peak_u_command for a in sim.summary), rel=1e-9)
    assert report["peak_u"] == max(r.peak_u for r in rows.values())
    assert report["peak_u_command"] == max(r.peak_u_command for r in rows.values())
    assert "Infinity" not in (out / "summary.json").read_text()


@pytest.mark.slow
def test_compare_rows_report_the_limit_and_agree_with_simulate(tmp_path):
    from synth.compare import compare
    study = ROOT / "specs" / "compare"
    specs = []
    for name in ("paper", "ppc-known-gain"):
        text = (study / f"{name}.yaml").read_text().replace("\nagents:", "\nu_max: 5\nagents:", 1)
        p = tmp_path / f"{name}.yaml"
        p.write_text(text)
        specs.append(p)
    r = compare(specs, case="case2", out=tmp_path / "cmp", horizon=HORIZON, on_target=False)
    md = (tmp_path / "cmp" / "compare.md").read_text()
    assert "peak abs(command)" in md and "u at limit" in md
    for row in r.doc["rows"]:
        assert row["peak_u"] is not None and row["peak_u"] <= 5.0
        assert row["u_saturated_fraction"] is not None and row["peak_u_command"] >= row["peak_u"]
    paper_row = next(row for row in r.doc["rows"] if row["law"] == "paper")
    sim = simulate(specs[0], case="case2", horizon=HORIZON, quiet=True, figures=False).cases[0]
    assert paper_row["peak_u"] == pytest.approx(max(a.peak_u for a in sim.summary), rel=1e-9)
    assert paper_row["u_saturated_fraction"] == pytest.approx(max(a.u_saturated_fraction for a in sim.summary))


# ----------------------------------------------------------------------------- PIL and DDS

@pytest.mark.slow
def test_pil_applies_each_agents_limit_on_the_target(tmp_path):
    import shutil
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        pytest.skip("arm-none-eabi-gcc or qemu-system-arm is not on PATH")
    spec = tmp_path / "limited.yaml"
    spec.write_text(paper_text(u_max=100.0, agent1=5.0))
    out = tmp_path / "pil"
    code = cli.main(["pil", "--plant", str(spec), "--case", "case2", "--horizon", "0.05", "--sample-period",
                     "0.001", "--out", str(out), "--quiet"])
    assert code in (0, 1)
    npz = np.load(out / "case2.npz")
    assert np.all(np.abs(npz["u"]) <= LIMITS) and np.isfinite(npz["u"]).all()
    summary = json.loads((out / "summary.json").read_text())
    a1 = summary["cases"]["case2"]["agents"]["agent1"]
    assert a1["peak_u"] == 5.0 and a1["u_saturated_fraction"] > 0.5


@pytest.mark.slow
def test_dds_nodes_apply_each_agents_limit(tmp_path):
    from synth.emit.build import compiler
    from tests.test_dds_nodes import _have_dds
    if compiler() is None or not _have_dds():
        pytest.skip("Cyclone DDS (Debian cyclonedds-dev) is not installed")
    spec = tmp_path / "limited.yaml"
    spec.write_text(paper_text(u_max=100.0, agent1=5.0))
    out = tmp_path / "dep"
    code = cli.main(["deploy-test", "--plant", str(spec), "--case", "case2", "--sample-period", "1e-3",
                     "--horizon", "0.05", "--out", str(out), "--timeout", "120"])
    summary = json.loads((out / "summary.json").read_text())
    assert code == 0 and summary["agree"] is True
    a1 = summary["agents"]["agent1"]
    assert a1["peak_u"] == 5.0 and a1["u_saturated_fraction"] > 0.5 and a1["peak_u_command"] > 5.0
    for name, lim in zip(("agent1", "agent2", "agent3", "agent4"), LIMITS):
        assert summary["agents"][name]["peak_u"] <= lim


def test_the_wrapper_carries_each_agents_limit_and_the_command():
    from synth.emit.cache import cached_wrapper
    from synth.law.backstepping import derive
    m = cached_wrapper(derive(design(u_max=100.0, agent1=0.25)))
    assert m.U_MAX == 100.0 and m.U_LIMITS == (0.25, 100.0, 100.0, 100.0)
    assert "u_command" in m.CONTROL_DTYPE.names
    st, r = m.AGENTS[0].control_status(0.3, [0.9, 0.2], [0.5, 0.4], [0.1], 0.2, 3.0)
    assert st == m.OK and abs(r.u_command) > 0.25 and r.u == math.copysign(0.25, r.u_command)
    x = np.zeros((4, 2))
    first, net = m.paper_network_eval_status(0.3, x, m.states(np.full((4, 2), 5.0), np.zeros((4, 1)),
                                                                          np.zeros(4)))
    assert first != m.OK and (net.status != m.OK).any()        # the pinned agent is far off the leader
    assert np.all(net.u_command[net.status != m.OK] == 0) and np.all(net.u[net.status != m.OK] == 0)


def test_the_report_names_each_agents_own_limit(tmp_path):
    spec = tmp_path / "limited.yaml"
    spec.write_text(paper_text())
    assert cli.main(["report", "--plant", str(spec), "--out", str(tmp_path / "r.md")]) == 0
    assert "| actuator limit | $u_{\\max}$ | $100$ (agent1: $5$) |" in (tmp_path / "r.md").read_text()
