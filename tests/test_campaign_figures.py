"""A campaign's figures per design point (issue 23, section 3): a sweep of laws gets a column per
law, named by its family; the worst sample's figure draws +-u_max and when its run stopped."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np

from synth.campaign import report as R
from synth.campaign.design_figures import design_label, per_design_figure
from synth.campaign.stored import RATIOS


def _row(point, held, worst):
    return SimpleNamespace(point=point, held=held, ratios={k: worst if k == "eps_over_beta2" else 0.1 for k in RATIOS})


def _capture():
    figs = {}

    def save(fig, name):
        fig.canvas.draw()
        figs[name] = fig
    return figs, save


def test_a_law_sweep_gets_a_column_per_law_named_by_its_family():
    per = [{"point": 0, "parameters": {"law": "paper"}, "samples": 2, "held": 2, "hold_rate": 1.0,
            "wilson95": [0.34, 1.0]},
           {"point": 1, "parameters": {"law": "nussbaum"}, "samples": 2, "held": 1, "hold_rate": 0.5,
            "wilson95": [0.09, 0.91]}]
    rows = [_row(0, True, 0.6), _row(0, True, 0.7), _row(1, True, 0.8), _row(1, False, 3.0)]
    figs, save = _capture()
    per_design_figure(per, rows, save, R.plt)
    fig = figs["per_design.png"]
    ax_h, ax_r = fig.axes
    assert [t.get_text() for t in ax_r.get_xticklabels()] == ["paper", "nussbaum"]
    assert [round(p.get_height(), 3) for p in ax_h.patches] == [1.0, 0.5]
    assert [t.get_text() for t in ax_h.texts] == ["2/2", "1/2"]
    dots = [(float(ln.get_xdata()[0]), float(ln.get_ydata()[0])) for ln in ax_r.get_lines() if ln.get_marker() == "o"]
    assert len(dots) == 4 and max(y for _, y in dots) == 1.5          # 3.0 drawn at the top
    R.plt.close(fig)


def test_a_design_is_named_by_its_law_then_its_other_parameters():
    assert design_label({"c": 2.0, "law": "nussbaum"}) == "nussbaum\nc = 2"
    assert design_label({"u_max": 100}) == "u_max = 100"


def test_the_worst_sample_draws_u_max_and_when_its_run_stopped(monkeypatch):
    figs = {}
    monkeypatch.setattr(R, "_save", lambda fig, out, name: figs.__setitem__(name, fig))
    t = np.linspace(0, 1, 51)
    one = np.ones((t.size, 2))
    tr = {"t": t, "zbar": 0.1 * one, "rho": np.ones(t.size), "eps": 0.2 * one, "beta2": np.ones(t.size),
          "u": 50 * one, "chi": one, "agents": np.array(["a", "b"])}
    row = SimpleNamespace(failure_time=0.8, failure_kind="law overflow")
    R._worst_figure(Path("."), tr, {"point": 1, "sample": 0, "agent": "a"}, row, (100.0, 100.0), "nussbaum")
    fig = figs["worst_sample.png"]
    u_lines = sorted(float(ln.get_ydata()[0]) for ln in fig.axes[2].get_lines() if ln.get_gid() == "u_max")
    assert u_lines == [-100.0, 100.0]
    assert all(any(ln.get_gid() == "failure" for ln in ax.get_lines()) for ax in fig.axes[:4])
    title = fig._suptitle.get_text()
    assert "[nussbaum]" in title and "stopped at t = 0.8 s (law overflow)" in title
    R.plt.close(fig)


def test_a_law_sweep_draws_each_laws_worst_sample_in_a_row_named_by_it():
    from synth.campaign.design_figures import law_sweep, worst_of_each, worst_per_design_figure
    designs = {0: ({"law": "paper"}, "", None), 1: ({"law": "nussbaum"}, "", None)}
    assert law_sweep(designs) and not law_sweep({0: ({"c": 1.0}, "", None), 1: ({"c": 2.0}, "", None)})
    rows = [_row(0, True, 0.6), _row(0, True, 0.9), _row(1, False, 3.0)]
    for j, r in enumerate(rows):
        r.j, r.failure_time, r.failure_kind = j, (0.5 if not r.held else None), (None if r.held else "law overflow")
    picked = worst_of_each(rows)
    assert picked[0] is rows[1] and picked[1] is rows[2]
    t = np.linspace(0, 1, 51)
    one = np.ones((t.size, 2))
    tr = {"t": t, "eps": 0.2 * one, "beta2": np.ones(t.size), "u": 50 * one, "chi": one}
    figs, save = _capture()
    worst_per_design_figure({p: (r, tr) for p, r in picked.items()}, {0: "paper", 1: "nussbaum"},
                            {0: (100.0, 100.0), 1: (None, None)}, save, R.plt, ("a", "b"))
    fig = figs["worst_per_design.png"]
    rows_axes = np.array(fig.axes).reshape(2, 3)
    assert rows_axes[0, 0].get_ylabel().startswith("paper") and rows_axes[1, 0].get_ylabel().startswith("nussbaum")
    assert sorted(float(ln.get_ydata()[0]) for ln in rows_axes[0, 1].get_lines() if ln.get_gid() == "u_max") == [-100.0,
                                                                                                              100.0]
    assert all(any(ln.get_gid() == "failure" for ln in ax.get_lines()) for ax in rows_axes[1])
    assert "broke (law overflow)" in rows_axes[1, 0].get_title(loc="left")
    assert [t.get_text() for t in fig.legends[0].get_texts()] == ["a", "b"]
    R.plt.close(fig)
