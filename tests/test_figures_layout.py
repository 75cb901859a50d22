"""Figures that read at a glance: insets and legends in an empty strip below the data, funnels
marked where they leave the axis, state panels readable when one agent spikes, held signals as steps."""

from __future__ import annotations

import numpy as np

from synth.simulate import figures as F


def _axes():
    plt = F._plt()
    fig, ax = plt.subplots()
    return plt, fig, ax


def test_bounded_panel_keeps_the_inset_off_the_data():
    plt, fig, ax = _axes()
    t = np.linspace(0, 20, 2001)
    bound = 12.3 * np.exp(-t) + 0.07
    Y = np.stack([np.exp(-t) * np.cos(3 * t), -0.8 * np.exp(-t)], axis=1)
    F._bounded(ax, t, Y, bound, ["a", "b"], "y", "$\\beta$", 10.0)
    lo, hi = ax.get_ylim()
    strip_top = lo + 0.36 * (hi - lo)                     # the inset's strip (axes fraction 0.11..0.35)
    for line in ax.get_lines():
        if line.get_label() not in ("a", "b"):
            continue                                    # the funnel's lower branch runs through the strip early on
        y = np.asarray(line.get_ydata(), dtype=float)
        y = y[np.isfinite(y)]
        assert y.size == 0 or y.min() > strip_top, line.get_label()
    assert ax.get_legend() is None                      # the dashed line is named in the axis label
    assert "$\\beta$" in ax.get_ylabel()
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


# ---------------------------------------------------------------- issue 23, section 3 (and issue 24's +-u_max)

def _case(T=2.0, stop=None, failure=None, chi_peak=2.0, N=2, n=2):
    """A CaseResult-like record of N agents over [0, stop or T] (only what the figures read)."""
    from types import SimpleNamespace

    from synth.simulate.records import Trajectory
    t = np.linspace(0.0, stop if stop is not None else T, 401)
    k = np.arange(1, N + 1)[None, :]
    wave = np.exp(-t)[:, None] * np.cos(3 * t[:, None] + k)
    fun = lambda p0: (p0 - 0.03) * np.exp(-t) + 0.03          # noqa: E731
    chi = np.minimum(chi_peak, 2.0 * (1 - np.exp(-5 * t)))[:, None] * np.ones((1, N))
    chi[:, 0] = np.minimum(chi_peak, np.maximum(chi[:, 0], chi_peak * (t / t[-1]) ** 4))
    sig = {"yhat": np.sin(t)[:, None] + wave, "y0": np.sin(t), "zbar": 0.5 * wave, "rho": fun(2.0),
           "delta": 0.4 * wave, "beta1": fun(12.3), "nu": np.cos(t)[:, None] + wave, "eps": wave,
           "beta2": fun(2.4), "e": 1.2 * wave, "beta": fun(14.8), "chi": chi, "u": 3.0 * wave,
           "x": np.stack([np.sin(t)[:, None] + wave] * n, axis=2),
           "thhat": 0.5 * (1 - np.exp(-t))[:, None, None] * np.ones((1, N, 1))}
    return SimpleNamespace(case="case1", failure=failure,
                           trajectory=Trajectory(t=t, on_grid=np.ones(t.size, bool), signals=sig))


def _visible_from(line, lo, hi):
    x = np.asarray(line.get_xdata(), dtype=float)
    y = np.asarray(line.get_ydata(), dtype=float)
    inside = np.isfinite(y) & (y >= lo) & (y <= hi)
    return float(x[inside][0]) if inside.any() else None


def test_both_funnel_branches_are_drawn_wherever_they_lie_inside_the_axes():
    # The paper's eps panel: beta_2(0) = 2.4, the signals about 1. The axis reaches down to about
    # -3, so the lower branch lies inside it from t = 0; it used to be cut where the upper one left
    # the top (t = 0.7 s), and a funnel seemed to begin there.
    plt, fig, ax = _axes()
    t = np.linspace(0, 20, 2001)
    bound = 2.37 * np.exp(-t) + 0.03
    Y = np.stack([1.05 * np.exp(-t) * np.cos(3 * t), -1.1 * np.exp(-t)], axis=1)
    F._bounded(ax, t, Y, bound, ["a", "b"], "y", "$\\beta$", 10.0)
    lo, hi = ax.get_ylim()
    dashed = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--"]
    upper = [ln for ln in dashed if np.nanmax(ln.get_ydata()) > 0]
    lower = [ln for ln in dashed if np.nanmin(ln.get_ydata()) < 0]
    assert len(upper) == 1 and len(lower) == 1
    assert -bound[0] > lo and _visible_from(lower[0], lo, hi) == 0.0
    enters = float(t[np.argmax(bound <= hi)])                  # where the upper branch comes into the axes
    assert abs(_visible_from(upper[0], lo, hi) - enters) < 0.05
    plt.close(fig)


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_insets_clear_the_main_axes_tick_labels():
    # The insets' own time labels used to sit on the main axis' time labels (inset bottom at 3 %).
    fig = F.draw_controller(_case(), ["a", "b"])
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    checked = 0
    for ax in fig.axes:
        for ins in ax.child_axes:
            box = ins.get_tightbbox(r)
            main = ax.get_window_extent(r)
            assert main.x0 <= box.x0 and box.x1 <= main.x1 and main.y0 <= box.y0 and box.y1 <= main.y1
            for lab in [*ax.get_xticklabels(), *ax.get_yticklabels()]:
                if lab.get_visible() and lab.get_text():
                    assert not _overlap(box, lab.get_window_extent(r)), lab.get_text()
            checked += 1
    assert checked == 4                      # eps, e, chi, u
    F._plt().close(fig)


