"""Messages that name the right thing: the YAML line to change, the option the command has,
the graph that was written, an agent by name or number, and plurals that agree.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from synth.analysis import format_bounds, guaranteed_bounds
from synth.cli import main
from synth.errors import SpecError
from synth.pil.session import PilOptions
from synth.spec.checks import choose_agent
from synth.spec.model import load_spec
from synth.spec.starter import STARTER_MAX_ORDER, starter_spec
from synth.words import plural

PAPER = Path(__file__).resolve().parents[1] / "specs" / "paper.yaml"

# A spec as `synth init` writes it, so the lines below are the ones a user edits.
BASE = starter_spec("arms", agents=2).splitlines()


def _line(prefix: str) -> int:
    """The 0-based index of the first line of BASE that starts with ``prefix``."""
    return next(k for k, src in enumerate(BASE) if src.startswith(prefix))


def _edit(tmp_path: Path, k: int, new: str) -> Path:
    lines = list(BASE)
    lines[k] = new
    p = tmp_path / "arms.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


def _error(p: Path) -> SpecError:
    with pytest.raises(SpecError) as info:
        load_spec(p).at_order(None)
    return info.value


GAMMA = _line("    gamma:")
HORIZON = _line("  horizon:")
AGENT1_SIM = _line("    agent1: {theta")
AGENT2_SIM = _line("    agent2: {theta")


@pytest.mark.parametrize("k, new, needle", [
    # the first key of a block out of step: PyYAML marks the line after it
    (AGENT1_SIM, BASE[AGENT1_SIM][1:], r"line \d+ is indented 3 spaces where line \d+ is indented 4"),
    (HORIZON, " " + BASE[HORIZON], r"is indented 3 spaces where"),
    (HORIZON, BASE[HORIZON][1:], r"is indented 1 space where"),
    # a later key out of step: PyYAML's own line
    (AGENT2_SIM, " " + BASE[AGENT2_SIM], r"is indented 5 spaces where"),
    (GAMMA, BASE[GAMMA][1:], r"is indented 3 spaces where"),
    # a key without its colon: PyYAML marks the next line
    (GAMMA, BASE[GAMMA].replace("gamma:", "gamma"), r"a key without its ':'"),
    (_line("simulation:"), "simulation", r"a key without its ':'"),
])
def test_a_yaml_error_cites_the_line_to_change(tmp_path, k, new, needle):
    err = _error(_edit(tmp_path, k, new))
    assert err.line == k + 1, str(err)
    assert f"line {k + 1} reads" in err.reason
    assert re.search(needle, err.reason), err.reason


def test_a_required_key_indented_too_far_is_pointed_at(tmp_path):
    lines = list(BASE)
    start = _line("  cases:")
    lines[start:] = ["  " + src for src in lines[start:]]          # cases: under simulation.agents
    p = tmp_path / "arms.yaml"
    p.write_text("\n".join(lines) + "\n")
    err = _error(p)
    assert err.field == "simulation.cases" and err.line == start + 1
    assert "inside 'simulation.agents': is it indented too far?" in err.reason
    assert "other keys of 'simulation'" in err.reason


def test_a_required_key_that_belongs_to_other_sections_too_is_just_missing(tmp_path):
    # 'leader' is also a key of graph: that one is not misplaced
    p = _edit(tmp_path, _line("leader:"), "")
    err = _error(p)
    assert err.field == "leader" and err.reason == "is missing; this key is required"


# ----------------------------------------------------------------------------- synth init

def test_init_help_quotes_the_starters_orders(capsys):
    with pytest.raises(SystemExit):
        main(["init", "--help"])
    assert f"1 .. {STARTER_MAX_ORDER}" in capsys.readouterr().out.replace("\n", " ")
    assert STARTER_MAX_ORDER == 6


def test_init_says_which_graph_it_wrote(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(["init", "two", "--agents", "2", "--topology", "ring"]) == 0
    out = capsys.readouterr().out
    text = (tmp_path / "two.yaml").read_text()
    assert "ring graph" not in out + text
    assert "(2 agents, order 2, chain: a ring needs at least 3 agents)" in out
    assert "chain: a ring needs at least 3 agents" in text.splitlines()[0]
    assert "description: Starter network of 2 agents of order 2 on a chain graph." in text
    assert text.count("- {from:") == 1 and "{from: agent1, to: agent2, weight: 1}" in text
    assert main(["init", "one", "--agents", "1"]) == 0
    out = capsys.readouterr().out
    text = (tmp_path / "one.yaml").read_text()
    assert "1 agents" not in out + text and "(1 agent, order 2, no graph)" in out
    assert "description: Starter network of 1 agent of order 2." in text
    assert main(["init", "three", "--topology", "ring"]) == 0
    assert "(3 agents, order 2, ring)" in capsys.readouterr().out
    assert "on a ring graph" in (tmp_path / "three.yaml").read_text()


# ----------------------------------------------------------------------------- plurals

def test_counts_agree_with_their_nouns(tmp_path):
    assert [plural(k, "entry") for k in (0, 1, 2)] == ["0 entries", "1 entry", "2 entries"]
    assert plural(1, "simulation") == "1 simulation" and plural(3, "agent") == "3 agents"
    p = tmp_path / "one.yaml"
    p.write_text(starter_spec("one", agents=1).replace("yhat0: [0.1, 1]}", "yhat0: [0.1]}"))
    with pytest.raises(SpecError, match=r"has 1 entry; it needs 2"):
        load_spec(p).at_order(None)
    b = guaranteed_bounds(load_spec(_one(tmp_path)).at_order(None))
    assert "N = 1 agent, order n = 2" in format_bounds(b)


def _one(tmp_path: Path) -> Path:
    p = tmp_path / "solo.yaml"
    p.write_text(starter_spec("solo", agents=1))
    return p


def test_one_edited_file_is_it_not_them(tmp_path):
    from synth import emit
    from synth.errors import OutputError
    out = tmp_path / "pkg"
    emit.generate(_one(tmp_path), out=out, compile_check=False)
    (out / "solo.h").write_text("// mine\n")
    with pytest.raises(OutputError, match=r"solo\.h changed since synth wrote it \(its sha256 no longer matches"):
        emit.generate(_one(tmp_path), out=out, compile_check=False)


# ----------------------------------------------------------------------------- an agent by name or number

def test_an_agent_is_chosen_by_name_or_number():
    names = ("arm1", "arm2", "arm3")
    assert [choose_agent(names, c, "--agent") for c in ("arm2", "2", 2, " 3 ", "arm1")] == [2, 2, 2, 3, 1]
    for bad in ("arm9", "0", "4", 0, True, "", "-1"):
        with pytest.raises(SpecError, match=r"give an agent's name \(arm1, arm2, arm3\) or its number 1\.\.3"):
            choose_agent(names, bad, "--agent")


def test_eval_takes_an_agents_name(tmp_path, capsys):
    point = {"t": 0.3, "x": [0.9, 0.2], "yhat": [0.5, 0.4], "neighbors": {"3": [0.4, 0.3]},
             "theta_hat": [0.1], "chi": 0.2}
    p = tmp_path / "point.json"
    p.write_text(json.dumps(point))
    assert main(["eval", "--plant", str(PAPER), "--agent", "agent1", "--at", str(p)]) == 0
    by_name = capsys.readouterr().out
    assert main(["eval", "--plant", str(PAPER), "--agent", "1", "--at", str(p)]) == 0
    assert capsys.readouterr().out == by_name and json.loads(by_name)["status"] == "ok"
    assert main(["eval", "--plant", str(PAPER), "--agent", "arm2", "--at", str(p)]) == 2
    err = capsys.readouterr().err
    assert "invalid int value" not in err and "'--agent'" in err and "agent1, agent2, agent3, agent4" in err


def test_pil_agents_take_numbers_too():
    design = load_spec(PAPER).at_order()
    mask = lambda agents: PilOptions(sample_period=1e-3, agents=agents).agent_mask(design).tolist()
    assert mask("agent1,3") == mask("1,agent3") == [True, False, True, False]
    assert mask("all") == [True] * 4
    with pytest.raises(SpecError, match="--agents"):
        mask("5")
    with pytest.raises(SpecError, match="--agents"):
        mask(" , ")
