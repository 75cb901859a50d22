"""An event trigger in the compiled sampled loop (issue 28): a network that is a trigger and
nothing else runs in C, each sender's <P>_<agent>_trigger() asked per out-edge at each sample,
and agrees with the networked event loop bit for bit.

The event loop advances the plants over t_k - t_(k-1), which differs from Ts in the last bit
(synth.nodes.deploy_trigger); the comparison below gives it the compiled loop's own substep of
Ts / m, so that every state, every u and every packet must be the same bits."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import synth
from synth.analysis.bounds import guaranteed_bounds
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.networked import integrate_networked
from synth.simulate.options import sample_count, substeps
from synth.simulate.sampled_c import plant_functions
from synth.simulate.signals import summarize, trajectory_signals
from synth.simulate.trigger_loop import compiled_trigger, integrate_triggered

ROOT = Path(__file__).resolve().parents[1]
TRIGGERED = ROOT / "specs" / "paper_triggered.yaml"
TS = 3.978e-5


def _dynamic_spec(tmp_path: Path) -> Path:
    """tests/data/compose_small.yaml under `leader: input` with Girard's rule and a dwell (as
    tests/test_pil_trigger.py runs it on the target)."""
    text = (ROOT / "tests" / "data" / "compose_small.yaml").read_text().replace("leader: sin(t)\n", "leader: input\n")
    spec = tmp_path / "dyn.yaml"
    spec.write_text(text.replace("  horizon: 0.5\n", "  horizon: 0.5\n  reference: sin(t)\n  network: {trigger: "
                                 "{rule: dynamic, sigma: 0.05, floor: 1.0e-4, beta: 5, eta0: 0.001, dwell: 0.002}}\n"))
    return spec


def _exact_plant(law, cl, Ts: float):
    """The compiled loop's plant step over one sample (m substeps of Ts / m), for the event loop."""
    fn, m = plant_functions(law, cl)[0], substeps(Ts)

    def step(x: np.ndarray, t0: float, u: np.ndarray, dt: float) -> np.ndarray:
        assert abs(dt - Ts) <= 1e-9 * Ts, (dt, Ts)
        z = np.concatenate([x, [t0], u])
        for _ in range(m):
            z = np.asarray(fn(z, Ts / m)).ravel()
        return z[:len(x)]
    return step


def _both(spec: Path, case: str, Ts: float, T: float, **backend_options):
    design = synth.load_spec(spec).at_order()
    law = synth.derive(design)
    be = CBackend(law, **backend_options)
    cl = build_closed_loop(law, case)
    net = design.simulation.network
    names = tuple(a.name for a in design.agents)
    K = sample_count(Ts, T)
    grid = np.linspace(0.0, K * Ts, K + 1)          # every sample kept
    bounds = guaranteed_bounds(design)

    def rows(t, y):
        return summarize(names, trajectory_signals(design, law, cl, bounds, t, y, be), t)

    def u_of(run):
        return trajectory_signals(design, law, cl, bounds, run.t, run.y, be, law_signals=run.law_signals)["u"]
    assert compiled_trigger(net, Ts)
    fast, fast_net = integrate_triggered(design, law, cl, be, names, T, Ts, grid, net, quiet=True, desc="",
                                         progress=None, summarize_rows=rows)
    ref, ref_net = integrate_networked(law, cl, be, names, T, Ts, grid, net, summarize_rows=rows,
                                       plant_step=_exact_plant(law, cl, Ts))
    assert "compiled loop" in fast.stats.method and "networked" in ref.stats.method
    return (fast, fast_net, u_of(fast)), (ref, ref_net, u_of(ref))


