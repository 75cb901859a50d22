"""Figures that read at a glance: insets and legends in an empty strip below the data, funnels
marked where they leave the axis, state panels readable when one agent spikes, held signals as steps."""

from __future__ import annotations

import numpy as np

from synth.simulate import figures as F


def _axes():
    plt = F._plt()
    fig, ax = plt.subplots()
    return plt, fig, ax


def test_bounded_panel_keeps_inset_and_legend_off_the_data():
    plt, fig, ax = _axes()
    t = np.linspace(0, 20, 2001)
    bound = 12.3 * np.exp(-t) + 0.07
    Y = np.stack([np.exp(-t) * np.cos(3 * t), -0.8 * np.exp(-t)], axis=1)
    F._bounded(ax, t, Y, bound, ["a", "b"], "y", "$\\beta$", 10.0)
    lo, hi = ax.get_ylim()
    strip_top = lo + 0.36 * (hi - lo)                     # the inset's and legend's strip (axes fraction 0.03..0.33)
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), dtype=float)
        y = y[np.isfinite(y)]
        assert y.size == 0 or y.min() > strip_top, line.get_label()
    # The funnel leaves the top of the axis near t = 0: marked, with its value at t = 0.
    texts = [c.get_text() for c in ax.texts]
    assert any("(0) = 12.4" in s for s in texts), texts
    plt.close(fig)


def test_spiking_agent_gets_a_symlog_axis():
    plt, fig, ax = _axes()
    t = np.linspace(0, 1, 101)
    Y = np.stack([np.sin(t), np.cos(t), np.sin(2 * t), -480 * np.exp(-((t - 0.5) ** 2) / 1e-3)], axis=1)
    assert F._spread_scale(ax, Y) == " (symlog)" and ax.get_yscale() == "symlog"
    plt.close(fig)
    plt, fig, ax = _axes()
    assert F._spread_scale(ax, Y[:, :3]) == "" and ax.get_yscale() == "linear"
    plt.close(fig)


def test_make_room_on_a_symlog_axis():
    plt, fig, ax = _axes()
    ax.set_yscale("symlog", linthresh=1.0)
    F._make_room(ax, -1e3, 1e10)
    lo, hi = ax.get_ylim()
    tr = ax.yaxis.get_transform()
    a, b, bottom = (float(v) for v in tr.transform([-1e3, 1e10, lo]))
    assert hi == 1e10 and (a - bottom) / (b - bottom) > 0.4
    plt.close(fig)
