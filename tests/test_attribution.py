"""A sampled failure names the funnel that was left, or says that it is not known: never a guess.

The generated step() reports a funnel left when any of its RK4 stages leaves one, with the
diagnostics of its first stage. A stub network step stands in for the C here, so the
failure's values are chosen exactly.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import synth
from synth.simulate.attribution import FILTER_SIGNAL, TRACK_SIGNAL, funnel_left
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.sampled import integrate_sampled
from synth.status import NONFINITE_OUTPUT, OK, PERFORMANCE_VIOLATED

PAPER = Path(__file__).resolve().parents[1] / "specs" / "paper.yaml"
TS = 0.01


@pytest.fixture(scope="module")
def loop():
    design = synth.load_spec(PAPER).at_order()
    law = synth.derive(design)
    return design, law, build_closed_loop(law, "case1")


class _Step:
    """step_network that holds every state and fails at the third sample with the given values."""

    def __init__(self, status, zf, zt):
        self.fail = (np.array(status), np.array(zf, dtype=float), np.array(zt, dtype=float))

    def step_network(self, t, dt, x, yhat, theta_hat, chi):
        N = len(chi)
        if t < 2 * TS - 1e-12:
            st, zf, zt = np.zeros(N, dtype=int), np.full(N, 0.1), np.full(N, 0.1)
        else:
            st, zf, zt = self.fail
        return st, np.zeros(N), yhat.copy(), theta_hat.copy(), chi.copy(), zf, zt


def _failure(loop, status, zf, zt):
    design, law, cl = loop
    names = tuple(a.name for a in design.agents)
    run = integrate_sampled(design, law, cl, _Step(status, zf, zt), names, 0.05, TS, np.linspace(0, 0.05, 6))
    assert run.failure is not None and run.failure.time == pytest.approx(2 * TS)
    return run.failure


def test_inside_both_funnels_at_t_is_not_known(loop):
    # agent2's step failed while its ratios at t were 0.436 and 0.186 (a later RK4 stage left one).
    f = _failure(loop, [OK, PERFORMANCE_VIOLATED, OK, OK], [0.1, 0.436, 0.1, 0.1], [0.1, 0.186, 0.1, 0.1])
    assert (f.kind, f.agent, f.signal) == ("funnel left", "agent2", None)
    assert "which funnel is not known" in f.message and "zeta_track" not in f.message
    assert "|zbar/rho| = 0.436" in f.message and "|eps/beta_2| = 0.186" in f.message


def test_the_ratio_past_one_is_named_for_its_own_agent(loop):
    # agent1 failed inside both funnels at t; agent2's filter is past its edge: that is the one named.
    f = _failure(loop, [PERFORMANCE_VIOLATED, PERFORMANCE_VIOLATED, OK, OK], [0.3, 1.25, 0.1, 0.1],
                 [0.5, 0.2, 0.1, 0.1])
    assert (f.agent, f.signal) == ("agent2", FILTER_SIGNAL)
    assert "agent agent2, |zeta_filter = zbar/rho| = 1.25" in f.message


def test_the_tracking_funnel_is_named_when_it_is_the_one_left(loop):
    f = _failure(loop, [OK, OK, PERFORMANCE_VIOLATED, OK], [0.1, 0.1, 0.7, 0.1], [0.1, 0.1, -1.5, 0.1])
    assert (f.agent, f.signal) == ("agent3", TRACK_SIGNAL) and "= 1.5 " in f.message


def test_an_overflow_is_not_a_funnel(loop):
    f = _failure(loop, [OK, NONFINITE_OUTPUT, OK, OK], [0.1, math.nan, 0.1, 0.1], [0.1, 0.2, 0.1, 0.1])
    assert f.kind == "backend" and f.agent == "agent2" and "non-finite output" in f.signal


def test_funnel_left_is_pure_and_ordered():
    names = ("a", "b", "c")
    assert funnel_left(names, [0.2, 1.0, 3.0], [0.1, 0.1, 0.1]) == ("b", FILTER_SIGNAL, 1.0)
    assert funnel_left(names, [0.2, 0.9, 3.0], [0.1, -2.0, 0.1], failed=[1, 2]) == ("b", TRACK_SIGNAL, 2.0)
    # the filter first (the control reads it), infinity counts, NaN does not
    assert funnel_left(names, [math.inf, 0, 0], [5.0, 0, 0]) == ("a", FILTER_SIGNAL, math.inf)
    assert funnel_left(names, [math.nan, 0.5, 0], [0.3, 0.2, 0], failed=[0, 1]) == ("a", None, None)
    with pytest.raises(ValueError):
        funnel_left(names, [0, 0, 0], [0, 0, 0], failed=[])
