"""The chattering measure of summary.json and the console: u's total variation per second and
its sign changes per second over the last quarter of the record."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import synth
from synth.simulate import simulate
from synth.simulate.records import AgentSummary
from synth.simulate.results import chatter_warning, format_result
from synth.simulate.signals import CHATTER_SIGN_CHANGES, chattering, with_chattering

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


def test_square_wave_counted_by_hand():
    # u = +1 on [0, 0.5), -1 on [0.5, 1), ... over 8 s: a jump of 2 every 0.5 s.
    t = np.arange(0, 8.0001, 0.01)
    u = np.where(np.floor(t / 0.5) % 2 == 0, 1.0, -1.0)
    tv, sc = chattering(t, u)
    assert tv == pytest.approx(16 * 2 / 8.0)          # 16 jumps of 2 in 8 s
    # last quarter: t in [6, 8]: jumps at 6.5, 7, 7.5, 8 -> 4 changes in 2 s
    assert sc == pytest.approx(4 / 2.0)


def test_smooth_signal_is_not_chattering():
    t = np.linspace(0, 20, 4001)
    u = 3 * np.cos(t)
    tv, sc = chattering(t, u)
    # TV of 3 cos over [0, 20] is 3 * (total |sin| integral) ~ 3 * 12.73
    assert tv == pytest.approx(3 * np.sum(np.abs(np.diff(np.cos(t)))) / 20)
    assert sc < 1 < CHATTER_SIGN_CHANGES


def test_non_finite_rows_left_out_and_short_records():
    t = np.array([0.0, 1.0, 2.0, 3.0, 4.0])
    u = np.array([1.0, np.nan, -1.0, np.inf, 1.0])
    tv, sc = chattering(t, u)
    assert tv == pytest.approx(4 / 4.0)
    assert sc == 0                                     # t >= 3 keeps one finite row (t = 4): no change
    assert all(math.isnan(v) for v in chattering(np.array([0.0]), np.array([1.0])))
    assert all(math.isnan(v) for v in chattering(np.array([1.0, 1.0]), np.array([1.0, -1.0])))


def test_zeros_do_not_count_as_sign_changes():
    t = np.linspace(0, 4, 9)                           # last quarter: t = 3, 3.5, 4
    u = np.array([0, 0, 0, 0, 0, 0, 1.0, 0.0, 1.0])
    assert chattering(t, u)[1] == 0


def _summary(sc):
    return AgentSummary(agent="a", zbar_over_rho=0.1, delta_over_beta1=0.1, eps_over_beta2=0.1, e_over_beta=0.1,
                        peak_u=1, peak_chi=1, final_e=0, u_total_variation=1.0, u_sign_changes=sc)


def test_warning_threshold():
    assert chatter_warning(_summary(CHATTER_SIGN_CHANGES * 1.01)) == "chatter"
    assert chatter_warning(_summary(CHATTER_SIGN_CHANGES)) == ""
    assert chatter_warning(_summary(float("nan"))) == ""


def test_with_chattering_per_agent():
    t = np.linspace(0, 4, 401)
    u = np.stack([np.cos(t), np.sign(np.sin(40 * t))], axis=1)     # cos: no zero on [3, 4]
    s = with_chattering((_summary(0), _summary(0)), t, u)
    assert s[0].u_sign_changes < 1 and s[1].u_sign_changes > CHATTER_SIGN_CHANGES
    assert s[1].u_total_variation == pytest.approx(chattering(t, u[:, 1])[0])


@pytest.fixture(scope="module")
def paper():
    design = synth.load_spec(PAPER).at_order()
    return design, synth.derive(design)


def test_compiled_and_python_loops_agree(paper):
    design, law = paper
    got = {}
    for loop in ("compiled", "python"):
        r = simulate(design, case="case1", law=law, quiet=True, sample_period=1e-3, horizon=0.4, sampled_loop=loop)
        got[loop] = r.cases[0].summary
    for a, b in zip(got["compiled"], got["python"]):
        assert math.isfinite(a.u_total_variation) and a.u_total_variation > 0
        assert a.u_total_variation == pytest.approx(b.u_total_variation, rel=1e-9)
        assert a.u_sign_changes == pytest.approx(b.u_sign_changes, rel=1e-9)


def test_summary_json_and_console_carry_it(paper, tmp_path):
    design, law = paper
    r = simulate(design, law=law, quiet=True, sample_period=1e-3, horizon=0.4, out=tmp_path / "o", figures=False)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    for c in r.cases:
        for a in c.summary:
            got = s["cases"][c.case]["agents"][a.agent]
            assert got["u_total_variation"] == pytest.approx(a.u_total_variation)
            assert got["u_sign_changes"] == pytest.approx(a.u_sign_changes)
    text = format_result(r)
    assert "TV(u)/s" in text and "u sgn/s" in text and "warning" in text
