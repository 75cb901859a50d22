"""`synth simulate` on hostile requests: refused up front, or a clean failure, never a hang.

Before these limits: --sample-period 1e300 grew to 8 GB (the plants' RK4 substeps were
unrolled ceil(Ts/1e-4) times), 1e-300 and 1e-7 hung, so did horizon 1e6 and pinf 5e-324;
horizon 5e-324 was a ZeroDivisionError; chi0 = 1e12 and a g that is infinite at x0 were
SciPy's "array must not contain infs or NaNs". And in sampled mode summary.json took its
peaks from the record thinned to the output grid.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import synth
import synth.simulate.options as options
import synth.simulate.sampled as sampled
from synth.cli import main
from synth.errors import SpecError
from synth.simulate import simulate
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.options import MAX_SAMPLES
from synth.spec import expr as ex

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.fixture(scope="module")
def design():
    return synth.load_spec(PAPER).at_order()


@pytest.fixture(scope="module")
def law(design):
    return synth.derive(design)


def no_work(monkeypatch):
    import synth.simulate as sim
    import synth.simulate.run as run

    def fail(*a, **k):
        raise AssertionError("derived or integrated before checking the request")

    monkeypatch.setattr(sim, "derive", fail)
    monkeypatch.setattr(run, "build_closed_loop", fail)


@pytest.mark.parametrize("period, why", [
    ("1e300", "longer than the horizon"),
    ("25", "longer than the horizon"),
    ("1e-300", "exceed the cap"),
    ("1e-7", "exceed the cap"),
    (str(20 / (MAX_SAMPLES + 10)), "exceed the cap"),
])
def test_cli_refuses_a_sample_period_out_of_range_before_any_work(period, why, monkeypatch, capsys):
    no_work(monkeypatch)                # refused before any work: no_work fails the test otherwise
    rc = main(["simulate", "--plant", str(PAPER), "--quiet", "--sample-period", period])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("synth: error:") and err.count("\n") == 1
    assert "'--sample-period'" in err and why in err


def test_sampled_horizon_needing_too_many_plant_substeps_is_refused(design, monkeypatch):
    no_work(monkeypatch)
    with pytest.raises(SpecError, match="substeps"):
        simulate(design, quiet=True, horizon=1e5, sample_period=1.0)


@pytest.mark.parametrize("yaml_value, field, line_text", [
    ("horizon: 5e-324", "simulation.horizon", "horizon"),
    ("horizon: 1e-7", "simulation.horizon", "horizon"),
])
def test_a_tiny_horizon_in_the_spec_is_refused_with_its_line(tmp_path, capsys, yaml_value, field, line_text):
    text = PAPER.read_text().replace("horizon: 20", yaml_value)
    spec = tmp_path / "tiny.yaml"
    spec.write_text(text)
    rc = main(["simulate", "--plant", str(spec), "--quiet", "--out", str(tmp_path / "res")])
    err = capsys.readouterr().err
    line = next(k for k, s in enumerate(text.splitlines(), 1) if s.strip().startswith(line_text))
    assert rc == 2 and err.count("\n") == 1
    assert f"tiny.yaml:{line}" in err and f"'{field}'" in err
    assert not (tmp_path / "res").exists()


@pytest.mark.parametrize("pinf", ["5e-324", "1e-300", "1e-10"])
def test_a_funnel_in_the_subnormal_range_is_refused(pinf):
    text = PAPER.read_text().replace("beta2: {p0: 2.4, pinf: 0.03}", f"beta2: {{p0: 2.4, pinf: {pinf}}}")
    with pytest.raises(SpecError) as exc:
        synth.loads_spec(text, "narrow.yaml").at_order()
    assert exc.value.field == "performance.beta2.pinf" and exc.value.line == 10


@pytest.mark.parametrize("kw, field", [({"horizon": 5e-324}, "horizon"), ({"horizon": float("nan")}, "horizon"),
                                       ({"max_steps": 0}, "--max-steps"),
                                       ({"horizon": 1.0, "dt_out": 0.0}, "dt_out"),
                                       ({"horizon": 1.0, "dt_out": 1e-9}, "dt_out")])
def test_library_arguments_out_of_range_are_spec_errors(design, monkeypatch, kw, field):
    no_work(monkeypatch)
    with pytest.raises(SpecError) as exc:
        simulate(design, quiet=True, **kw)
    assert exc.value.field == field


def test_a_horizon_at_the_minimum_runs(design, law):
    r = simulate(design, case="case1", quiet=True, law=law, backend="casadi", horizon=1e-6)
    assert r.cases[0].failure is None and r.cases[0].trajectory.t[-1] == pytest.approx(1e-6)


def test_the_solver_stops_at_the_step_limit_naming_an_agent(design, law):
    r = simulate(design, case="case2", quiet=True, law=law, backend="casadi", max_steps=40)
    f = r.cases[0].failure
    assert f is not None and f.kind == "step limit" and r.exit_status == 1
    assert f.agent in r.agents and f.agent in f.message and "40 solver steps" in f.message
    assert 0 < f.time < 20


def _with(design, *, g1: str | None = None, chi0_1: float | None = None):
    """The paper's design with agent 1's g in case1 or its chi0 replaced, past spec validation
    (the runtime must cope with whatever reaches it)."""
    sim = design.simulation
    cases = sim.cases
    if g1 is not None:
        tree = ex.parse(g1, allowed=lambda s: s in {"x1", "x2", "t"}).tree
        c = cases[0]
        cases = (dataclasses.replace(c, g=(tree,) + c.g[1:], g_source=(g1,) + c.g_source[1:]),) + cases[1:]
    agents = sim.agents
    if chi0_1 is not None:
        agents = (dataclasses.replace(agents[0], chi0=chi0_1),) + agents[1:]
    return dataclasses.replace(design, simulation=dataclasses.replace(sim, cases=cases, agents=agents))


@pytest.mark.parametrize("backend", ["casadi", "c"])
def test_an_overflowing_nussbaum_gain_at_t0_is_a_clean_failure(design, backend):
    d = _with(design, chi0_1=1e12)
    r = simulate(d, case="case1", quiet=True, backend=backend)
    f = r.cases[0].failure
    assert f is not None and f.agent == "agent1" and f.time == 0.0 and r.exit_status == 1
    assert "agent1" in f.message and "t = 0 s" in f.message
    assert f.kind in ("law overflow", "backend")


@pytest.mark.parametrize("backend", ["casadi", "c"])
def test_a_g_infinite_at_x0_is_a_clean_failure_naming_agent_time_and_signal(design, backend):
    d = _with(design, g1="1/(x1 - 2)")           # agent 1 starts at x1 = 2
    r = simulate(d, case="case1", quiet=True, backend=backend)
    f = r.cases[0].failure
    assert f is not None and f.kind == "non-finite derivative"
    assert (f.agent, f.time, f.signal) == ("agent1", 0.0, "d/dt x2")
    assert "agent1" in f.message and "d/dt x2" in f.message


def test_a_g_that_turns_non_finite_in_sampled_mode_names_the_agent(design):
    d = _with(design, g1="1/(x1 - 2)")
    r = simulate(d, case="case1", quiet=True, horizon=0.01, sample_period=1e-3)
    f = r.cases[0].failure
    assert f is not None and f.kind == "non-finite state" and f.agent == "agent1"
    assert "agent1" in f.message and "(x1)" in f.message and f.time == pytest.approx(1e-3)


class _FunctionSpy:
    """casadi, but every ``Function`` made through it records its instruction count."""

    def __init__(self, made: list[int]) -> None:
        self._made = made

    def __getattr__(self, name):
        return getattr(ca, name)

    def Function(self, *args, **kwargs):
        f = ca.Function(*args, **kwargs)
        self._made.append(int(f.n_instructions()))
        return f


def test_a_long_sample_is_folded_not_unrolled(design, law, monkeypatch):
    """Ts = 15 s is 150000 substeps; unrolled that was 83 s and 3.9 GB. Folded it is quick,
    and it agrees with the same interval taken in shorter samples."""
    cl = build_closed_loop(law, "case1")
    xi = cl.layout.index_arrays()["x"].ravel()
    x0, u = cl.x0[xi], np.array([0.3, -0.2, 0.1, 0.0])
    # The work is the size of the graphs built, not a wall time: the same for 15 s as for 0.25 s
    # (unrolled, 15 s was 60 times the graph of 0.25 s).
    sizes: dict[float, list[int]] = {}
    for Ts in (15.0, 0.25, 0.05):
        made = sizes.setdefault(Ts, [])
        monkeypatch.setattr(sampled, "ca", _FunctionSpy(made))
        F_Ts, _ = sampled._plant_integrator(cl, Ts)
        monkeypatch.undo()
        if Ts == 15.0:
            F15 = F_Ts
        elif Ts == 0.25:
            F = F_Ts
        else:
            F5 = F_Ts
    assert sizes[15.0] and max(sizes[15.0]) <= max(sizes[0.25]), sizes
    a = F(x0, 0.0, u)
    b = x0
    for k in range(5):
        b = F5(b, 0.05 * k, u)
    np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    assert np.all(np.isfinite(F15(x0, 0.0, np.zeros(4))))
    assert options.substeps(15.0) == 150000 and options.substeps(1e-4) == 1 and options.substeps(0.25) == 2502 and options.substeps(0.05) == 500  # noqa: E501


@pytest.mark.slow
def test_sampled_summary_is_taken_at_every_sample_not_on_the_thinned_record(design, law, monkeypatch):
    """Agent 4's |u| in case 1 peaks at sample 67 (Ts = 1 ms): the grid of 10 ms misses it.

    Horizon 0.6 s: with the proof's filter, agent 1's sampled law overflows at t = 0.683 s."""
    kw = dict(case="case1", quiet=True, law=law, horizon=0.6, sample_period=1e-3)
    full = simulate(design, dt_out=1e-3, **kw).cases[0]           # every sample stored
    monkeypatch.setattr(sampled, "THIN_ABOVE", 100)
    thin = simulate(design, dt_out=1e-2, **kw).cases[0]           # every 10th stored
    assert len(thin.trajectory.t) == 61 and len(full.trajectory.t) == 601
    stored_peak = float(np.max(np.abs(thin.trajectory["u"][:, 3])))
    assert stored_peak < 0.95 * full.summary[3].peak_u            # the thinned record misses it
    # The chattering measure is taken on the stored record (docs/simulation.md): not compared here.
    grid_only = {"u_total_variation": 0.0, "u_sign_changes": 0.0}
    for a, b in zip(thin.summary, full.summary):
        assert dataclasses.replace(a, **grid_only) == dataclasses.replace(b, **grid_only)


@pytest.mark.slow
def test_cli_max_steps(tmp_path, monkeypatch, capsys):
    rc = main(["simulate", "--plant", str(PAPER), "--quiet", "--case", "case2", "--max-steps", "30",
               "--out", str(tmp_path / "res")])
    err = capsys.readouterr().err
    assert rc == 1 and "stopped after 30 solver steps" in err and "--max-steps" in err
    no_work(monkeypatch)
    rc = main(["simulate", "--plant", str(PAPER), "--quiet", "--max-steps", "0"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "'--max-steps'" in err