def _assert_same_bits(fast, ref, summary_rel: float = 1e-12) -> None:
    (run_f, net_f, u_f), (run_r, net_r, u_r) = fast, ref
    assert run_f.failure is None and run_r.failure is None
    np.testing.assert_array_equal(run_f.t, run_r.t)
    np.testing.assert_array_equal(run_f.y, run_r.y)
    np.testing.assert_array_equal(u_f, u_r)
    assert net_f == net_r           # sent, periodic, fraction, min and mean interval, max_age: equal
    for a, b in zip(run_f.summary, run_r.summary):
        for key in ("zbar_over_rho", "eps_over_beta2", "peak_u", "peak_chi", "final_e"):
            assert getattr(a, key) == pytest.approx(getattr(b, key), rel=summary_rel, abs=1e-15), key


@pytest.fixture(scope="module")
def paper():
    return _both(TRIGGERED, "case2", TS, 0.05)


def test_the_compiled_loop_triggers_as_the_event_loop_bit_for_bit(paper) -> None:
    _assert_same_bits(*paper)
    edges = paper[0][1]["edges"]
    assert {e["edge"] for e in edges} == {"agent3->agent1", "agent3->agent2", "agent2->agent4"}
    for e in edges:     # a trigger that saves packets: 5 of 1256 over the first 0.05 s
        assert 0 < e["sent"] < e["periodic"] == 1256 and e["min_interval"] > 0, e


def test_girards_rule_with_a_dwell_and_leader_input_bit_for_bit(tmp_path: Path) -> None:
    fast, ref = _both(_dynamic_spec(tmp_path), "nominal", 1e-3, 0.3)
    _assert_same_bits(fast, ref)
    e = {d["edge"]: d for d in fast[1]["edges"]}
    assert e["agent1->agent2"]["sent"] == 140 and e["agent1->agent2"]["periodic"] == 300, e    # as on the target
    assert e["agent1->agent2"]["min_interval"] >= 0.002 - 1e-12                                 # the dwell
    assert e["leader->agent1"] == {"edge": "leader->agent1", "sent": 300, "lost": 0, "late": 0, "stale": 0,
                                   "max_age": 0.0}


def test_a_float_package_triggers_alike() -> None:
    """The trigger's parameters and states in the package's float (its <P>_trigger_params). The
    summary's |zbar|/rho differs in float's last bits: the event loop takes it as step's float
    zeta_filter, the compiled loop divides step's float zbar by rho in double (as without a trigger)."""
    fast, ref = _both(TRIGGERED, "case2", TS, 0.02, precision="float")
    _assert_same_bits(fast, ref, summary_rel=1e-6)
    assert all(0 < e["sent"] < e["periodic"] for e in fast[1]["edges"])


def test_a_compiled_loop_that_ignored_the_trigger_would_differ(paper) -> None:
    """The synchronous run (every value current) is not the triggered one: the bits above
    cannot come from a loop that steps on the neighbours' current states."""
    (run_f, _, u_f), _ = paper
    r = synth.simulate.simulate(TRIGGERED, case="case2", sample_period=TS, horizon=0.05, quiet=True, figures=False,
                                network={})
    assert "compiled loop" in r.cases[0].stats.method and r.cases[0].network is None
    sync_u = r.cases[0].trajectory.signals["u"]
    assert np.max(np.abs(sync_u - u_f)) > 1e-3


def test_simulate_runs_a_trigger_alone_in_the_compiled_loop_and_delay_in_the_event_loop(tmp_path: Path) -> None:
    r = synth.simulate.simulate(TRIGGERED, case="case2", sample_period=TS, horizon=0.01, quiet=True, figures=False)
    c = r.cases[0]
    assert "compiled loop" in c.stats.method and c.network["held"] == dict.fromkeys(r.agents, True)
    assert all(e["periodic"] == 251 for e in c.network["edges"])
    net = {"trigger": {"rule": "relative", "sigma": 0.02, "floor": 1.0e-4}, "delay": 1.0e-4}
    d = synth.simulate.simulate(TRIGGERED, case="case2", sample_period=TS, horizon=0.01, quiet=True, figures=False,
                                network=net)
    assert "networked" in d.cases[0].stats.method
