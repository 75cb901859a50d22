"""Event-triggered sending (simulation.network.trigger): its refusals, its default (no trigger:
the summary as before), the generated C's rule against a rule written here by hand, and the
triggered paper case sending fewer packets with every funnel held."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import synth
from synth import cli
from synth.network.model import load_network
from synth.network.trigger import EdgeTrigger
from synth.simulate import simulate
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.options import sample_count
from synth.simulate.results import format_result
from synth.spec.model import as_design, load_spec
from synth.spec.trigger import Trigger

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
DATA = ROOT / "tests" / "data"
TS = 3.978e-5


def _spec_with(tmp_path: Path, network: str) -> Path:
    text = PAPER.read_text().replace("  cases:\n", network + "  cases:\n", 1)
    p = tmp_path / "paper.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("network, field", [
    ("{trigger: {rule: relative, sigma: 0.1}}", "simulation.network.trigger.floor"),             # Zeno
    ("{trigger: {rule: relative, sigma: 0.1, floor: 0, dwell: 0}}", "simulation.network.trigger.floor"),
    ("{trigger: {rule: dynamic, sigma: 0.1, floor: 0}}", "simulation.network.trigger.floor"),
    ("{trigger: {rule: fixed, threshold: 0}}", "simulation.network.trigger.threshold"),
    ("{trigger: {rule: fixed}}", "simulation.network.trigger.threshold"),
    ("{trigger: {rule: sometimes}}", "simulation.network.trigger.rule"),
    ("{trigger: {sigma: 0.1}}", "simulation.network.trigger.rule"),
    ("{trigger: {rule: relative, sigma: 0.1, floor: 1e-4, threshold: 1}}", "simulation.network.trigger.threshold"),
    ("{trigger: {rule: relative, sigma: -0.1, floor: 1e-4}}", "simulation.network.trigger.sigma"),
    ("{trigger: {rule: dynamic, sigma: 0.1, floor: 1e-4, beta: 0}}", "simulation.network.trigger.beta"),
    ("{trigger: {rule: fixed, threshold: 1e-3, dwell: -1}}", "simulation.network.trigger.dwell"),
    ("{agents: {agent3: {trigger: {rule: relative, sigma: 0.1}}}}", "simulation.network.agents.agent3.trigger.floor"),
    ("{edges: {agent3->agent1: {trigger: {rule: fixed, threshold: 0}}}}",
     "simulation.network.edges.agent3->agent1.trigger.threshold"),
])
def test_a_bad_trigger_is_one_line_naming_its_field(tmp_path, capsys, network, field):
    spec = _spec_with(tmp_path, f"  network: {network}\n")
    code = cli.main(["simulate", "--plant", str(spec), "--case", "case2", "--sample-period", str(TS), "--horizon",
                     "0.01", "--quiet", "--out", str(tmp_path / "o")])
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], lines
    assert not (tmp_path / "o").exists()


def test_a_zero_floor_is_accepted_with_a_dwell():
    design = as_design(load_spec(PAPER), None)
    m = load_network({"trigger": {"rule": "relative", "sigma": 0.1, "floor": 0, "dwell": 1e-3}}, design)
    assert all(e.trigger == Trigger("relative", sigma=0.1, dwell=1e-3) for e in m.edges)


def test_an_edge_overrides_its_agent_which_overrides_the_network():
    design = as_design(load_spec(PAPER), None)
    m = load_network({"trigger": {"rule": "relative", "sigma": 0.1, "floor": 1e-4},
                      "agents": {"agent3": {"trigger": {"rule": "fixed", "threshold": 1e-3}}},
                      "edges": {"agent3->agent1": {"trigger": {"rule": "dynamic", "sigma": 0.2, "floor": 1e-5,
                                                               "beta": 2, "theta": 3, "eta0": 0.01}}}}, design)
    by = {(e.sender, e.receiver): e.trigger for e in m.edges}
    assert by[(2, 0)] == Trigger("dynamic", sigma=0.2, floor=1e-5, beta=2.0, theta=3.0, eta0=0.01)
    assert by[(2, 1)] == Trigger("fixed", threshold=1e-3)
    assert by[(1, 3)] == Trigger("relative", sigma=0.1, floor=1e-4)
    assert m.triggered and not m.is_ideal(TS)


def test_the_schema_knows_the_trigger(tmp_path):
    import jsonschema
    import yaml

    from synth.spec.schema import spec_schema
    as_json = lambda p: json.loads(json.dumps(yaml.safe_load(p.read_text())))    # phi's keys 1, 2 -> "1", "2"
    good = _spec_with(tmp_path, "  network: {trigger: {rule: dynamic, sigma: 0.1, floor: 1.0e-4, beta: 2, "
                                "dwell: 1.0e-3},\n"
                                "            agents: {agent3: {trigger: {rule: fixed, threshold: 1}}}}\n")
    jsonschema.validate(as_json(good), spec_schema())
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(as_json(_spec_with(tmp_path, "  network: {trigger: {rule: never}}\n")), spec_schema())


def _summary(out: Path) -> dict:
    d = json.loads((out / "summary.json").read_text())
    for c in d["cases"].values():
        c["solver"].pop("wall_time")
    return d


@pytest.mark.parametrize("kind", ["own_clocks", "one_clock"])
def test_without_a_trigger_the_summary_is_as_before(tmp_path, kind):
    """The summaries in tests/data were written by the code before triggers existed (main at
    5e5e942), for a network on the event loop (own clocks) and on the compiled loop (one clock)."""
    before = json.loads((DATA / "network_summary_before_trigger.json").read_text())[kind]
    simulate(PAPER, case="case2", sample_period=TS, horizon=0.02, out=tmp_path / "o", quiet=True, figures=False,
             network=DATA / f"network_{kind}.yaml")
    assert _summary(tmp_path / "o") == before


# ---- the generated C against the rule written out by hand


class HandRule:
    """The rule of synth.spec.trigger, written out by hand from its text (not from the C)."""

    def __init__(self, trig: Trigger, y0):
        self.t, self.y_sent, self.t_sent, self.eta = trig, [float(v) for v in y0], 0.0, trig.eta0

    def __call__(self, t, dt, y, zbar) -> bool:
        tr = self.t
        e = max(abs(a - b) for a, b in zip(y, self.y_sent))
        level = tr.threshold if tr.rule == "fixed" else tr.sigma * abs(zbar) + tr.floor
        if (t - self.t_sent) + 0.5 * dt < tr.dwell:
            fire = False
        elif tr.rule == "dynamic":
            fire = self.eta + tr.theta * (level - e) < 0
        else:
            fire = e > level
        if tr.rule == "dynamic":
            g = level if fire else level - e
            self.eta = max(0.0, self.eta + dt * (-tr.beta * self.eta + g))
        if fire:
            self.y_sent, self.t_sent = [float(v) for v in y], t
        return fire


@pytest.fixture(scope="module")
def backend():
    return CBackend(synth.derive(synth.load_spec(PAPER).at_order()))


@pytest.mark.parametrize("trig", [
    Trigger("fixed", threshold=0.02),
    Trigger("fixed", threshold=0.0, dwell=5 * TS),
    Trigger("relative", sigma=0.3, floor=0.01, dwell=3 * TS),
    Trigger("dynamic", sigma=0.3, floor=0.005, beta=50.0, theta=2.0, eta0=0.01),
    Trigger("dynamic", sigma=0.1, floor=0.0, beta=5.0, theta=0.5, dwell=2 * TS),
])
def test_the_c_trigger_is_the_hand_written_rule(backend, trig):
    rng = np.random.default_rng(hash(trig.rule) % 2 ** 32 + int(trig.dwell / TS))
    y = rng.normal(size=2)
    c = EdgeTrigger(backend.mod.library(), "paper_agent3_trigger", backend.mod.real, 2, trig, y)
    hand = HandRule(trig, y)
    sends = 0
    for k in range(3000):
        y = y + rng.normal(scale=0.01, size=2)
        zbar = float(rng.normal(scale=0.1))
        t = k * TS
        got, want = c(t, TS, y, zbar), hand(t, TS, y, zbar)
        assert got == want, (k, got, want)
        assert list(c.y_sent) == hand.y_sent and c.state.t_sent == hand.t_sent and c.state.eta == hand.eta
        sends += got
    assert 0 < sends < 3000


def test_the_c_trigger_refuses_a_nonfinite_input(backend):
    c = EdgeTrigger(backend.mod.library(), "paper_agent1_trigger", backend.mod.real, 2,
                    Trigger("fixed", threshold=0.01), np.zeros(2))
    with pytest.raises(synth.errors.SimulationError, match="non-finite input"):
        c(0.0, TS, np.array([math.nan, 0.0]), 0.0)
    assert list(c.y_sent) == [0.0, 0.0]


# ---- the paper's case 2, triggered, on a short horizon


def test_the_triggered_paper_sends_fewer_packets_and_holds(tmp_path):
    """specs/paper_triggered.yaml (its relative trigger) on 0.1 s of case 2; docs/network.md
    gives the whole 20 s."""
    spec = ROOT / "specs" / "paper_triggered.yaml"
    assert as_design(load_spec(spec), None).simulation.network.edges[0].trigger.rule == "relative"
    r = simulate(spec, case="case2", sample_period=TS, horizon=0.1, out=tmp_path / "o", quiet=True,
                 figures=False)
    assert r.ok
    n = json.loads((tmp_path / "o" / "summary.json").read_text())["cases"]["case2"]["network"]
    assert n["held"] == {f"agent{i}": True for i in range(1, 5)}
    assert {e["edge"] for e in n["edges"]} == {"agent3->agent1", "agent3->agent2", "agent2->agent4"}
    for e in n["edges"]:
        assert e["periodic"] == sample_count(TS, 0.1) and 0 < e["sent"] < 0.3 * e["periodic"], e
        assert e["fraction"] == e["sent"] / e["periodic"]
        assert TS * 0.99 < e["min_interval"] <= e["mean_interval"]
    assert "packets sent of the periodic: agent3->agent1 " in format_result(r)


def test_a_triggered_edge_is_asked_at_its_periods_and_the_receiver_holds_what_was_sent():
    """Channel.offer with a stand-in trigger: asked only at the edge's periods (every 2nd
    sample), a packet carries the value sent (not the sender's current state)."""
    from synth.network.channel import Channel
    from synth.network.model import Delay, EdgeModel, Loss

    class Every3rd:
        trigger = Trigger("fixed", threshold=1.0)
        y_sent = np.array([7.0, 8.0])

        def __init__(self):
            self.asked = []

        def __call__(self, t, dt, y, zbar):
            self.asked.append(t)
            return len(self.asked) % 3 == 0

    edge = EdgeModel(0, 1, 2 * TS, Delay(), Loss(), False, Trigger("fixed", threshold=1.0))
    ch = Channel(edge, 2, np.random.default_rng(0), np.zeros(2))
    ch.trigger = stand_in = Every3rd()          # type: ignore[assignment]
    for k in range(12):
        ch.offer(k * TS, k, np.array([k, -k], dtype=float), k * TS, TS, 0.0)
        ch.deliver(k * TS)
    assert stand_in.asked == [k * TS for k in range(0, 12, 2)]
    assert ch.sent == 2 and ch.slots == 6 and ch.times == [4 * TS, 10 * TS]
    assert list(ch.read(11 * TS)) == [7.0, 8.0]
    stats = ch.trigger_stats()
    assert stats["fraction"] == 2 / 6 and stats["min_interval"] == 4 * TS
    assert stats["mean_interval"] == pytest.approx(5 * TS)


def test_the_leaders_reference_takes_no_trigger():
    from synth.errors import SpecError
    design = as_design(load_spec(DATA / "paper_input.yaml"), None)
    m = load_network({"trigger": {"rule": "fixed", "threshold": 1e-3}}, design)
    assert [e.trigger for e in m.edges if e.sender is None] == [None]       # the default skips it
    with pytest.raises(SpecError, match="leader's reference goes out at every period") as exc:
        load_network({"edges": {"leader->agent3": {"trigger": {"rule": "fixed", "threshold": 1e-3}}}}, design)
    assert exc.value.field == "network.edges.leader->agent3.trigger"
