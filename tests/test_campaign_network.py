"""Campaigns over the network: draws and sweeps of network.delay, network.loss and network.period."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from synth.campaign import load_config, run_campaign, write_report
from synth.campaign.draws import sample_network
from synth.campaign.run import plan
from synth.errors import SpecError
from synth.spec.model import load_spec

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


def _config(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


BASE = "samples: 2\nseed: 3\nhorizon: 0.02\nbackend: c\ncases: [case2]\n"


def test_network_draws_and_sweeps_reach_every_sample(tmp_path):
    cfg = load_config(_config(tmp_path, BASE + "draws:\n  sample_period: 3.978e-5\n"
                              "  network: {loss: {low: 0.05, high: 0.2}}\n"
                              "sweep:\n  mode: grid\n  parameters:\n    network.delay: [0, 1.0e-3]\n"))
    pl = plan(PAPER, cfg)
    draws = list(pl.draws)
    assert [d.network["delay"] for d in draws] == [0.0, 0.0, 1e-3, 1e-3]
    assert all(0.05 <= d.network["loss"] <= 0.2 for d in draws)
    assert len({d.network["seed"] for d in draws}) == 4            # every sample its own packets
    model = sample_network(load_spec(PAPER).at_order(None), draws[2])
    assert all(e.delay.fixed == 1e-3 and 0.05 <= e.loss.p <= 0.2 for e in model.edges)
    assert model.seed == draws[2].network["seed"]


def test_a_study_without_a_network_draws_as_before(tmp_path):
    cfg = load_config(_config(tmp_path, BASE + "draws:\n  sample_period: 3.978e-5\n"
                              "  theta: {dist: uniform, spread: 0.2}\n"))
    d = list(plan(PAPER, cfg).draws)[0]
    assert d.network is None and "network" not in d.as_dict()


@pytest.mark.parametrize("text, field", [
    (BASE + "draws:\n  network: {delay: 1.0e-3}\n", "draws.network"),
    (BASE + "draws:\n  sample_period: 1.0e-4\n  network: {loss: 1}\n", "draws.network.loss"),
    (BASE + "draws:\n  sample_period: 1.0e-4\n  network: {delay: -1}\n", "draws.network.delay"),
    (BASE + "draws:\n  sample_period: 1.0e-4\n  network: {jitter: 1}\n", "draws.network.jitter"),
    (BASE + "draws:\n  sample_period: 1.0e-4\nsweep:\n  parameters:\n    network.loss: [0.1, 1.5]\n",
     "sweep.parameters.network.loss"),
])
def test_bad_network_draws_are_refused_naming_the_field(tmp_path, text, field):
    with pytest.raises(SpecError) as exc:
        load_config(_config(tmp_path, text))
    assert exc.value.field == field


@pytest.mark.slow
def test_a_network_campaign_runs_and_replays(tmp_path):
    cfg = load_config(_config(tmp_path, "samples: 1\nseed: 3\nhorizon: 0.02\nbackend: c\ncases: [case2]\n"
                              "draws:\n  sample_period: 3.978e-5\n"
                              "sweep:\n  mode: grid\n  parameters:\n    network.delay: [0, 2.0e-4]\n"
                              "    network.loss: [0.0, 0.3]\n"))
    run = run_campaign(PAPER, cfg, tmp_path / "out", workers=1, quiet=True)
    summary = write_report(run.out)
    assert summary["samples"] == 4
    params = [d["parameters"] for d in summary["per_design"]]
    assert {(p["network.delay"], p["network.loss"]) for p in params} == {(0.0, 0.0), (0.0, 0.3), (2e-4, 0.0),
                                                                          (2e-4, 0.3)}
    replays = sorted((tmp_path / "out" / "replay").glob("*.yaml"))
    assert replays
    net = yaml.safe_load(replays[0].read_text())["simulation"]["network"]
    assert set(net) >= {"delay", "loss", "seed"}
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["samples"] == 4
