"""What `synth simulate` says and keeps: a verdict per case, and the other cases' results.

A stop at the solver's step cap with every ratio below 1 decides nothing: it is "undecided
(step limit)", not a broken bound. A run of one case into a folder that holds another case's
results keeps them.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import synth
from synth.simulate import simulate
from synth.simulate.records import (
    VERDICT_BROKEN,
    VERDICT_OK,
    VERDICT_STEP_LIMIT,
    AgentSummary,
    CaseResult,
    Failure,
    SolverStats,
)
from synth.simulate.results import format_result

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.fixture(scope="module")
def design():
    return synth.load_spec(PAPER).at_order()


@pytest.fixture(scope="module")
def law(design):
    return synth.derive(design)


def _case(failure, ratio):
    a = AgentSummary("a1", ratio, 0.1, 0.1, 0.1, 1.0, 0.1, 0.01)
    return CaseResult("c", "c", SolverStats("Radau", 0, 0, 0, 30, 0.0), failure, None, (a,))  # type: ignore[arg-type]


def test_the_verdicts():
    limit = Failure("step limit", "a1", 1.0, "zeta_track = eps/beta_2", "stopped after 30 solver steps")
    assert _case(None, 0.5).verdict == VERDICT_OK
    assert _case(limit, 0.5).verdict == VERDICT_STEP_LIMIT == "undecided (step limit)"
    assert _case(limit, 1.2).verdict == VERDICT_BROKEN            # broken before the cap was reached
    assert _case(None, 1.2).verdict == VERDICT_BROKEN
    assert _case(Failure("funnel left", "a1", 1.0, None, "left"), 0.5).verdict == VERDICT_BROKEN


def test_a_step_limit_stop_is_undecided_not_broken(tmp_path, design, law):
    out = tmp_path / "res"
    r = simulate(design, case="case1", law=law, quiet=True, backend="casadi", max_steps=30, out=out, figures=False)
    assert r.cases[0].failure.kind == "step limit" and r.exit_status == 1
    text = format_result(r)
    assert "case1 (casadi): undecided (step limit);" in text and "BROKEN" not in text
    assert "stopped after 30 solver steps" in text
    c = json.loads((out / "summary.json").read_text())["cases"]["case1"]
    assert c["verdict"] == "undecided (step limit)" and c["ok"] is False
    ratios = [v for a in c["agents"].values() for k, v in a.items() if k.endswith(("rho", "beta1", "beta2", "beta"))]
    assert len(ratios) == 16 and max(ratios) < 1
