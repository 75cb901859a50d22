"""Agent names that collide with the names synth gives its own parts (the plant process and its
DDS topics, the node files, the network's leader) are refused by the spec validator: one line
naming agents[i].name, exit 2, and a suggested name that is itself accepted."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from synth.cli import main
from synth.spec.model import load_spec

ROOT = Path(__file__).resolve().parents[1]
PAPER = (ROOT / "specs" / "paper.yaml").read_text()

# plant: its logs and process; plant_agent1: the plant's topic to agent 1; node_common and
# agent1_node: the DDS files P_node_common.c and agent 1's P_agent1_node.c; leader: leader->X edges.
CLASHING = ["plant", "Plant", "plant_agent1", "node_common", "agent1_node", "leader", "node", "msg", "inbox",
            "node_x"]


@pytest.mark.parametrize("name", CLASHING)
def test_an_agent_named_like_synths_own_parts_is_refused_in_one_line(tmp_path, capsys, name):
    spec = tmp_path / "spec.yaml"
    spec.write_text(re.sub(r"\bagent2\b", name, PAPER))
    out = tmp_path / "pkg"
    assert main(["--plant", str(spec), "--node", "dds", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "agents[1].name" in err[0] and name in err[0], err
    assert not out.exists()
    hint = re.search(r"e\.g\. (\w+)", err[0]).group(1)
    spec.write_text(re.sub(r"\bagent2\b", hint, PAPER))
    assert [a.name for a in load_spec(spec).agents][1] == hint


@pytest.mark.parametrize("name", ["planter", "nodes", "leaders", "agent_node1", "my_plant"])
def test_near_misses_are_accepted(tmp_path, name):
    spec = tmp_path / "spec.yaml"
    spec.write_text(re.sub(r"\bagent2\b", name, PAPER))
    assert load_spec(spec).agents[1].name == name
