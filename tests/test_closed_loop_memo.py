"""build_closed_loop keeps the loops it built in this process (synth compare builds each law's loop
three times): the same law object and case name give the same CasADi Functions, each caller its own
x0; another law object, or a Case object, is built anew."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synth.law.backstepping import derive
from synth.simulate.closed_loop import build_closed_loop
from synth.spec.model import as_design

SPEC = Path(__file__).resolve().parent.parent / "specs" / "compare" / "ppc-known-gain.yaml"


def test_the_same_law_and_case_reuse_the_loop_with_a_private_x0():
    design = as_design(SPEC)
    law = derive(design)
    a = build_closed_loop(law, "case1")
    b = build_closed_loop(law, "case1")
    assert b.rhs is a.rhs and b.jac is a.jac and b.signals is a.signals
    assert b.x0 is not a.x0 and np.array_equal(a.x0, b.x0)
    start = a.x0.copy()
    a.x0[:] = 123.0                                  # an integrator that writes into its start vector
    assert np.array_equal(build_closed_loop(law, "case1").x0, start)
    other = build_closed_loop(derive(design), "case1")
    assert other.rhs is not a.rhs and np.array_equal(other.x0, start)
    case = design.simulation.cases[0]
    assert build_closed_loop(law, case).rhs is not a.rhs
