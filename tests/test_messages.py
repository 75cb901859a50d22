"""Messages that name the right thing: the YAML line to change, the option the command has,
the graph that was written, an agent by name or number, and plurals that agree.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from synth.errors import SpecError
from synth.spec.model import load_spec
from synth.spec.starter import starter_spec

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
