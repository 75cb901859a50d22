"""Outputs that do not mislead: huge numbers readable in the console tables, failure labels that
name the funnel that was left, campaign errors counted apart from failures, warnings on set-ups
that cannot mean what they say."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from synth.numfmt import cell, engineering
from synth.simulate.records import AgentSummary, SolverStats

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.mark.parametrize("v, want", [(1e4, "10e+03"), (12345.6, "12.3e+03"), (999999.9, "1e+06"),
                                     (1.234e15, "1.23e+15"), (-3.2e30, "-3.2e+30"), (2.5e-5, "25e-06")])
def test_engineering_notation_has_an_exponent_that_is_a_multiple_of_three(v, want):
    assert engineering(v) == want


def test_the_simulate_table_keeps_its_columns_for_huge_numbers():
    from synth.simulate.results import format_result
    a = AgentSummary("agent1", 3.7e30, 0.5, 0.61, 2.5e12, 1.234e15, 8.0e7, 1e20, 4.4e9, 1.0)
    b = AgentSummary("agent2", 0.25, 0.5, 0.61, 0.3, 3.5, 0.2, 0.01, 4.0, 1.0)
    case = SimpleNamespace(case="case1", backend="c", verdict="bound broken", failure=None, summary=(a, b),
                           stats=SolverStats("Radau", 1, 1, 1, 1, 0.1))
    text = format_result(SimpleNamespace(cases=(case,), out=None))
    rows = text.splitlines()
    head, r1, r2 = rows[1], rows[2], rows[3]
    assert "3.7e+30" in r1 and "1.23e+15" in r1 and "80e+06" in r1 and "100e+18" in r1, r1
    assert "e+" not in r2
    # every cell of the huge row ends where the ordinary row's cell ends
    assert len(r1.rstrip()) == len(r2.rstrip()) and len(head) >= len(r2.rstrip()), (head, r1, r2)


def test_the_compare_table_writes_huge_numbers_in_engineering_notation():
    from synth.compare.write import table
    doc = {"rows": [{"law": "paper", "case": "case1", "held": False, "peak_u": 3.2e30, "rms_u": 1.5e12,
                     "worst_eps_ratio": 2.0e9, "ise": 12.5}]}
    row = table(doc)[2]
    assert "3.2e+30" in row and "1.5e+12" in row and "2e+09" in row and "12.5" in row, row


def test_an_ordinary_cell_is_unchanged():
    assert cell(0.61, "10.4f") == f"{0.61:10.4f}" and cell(float("inf"), "10.4g") == f"{float('inf'):10.4g}"