def test_inset_titles_are_round_numbers():
    # A run that stopped at t = 0.9968 s: the tail inset from t = 0.5 s, the early one to 0.05 s
    # (they read 0.498402 s and 0.0498402 s).
    fig = F.draw_controller(_case(stop=0.9968), ["a", "b"])
    titles = {ins.get_title() for ax in fig.axes for ins in ax.child_axes}
    assert titles == {"t \u2265 0.5 s", "t \u2264 0.05 s"}, titles          # t >= 0.5 s, t <= 0.05 s
    F._plt().close(fig)
    assert [F.nice(v) for v in (9.935, 10.0, 0.0498402, 0.3, 0.41, 6.5)] == [10, 10, 0.05, 0.2, 0.5, 5]


def test_u_max_lines_and_the_failure_marker():
    from synth.simulate.figure_marks import FigureMarks
    from synth.simulate.records import Failure
    fail = Failure("law overflow", "b", 0.6, "u", "the control of agent b overflowed at t = 0.6 s")
    case = _case(stop=0.6, failure=fail)
    fig = F.draw_controller(case, ["a", "b"], marks=FigureMarks(u_max=(5.0, 5.0)))
    ax_u = fig.axes[3]
    flat = sorted({float(ln.get_ydata()[0]) for ln in ax_u.get_lines()
                   if len(set(np.asarray(ln.get_ydata(), float))) == 1 and ln.get_linestyle() == "-."})
    assert flat == [-5.0, 5.0]
    lo, hi = ax_u.get_ylim()
    assert lo < -5.0 and hi > 5.0
    assert "u_{\\max}" in ax_u.get_legend().get_texts()[0].get_text()
    for ax in fig.axes[:4]:            # the failure's time on every panel, a little inside the axis
        assert any(ln.get_gid() == "failure" and set(ln.get_xdata()) == {0.6} for ln in ax.get_lines())
        assert ax.get_xlim()[1] > 0.6
    (cross,) = [ln for ln in ax_u.get_lines() if ln.get_gid() == "failure-point"]
    assert cross.get_xdata()[0] == 0.6 and cross.get_ydata()[0] == case.trajectory["u"][-1, 1]
    assert not any(ln.get_gid() == "failure-point" for ax in fig.axes[:3] for ln in ax.get_lines())
    assert "stopped at t = 0.6 s (b, u: law overflow)" in fig._suptitle.get_text()
    F._plt().close(fig)
    # A limit per agent: one pair of lines per agent, in its colour.
    fig = F.draw_controller(_case(), ["a", "b"], marks=FigureMarks(u_max=(5.0, 8.0)))
    flat = sorted(float(ln.get_ydata()[0]) for ln in fig.axes[3].get_lines() if ln.get_linestyle() == "-.")
    assert flat == [-8.0, -5.0, 5.0, 8.0]
    F._plt().close(fig)


def test_the_figures_read_the_limit_through_u_limits():
    from types import SimpleNamespace

    from synth.simulate.figure_marks import u_limits
    agents = (SimpleNamespace(name="a"), SimpleNamespace(name="b", u_max=3.0))
    assert u_limits(SimpleNamespace(u_max=100.0, agents=agents)) == (100.0, 3.0)
    assert u_limits(SimpleNamespace(u_max=None, agents=agents)) == (None, 3.0)


def test_chi_gets_a_symlog_axis_when_it_spans_decades():
    fig = F.draw_controller(_case(chi_peak=1e6), ["a", "b"])
    assert fig.axes[2].get_yscale() == "symlog" and "symlog" in fig.axes[2].get_ylabel()
    F._plt().close(fig)
    fig = F.draw_controller(_case(), ["a", "b"])
    assert fig.axes[2].get_yscale() == "linear"
    F._plt().close(fig)


def test_theta_hat_has_a_key_and_the_true_theta():
    from synth.simulate.figure_marks import FigureMarks
    fig = F.draw_states(_case(), ["a", "b"], 2, marks=FigureMarks(theta=((0.7,), (0.8,))))
    ax = fig.axes[2]
    labels = [tx.get_text() for tx in ax.get_legend().get_texts()]
    assert labels == ["$\\hat\\theta_i$", "true $\\theta_i$ (faint)"]
    truth = [ln for ln in ax.get_lines() if ln.get_gid() == "true-theta"]
    assert sorted(float(ln.get_ydata()[0]) for ln in truth) == [0.7, 0.8]
    assert [ln.get_color() for ln in truth] == [F.COLORS[0], F.COLORS[1]]
    F._plt().close(fig)


