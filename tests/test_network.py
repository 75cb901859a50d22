"""The network between the agents of a sampled run: delay, loss, send periods and clocks.

An ideal network is the synchronous run itself; a delayed one differs and says per edge what
it delivered; every draw comes from the seed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from synth import cli
from synth.network.channel import Channel, generators
from synth.network.model import Delay, EdgeModel, Loss, NetworkModel, load_network
from synth.simulate import simulate
from synth.simulate.options import sample_count
from synth.spec.model import as_design, load_spec

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
TS = 3.978e-5


def _spec_with(tmp_path: Path, network: str) -> Path:
    text = PAPER.read_text()
    marker = "  cases:\n"
    text = text.replace(marker, network + marker, 1)
    p = tmp_path / "paper.yaml"
    p.write_text(text)
    return p


def _summary(out: Path) -> dict:
    d = json.loads((out / "summary.json").read_text())
    for c in d["cases"].values():
        c["solver"].pop("wall_time")
    return d


def test_an_ideal_network_is_the_synchronous_run(tmp_path):
    spec = _spec_with(tmp_path, "  network: {delay: 0, loss: 0, period: 3.978e-5, seed: 5}\n")
    a = simulate(PAPER, case="case2", sample_period=TS, horizon=0.05, out=tmp_path / "plain", quiet=True,
                 figures=False)
    b = simulate(spec, case="case2", sample_period=TS, horizon=0.05, out=tmp_path / "ideal", quiet=True,
                 figures=False)
    net = tmp_path / "ideal.yaml"
    net.write_text("network: {delay: 0, loss: 0, period: 3.978e-5, seed: 5}\n")
    c = simulate(PAPER, case="case2", sample_period=TS, horizon=0.05, out=tmp_path / "file", quiet=True,
                 figures=False, network=net)
    assert a.ok and b.ok and c.ok
    sa, sb, sc = _summary(tmp_path / "plain"), _summary(tmp_path / "ideal"), _summary(tmp_path / "file")
    assert sa == sc                               # the same spec, an ideal --network: the same summary
    sa.pop("spec_digest", None)                   # the spec with a network: section is another file
    sb.pop("spec_digest", None)
    assert sa == sb
    assert "network" not in sb["cases"]["case2"] and "network" not in sc["cases"]["case2"]


def test_a_delay_changes_the_run_and_is_reported_per_edge(tmp_path):
    spec = _spec_with(tmp_path, "  network: {delay: 2.0e-4, seed: 3}\n")
    plain = simulate(PAPER, case="case2", sample_period=TS, horizon=0.05, quiet=True, figures=False)
    r = simulate(spec, case="case2", sample_period=TS, horizon=0.05, out=tmp_path / "out", quiet=True,
                 figures=False)
    delayed = r.cases[0].summary
    assert [a.zbar_over_rho for a in delayed] != [a.zbar_over_rho for a in plain.cases[0].summary]
    net = _summary(tmp_path / "out")["cases"]["case2"]["network"]
    assert net["seed"] == 3
    edges = {e["edge"]: e for e in net["edges"]}
    assert set(edges) == {"agent3->agent1", "agent3->agent2", "agent2->agent4"}   # the paper's graph
    samples = sample_count(TS, 0.05)
    for e in edges.values():
        assert e["sent"] == samples and e["lost"] == 0 and e["stale"] == 0
        assert e["late"] > 0.9 * samples               # 2e-4 s is about five samples
        assert 2.0e-4 <= e["max_age"] <= 2.0e-4 + 2 * TS


def _edge(loss: Loss, delay: Delay | None = None, reorder: bool = False) -> EdgeModel:
    return EdgeModel(sender=0, receiver=1, period=None, delay=delay or Delay(), loss=loss, reorder=reorder)


def _pattern(seed: int, loss: Loss, packets: int = 400) -> list[bool]:
    e = _edge(loss)
    ch = Channel(e, 1, generators(NetworkModel(seed=seed, edges=(e,), clocks=()))[0], np.zeros(2))
    for k in range(packets):
        ch.send(k * 1e-3, k, np.array([k, 0.0]))
    return ch.pattern


def test_one_seed_gives_one_loss_pattern_and_two_seeds_two():
    loss = Loss(p=0.3)
    assert _pattern(1, loss) == _pattern(1, loss)
    assert _pattern(1, loss) != _pattern(2, loss)
    lost = sum(_pattern(1, loss)) / 400
    assert 0.2 < lost < 0.4


def test_gilbert_elliott_losses_come_in_bursts():
    ge = Loss(gilbert_elliott=True, p_gb=0.02, p_bg=0.25, loss_good=0.0, loss_bad=1.0)
    pat = _pattern(4, ge, packets=20000)
    runs, cur = [], 0
    for lost in pat:
        if lost:
            cur += 1
        elif cur:
            runs.append(cur)
            cur = 0
    assert 2.5 < np.mean(runs) < 6.0            # 1 / p_bg = 4 packets per burst
    iid = _pattern(4, Loss(p=sum(pat) / len(pat)), packets=20000)
    iid_runs = np.diff(np.flatnonzero(np.diff(np.r_[0, iid, 0])))[::2]
    assert np.mean(iid_runs) < 1.5              # independent losses of the same rate: short runs


def test_a_stale_packet_never_overwrites_a_newer_one():
    e = _edge(Loss(), Delay(0.0, 5e-3, "uniform"), reorder=True)
    ch = Channel(e, 1, generators(NetworkModel(seed=9, edges=(e,), clocks=()))[0], np.zeros(1))
    held = []
    for k in range(500):
        ch.send(k * 1e-3, k, np.array([float(k)]))
        ch.deliver(k * 1e-3)
        held.append(ch.read(k * 1e-3)[0])
    assert ch.stale > 0                          # packets did overtake each other
    assert all(b >= a for a, b in zip(held, held[1:]))


def test_in_order_delivery_keeps_the_send_order():
    e = _edge(Loss(), Delay(0.0, 5e-3, "uniform"), reorder=False)
    ch = Channel(e, 1, generators(NetworkModel(seed=9, edges=(e,), clocks=()))[0], np.zeros(1))
    for k in range(500):
        ch.send(k * 1e-3, k, np.array([float(k)]))
        ch.deliver(k * 1e-3)
    assert ch.stale == 0


def test_asynchronous_clocks_step_each_agent_at_its_own_period(tmp_path):
    spec = _spec_with(tmp_path, "  network:\n    agents:\n      agent4: {sample_period: 7.956e-5, offset: 1.0e-5}\n")
    r = simulate(spec, case="case2", sample_period=TS, horizon=0.02, quiet=True, figures=False)
    K = sample_count(TS, 0.02)
    slow = len([k for k in range(K) if 1.0e-5 + k * 7.956e-5 < K * TS - 1e-12])   # the run ends at K Ts
    assert r.cases[0].stats.nfev == 3 * K + slow
    assert r.ok


@pytest.mark.parametrize("network, field", [
    ("{delay: -1}", "simulation.network.delay"),
    ("{loss: 1}", "simulation.network.loss"),
    ("{colour: red}", "simulation.network.colour"),
    ("{edges: {agent1->agent3: {delay: 1e-3}}}", "simulation.network.edges.agent1->agent3"),
    ("{edges: {agent9->agent3: {delay: 1e-3}}}", "simulation.network.edges.agent9->agent3"),
    ("{edges: {leader->agent3: {delay: 1e-3}}}", "simulation.network.edges.leader->agent3"),
    ("{loss: {model: gilbert-elliott, p: 0.1}}", "simulation.network.loss.p"),
    ("{delay: {fixed: 1e-4, distribution: cauchy}}", "simulation.network.delay.distribution"),
    ("{period: 5.0e-5}", "simulation.network.period"),
    ("{agents: {agent2: {offset: 1.0}}}", "simulation.network.agents.agent2.offset"),
])
def test_a_bad_network_is_one_line_naming_its_field(tmp_path, capsys, network, field):
    spec = _spec_with(tmp_path, f"  network: {network}\n")
    code = cli.main(["simulate", "--plant", str(spec), "--case", "case2", "--sample-period", str(TS), "--horizon",
                     "0.01", "--quiet", "--out", str(tmp_path / "o")])
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], lines
    assert not (tmp_path / "o").exists()


def test_network_file_replaces_the_spec_and_needs_a_sample_period(tmp_path, capsys):
    f = tmp_path / "net.yaml"
    f.write_text("network:\n  delay: 1.0e-4\n  seed: 11\n")
    design = as_design(load_spec(PAPER), None)
    model = load_network(f, design)
    assert model.seed == 11 and all(e.delay.fixed == 1e-4 for e in model.edges)
    assert cli.main(["simulate", "--plant", str(PAPER), "--case", "case2", "--network", str(f), "--quiet"]) == 2
    assert "--sample-period" in capsys.readouterr().err
    r = simulate(PAPER, case="case2", sample_period=TS, horizon=0.01, network=f, out=tmp_path / "o", quiet=True,
                 figures=False)
    assert r.ok
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["cases"]["case2"]["network"]["seed"] == 11


def test_the_schema_knows_the_network(tmp_path):
    import jsonschema
    import yaml

    from synth.spec.schema import spec_schema
    spec = _spec_with(tmp_path, "  network: {delay: {fixed: 1.0e-4, random: 1.0e-4}, loss: 0.1, seed: 2,\n"
                                "            edges: {agent3->agent1: {reorder: true}}}\n")
    as_json = lambda p: json.loads(json.dumps(yaml.safe_load(p.read_text())))    # phi's keys 1, 2 -> "1", "2"
    jsonschema.validate(as_json(spec), spec_schema())
    bad = as_json(_spec_with(tmp_path, "  network: {colour: red}\n"))
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, spec_schema())


def test_the_compiled_loop_and_the_event_loop_agree_on_one_clock(tmp_path):
    spec = _spec_with(tmp_path, "  network: {delay: {fixed: 1.0e-4, random: 2.0e-4}, loss: 0.2, reorder: true,\n"
                                "            period: 7.956e-5, seed: 12}\n")
    fast = simulate(spec, case="case2", sample_period=TS, horizon=0.03, quiet=True, figures=False)
    ref = simulate(spec, case="case2", sample_period=TS, horizon=0.03, quiet=True, figures=False,
                   sampled_loop="python")
    assert "compiled" in fast.cases[0].stats.method and "networked" in ref.cases[0].stats.method
    assert fast.cases[0].network == ref.cases[0].network
    assert fast.cases[0].network["edges"][0]["lost"] > 0
    for a, b in zip(fast.cases[0].summary, ref.cases[0].summary):
        for key in ("zbar_over_rho", "eps_over_beta2", "peak_u", "peak_chi", "final_e"):
            assert getattr(a, key) == pytest.approx(getattr(b, key), rel=1e-12, abs=1e-15), key


def test_the_leaders_reference_travels_through_a_leader_edge(tmp_path):
    """Under `leader: input` the pinned agent's reference is a packet like any other: delayed, it
    changes the run, and the compiled loop and the event loop deliver it alike."""
    spec = ROOT / "tests" / "data" / "paper_input.yaml"
    net = {"edges": {"leader->agent3": {"delay": 2.0e-3}}, "seed": 4}
    plain = simulate(spec, case="case2", sample_period=TS, horizon=0.03, quiet=True, figures=False)
    fast = simulate(spec, case="case2", sample_period=TS, horizon=0.03, quiet=True, figures=False, network=net)
    ref = simulate(spec, case="case2", sample_period=TS, horizon=0.03, quiet=True, figures=False, network=net,
                   sampled_loop="python")
    edges = {e["edge"]: e for e in fast.cases[0].network["edges"]}
    assert edges["leader->agent3"]["max_age"] >= 2.0e-3
    assert edges["agent3->agent1"]["max_age"] == 0.0          # the other edges stay ideal
    assert fast.cases[0].network == ref.cases[0].network
    a3 = lambda r: next(a for a in r.cases[0].summary if a.agent == "agent3")
    assert a3(fast).zbar_over_rho != a3(plain).zbar_over_rho
    for key in ("zbar_over_rho", "eps_over_beta2", "peak_u", "final_e"):
        assert getattr(a3(fast), key) == pytest.approx(getattr(a3(ref), key), rel=1e-12, abs=1e-15), key

