"""The network model's refusals found by the attack run: one line, exit 2, naming the field.

* the lag table of the compiled loop is refused before it is allocated when it would be huge
  (a 23-agent complete graph at Ts = 1e-5 s asked for 3.8 GiB, or an hour of drawing);
* an agent sample period of 1e-12 s under --network (a ValueError traceback);
* an agent whose own period or offset reaches past the run's end ("ok" for an agent that never
  sampled, or sampled once);
* a Gilbert-Elliott chain that loses every packet (while `loss: 1` was refused);
* one edge given twice under two spellings (the last won silently)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from synth.cli import main
from synth.errors import SpecError
from synth.law.backstepping import derive
from synth.network.model import load_network
from synth.simulate.lags import MAX_LAG_CELLS, lag_table
from synth.spec.model import as_design, load_spec

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
TS = 4e-5


def _net(tmp_path: Path, text: str) -> Path:
    f = tmp_path / "net.yaml"
    f.write_text("network:\n" + text)
    return f


def _simulate(tmp_path: Path, net: Path, capsys, horizon: str = "0.01") -> str:
    code = main(["simulate", "--plant", str(PAPER), "--case", "case2", "--network", str(net), "--sample-period",
                 str(TS), "--horizon", horizon, "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1, err
    assert not (tmp_path / "o").exists()
    return err[0]


def test_a_huge_lag_table_is_refused_before_it_is_allocated(tmp_path):
    design = as_design(load_spec(PAPER), None)
    law = derive(design)
    names = tuple(a.name for a in design.agents)
    model = load_network(_net(tmp_path, "  delay: 1.0e-4\n  loss: 0.1\n"), design)
    inn = [tuple(a.neighbors) for a in law.agents]
    K = 10 ** 12                # 12 TB of int32: a MemoryError when it was allocated first
    with pytest.raises(SpecError) as info:
        lag_table(model, TS, K, inn, [False] * len(names), names)
    msg = str(info.value)
    assert "--horizon" in msg and "GiB" not in msg and "MiB" in msg and f"{MAX_LAG_CELLS:.3g}" in msg, msg
    lags, _ = lag_table(model, TS, 50, inn, [False] * len(names), names)      # a small one still works
    assert lags.shape == (3, 50) and lags.dtype == np.int32


def test_an_agent_period_of_1e_12_under_network_is_one_line(tmp_path, capsys):
    err = _simulate(tmp_path, _net(tmp_path, "  delay: 1.0e-4\n  agents:\n    agent1: {sample_period: 1.0e-12}\n"),
                    capsys)
    assert "network.agents.agent1.sample_period" in err and "cap" in err, err


@pytest.mark.parametrize("clock,field", [("{sample_period: 0.5, offset: 0.2}", "offset"),
                                         ("{sample_period: 0.5}", "sample_period")])
def test_an_agent_that_would_not_sample_within_the_run_is_refused(tmp_path, capsys, clock, field):
    err = _simulate(tmp_path, _net(tmp_path, f"  delay: 1.0e-4\n  agents:\n    agent2: {clock}\n"), capsys)
    assert f"network.agents.agent2.{field}" in err and "agent2" in err, err


@pytest.mark.parametrize("loss", ["{model: gilbert-elliott, loss_good: 1, loss_bad: 1, p_gb: 0.1, p_bg: 0.5}",
                                  "{model: gilbert-elliott, loss_good: 1, p_gb: 0}"])
def test_a_gilbert_elliott_chain_that_loses_every_packet_is_refused_as_loss_1_is(tmp_path, capsys, loss):
    err = _simulate(tmp_path, _net(tmp_path, f"  loss: {loss}\n"), capsys)
    assert "network.loss.loss_good" in err and "never deliver" in err, err


def test_a_chain_that_delivers_sometimes_is_accepted(tmp_path):
    design = as_design(load_spec(PAPER), None)
    load_network(_net(tmp_path, "  loss: {model: gilbert-elliott, loss_good: 1, loss_bad: 0.5, p_gb: 0.1}\n"),
                 design)


def test_an_edge_given_twice_is_refused_naming_it(tmp_path, capsys):
    err = _simulate(tmp_path, _net(tmp_path, "  edges:\n    agent3->agent1: {delay: 1.0e-4}\n"
                                             "    agent3 -> agent1: {delay: 0}\n"), capsys)
    assert "agent3 -> agent1" in err and "twice" in err and "agent3->agent1" in err, err