def test_the_pil_u_figure_draws_u_max(monkeypatch, tmp_path):
    import matplotlib.pyplot as plt

    from synth.pil import session
    from synth.simulate.figure_marks import FigureMarks
    figs = []
    monkeypatch.setattr(plt, "close", lambda f=None: figs.append(f))
    t = np.arange(10) * 0.01
    u = {"t": t, "u": np.ones((10, 2))}
    session._u_figure(["a", "b"], u, u, tmp_path / "u.png", FigureMarks(u_max=(5.0, 5.0)))
    flat = sorted(float(ln.get_ydata()[0]) for ln in figs[0].axes[0].get_lines() if ln.get_linestyle() == "-.")
    assert flat == [-5.0, 5.0]
    monkeypatch.undo()
    plt.close(figs[0])


def test_the_funnels_value_at_zero_is_written_clear_of_the_funnel():
    # A 3 s run: the funnel comes into the axis at t = 0.6 s and runs down to its right; the
    # label goes on the left of the mark (it used to sit on the dashed line).
    plt, fig, ax = _axes()
    t = np.linspace(0, 3, 601)
    bound = 2.37 * np.exp(-t) + 0.03
    Y = np.stack([1.05 * np.exp(-t), -1.1 * np.exp(-t)], axis=1)
    F._bounded(ax, t, Y, bound, ["a", "b"], "y", "$\\beta$", 2.0)
    (note,) = [a for a in ax.texts if "(0) = 2.4" in a.get_text()]
    assert note.get_ha() == "right" and note.xy[0] > 0.5
    fig.canvas.draw()
    box = note.get_window_extent()
    (upper,) = [ln for ln in ax.get_lines() if ln.get_linestyle() == "--" and np.nanmax(ln.get_ydata()) > 0]
    pts = ax.transData.transform(np.column_stack([upper.get_xdata(), upper.get_ydata()]))
    assert not any(box.contains(x, y) for x, y in pts)
    plt.close(fig)


def test_inset_tick_labels_do_not_overlap_each_other():
    # The early inset of u (symlog) used to label two decades a sign in 0.6 inch: 10^2 sat on 10^1.
    case = _case()
    t = case.trajectory.t
    spike = 150.0 * np.exp(-((t - 0.05) / 0.01) ** 2)
    case.trajectory.signals["u"] = np.column_stack([3 * np.sin(9 * t) + spike, -3 * np.cos(9 * t) - spike])
    fig = F.draw_controller(case, ["a", "b"])
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for ax in fig.axes:
        for ins in ax.child_axes:
            boxes = [lab.get_window_extent(r) for lab in ins.get_yticklabels() if lab.get_visible() and lab.get_text()]
            frame = ins.get_window_extent(r)
            ys = [b for b in boxes if frame.y0 - 1 <= (b.y0 + b.y1) / 2 <= frame.y1 + 1]     # the shown ticks
            assert not any(_overlap(a, b) for k, a in enumerate(ys) for b in ys[k + 1:]), ins.get_title()
    F._plt().close(fig)


def test_a_run_that_failed_at_t0_still_draws_every_figure():
    from types import SimpleNamespace

    from synth.simulate.figure_marks import FigureMarks
    from synth.simulate.records import Failure, Trajectory
    full = _case(failure=Failure("non-finite state", "a", 0.0, "state[0]", "non-finite state at t = 0 s"))
    sig = {k: v[:1] for k, v in full.trajectory.signals.items()}
    case = SimpleNamespace(case="case1", failure=full.failure,
                           trajectory=Trajectory(t=full.trajectory.t[:1], on_grid=np.ones(1, bool), signals=sig))
    marks = FigureMarks(u_max=(5.0, None), theta=((0.7,), (0.8,)))
    for fig in (F.draw_filter(case, ["a", "b"], marks=marks), F.draw_controller(case, ["a", "b"], marks=marks),
                F.draw_states(case, ["a", "b"], 2, marks=marks)):
        fig.canvas.draw()
        assert "stopped at t = 0 s" in fig._suptitle.get_text()
        F._plt().close(fig)


def test_a_figure_is_the_same_bytes_when_drawn_again_after_others():
    # The canvases of a process share one mathtext parser and its cache (figure_canvas): a figure
    # drawn after others, with their labels cached, is byte for byte the one drawn first.
    first = F.png_bytes(F.draw_filter(_case(), ["a", "b"]))
    F.png_bytes(F.draw_controller(_case(chi_peak=1e6), ["a", "b"]))
    assert F.png_bytes(F.draw_filter(_case(), ["a", "b"])) == first
    assert first[:8] == b"\x89PNG\r\n\x1a\n"
