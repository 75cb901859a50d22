"""Figures laid out like the paper's Figs. 3-5 (matplotlib, Agg backend, PNG).

* filter figure (paper Fig. 3): (a) yhat_i against y0, (b) zbar_i within +-rho,
  (c) delta_i within +-beta_i1, (d) nu_i;
* controller figure (paper Figs. 4 and 5): (a) eps_i within +-beta_i2, (b) e_i within
  +-beta_i, (c) chi_i, (d) u_i on a symlog axis (u spans decades when N(chi) is large);
* states figure (not in the paper): the plant states x_{i,k}, k = 1..n (x_1 against y0),
  and the estimates theta_hat_i.

Titles cite the paper's figures only for the paper's own example (``paper=True``).

Drawing is kept cheap, because it is the bulk of a short run's results: the axes sit at
fixed places (matplotlib's tight_layout measured every text of a figure several times over,
5.9 s of a 1 s run's results), and a line of more than MAX_POINTS samples is thinned for
plotting only to the minimum and the maximum of each of MAX_POINTS / 2 buckets, which keeps
every peak (the trajectories and summary.json keep every sample). Titles are placed at a
fixed height (``y=1.0``): matplotlib otherwise measures every axis' tick labels on each draw
to lift a title clear of them, and none of these axes has labels on top.

What remained was matplotlib's work per tick and per text (each tick is a label, a grid line
and two marks built, measured and drawn on its own; about 130 ticks and 110 texts a figure):
so each panel has a few ticks, all inside its final limits (figure_axes.few_ticks), the time
axis is labelled on the bottom row only (every panel spans the same time), an inset has no
time ticks (its title gives its span), decades and the insets' titles are plain text rather
than mathtext, and a panel's own key names y0 alone (the agents are keyed above the panels).
Figures are drawn without pyplot (synth.simulate.figure_canvas).

The bounds start far above the signals (beta_i1(0) is about 12 for the paper), so each
bounded panel is scaled to its signals, with both branches of the bound drawn dashed wherever
they lie inside the axes (the upper one marked where it leaves the top, with its value at
t = 0) and an inset that zooms on the tail where the bound is tight. Insets sit in an empty
strip below the data, high enough that their tick labels clear the main axis' ones, and
their titles give round times (t >= 10 s, not 9.935 s).

Beside the record (synth.simulate.figure_marks): +-u_max on the u panel, the failure that
stopped a run (a dotted line at its time on every panel, a cross on the failing agent's
signal, and the title says what), and the true theta behind theta_hat with a key. chi gets a
symlog axis when it spans decades.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synth.simulate.figure_axes import branch, chi_scale, decade_ticks, few_ticks, make_room, spread_scale, thin
from synth.simulate.figure_marks import (
    FigureMarks,
    draw_u_max,
    failure_label,
    limit_values,
    mark_failure,
    nice,
    panel_of,
)

COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
          "tab:pink", "tab:gray", "tab:olive", "tab:cyan")
# An inset, in axes fraction: in the strip below the data (the top 58 %, see _make_room), its
# bottom 0.11 up so that its own tick labels stay inside the main axes, above their ticks.
INSET = (0.55, 0.11, 0.42, 0.24)
DPI = 110


def _plt():
    """pyplot on the Agg backend (for the figures of other modules; this module's own figures
    do without it, see :func:`new_figure`)."""
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def new_figure(figsize):
    """A figure on its own Agg canvas, without pyplot (synth.simulate.figure_canvas)."""
    from synth.simulate.figure_canvas import new_figure as make
    return make(figsize)


def png_bytes(fig) -> bytes:
    """The PNG of ``fig``: what :func:`_save` writes and a figure worker returns (one place, so
    that the bytes are the same)."""
    from synth.simulate.figure_canvas import png_bytes as encode
    return encode(fig, DPI)


def _line(ax, t, y, *args, **kw):
    return ax.plot(*thin(t, y), *args, **kw)


def _agents(ax, t, Y, names, lw=1.3):
    many = len(names) > len(COLORS)
    for i, nm in enumerate(names):
        _line(ax, t, Y[:, i], lw=0.6 if many else lw, color=None if many else COLORS[i],
              label=None if many else nm)


def _y0(ax, t, y0) -> None:
    """The leader's output, a wide faint black line, keyed in the panel; the agents are keyed
    once above the panels (a key of all of them here too was a figure's largest text layout)."""
    (h,) = _line(ax, t, y0, "k", lw=2.2, alpha=0.35, label="$y_0$")
    ax.legend(handles=[h], loc="best", fontsize=8)


def _mark_off_axis(ax, t, bound, top, blabel, below: bool = False):
    """Where the bound leaves the axis (above ``top``, or below ``-top``): a mark there (and, at
    the top, its value at t = 0)."""
    above = bound > top
    if not (above.size and above[0]):
        return
    k = int(np.argmin(above)) if not above.all() else len(bound) - 1
    y = -top if below else top
    ax.plot([t[k]], [y], marker="v" if below else "^", color="k", ms=5)
    if blabel is not None:
        # Left of the mark, where the bound is above the axis, when there is room: on its right
        # the bound comes down into the axes and would run through the text.
        left = len(t) > 1 and t[k] > t[0] + 0.2 * (t[-1] - t[0])
        ax.annotate(f"{blabel}(0) = {bound[0]:.3g}", xy=(t[k], y), xytext=(-5 if left else 5, -10),
                    textcoords="offset points", fontsize=8, ha="right" if left else "left")


def _inset(ax, title: str):
    """An inset in the empty strip below the data (see _make_room), raised above the main
    axis' bottom so that its own tick labels stay inside the main axes, clear of their ticks."""
    ins = ax.inset_axes(list(INSET))
    ins.tick_params(labelsize=7)
    ins.set_title(title, fontsize=7, pad=2, y=1.0)
    # No time ticks: the title gives the span (from the start, or to the end); matplotlib builds
    # and measures every tick on its own, and an inset's were a third of a figure's ticks.
    ins.set_xticks([])
    return ins


def _bounded(ax, t, Y, bound, names, label, blabel, zoom_from):
    """Signals within a funnel: the axis is scaled to the signals, and both branches of the
    funnel are drawn wherever they lie inside it (the lower one runs through the empty strip
    below the data while the funnel is wide; the upper one leaves the top, marked there with
    its value at t = 0). The dashed line is named in the axis label, so no legend sits in the strip."""
    _agents(ax, t, Y, names)
    finite = np.abs(Y[np.isfinite(Y)])
    m = 1.15 * max(float(finite.max()) if finite.size else 1.0, float(bound[-1]))
    make_room(ax, -m, m)
    lo, hi = ax.get_ylim()
    _line(ax, t, branch(bound, lo, hi), "k--", lw=1.1, gid="funnel-upper")
    _line(ax, t, branch(-bound, lo, hi), "k--", lw=1.1, gid="funnel-lower")
    ax.set_ylim(lo, hi)
    _mark_off_axis(ax, t, bound, hi, blabel)
    _mark_off_axis(ax, t, bound, -lo, None, below=True)
    ax.set_ylabel(f"{label} within $\\pm${blabel}")
    # Inset: the tail, where the bound has converged to its floor.
    tail = t >= zoom_from
    if tail.sum() > 10:
        ins = _inset(ax, f"t \u2265 {zoom_from:g} s")
        for i in range(Y.shape[1]):
            _line(ins, t[tail], Y[tail, i], lw=0.9, color=COLORS[i % len(COLORS)])
        _line(ins, t[tail], bound[tail], "k--", lw=0.9)
        _line(ins, t[tail], -bound[tail], "k--", lw=0.9)
        ins.set_ylim(-1.3 * bound[tail].max(), 1.3 * bound[tail].max())


def _early(ax, t, Y, until, symlog=None, extra=()):
    """Inset on the first ``until`` seconds, where the Nussbaum gain does its search; it sits
    in an empty strip below the data (the axis is first given room, see _make_room, over the
    data and the ``extra`` values, such as +-u_max, that the axis must show)."""
    head = t <= until
    finite = np.concatenate([Y[np.isfinite(Y)], np.asarray(extra, dtype=float)])
    if finite.size:
        lo, hi = float(finite.min()), float(finite.max())
        pad = 0.05 * (hi - lo) if symlog is None and hi > lo else 0.0
        make_room(ax, lo - pad, (hi + pad) * (1.5 if symlog and hi > 0 else 1.0) if hi > lo else hi + 1)
    if head.sum() < 5:
        return
    ins = _inset(ax, f"t \u2264 {until:g} s")
    for i in range(Y.shape[1]):
        _line(ins, t[head], Y[head, i], lw=0.9, color=COLORS[i % len(COLORS)])
    if symlog:
        ins.set_yscale("symlog", linthresh=symlog)
        decade_ticks(ins, symlog, Y[head], most=1)     # a low inset: one decade a sign


def _time_axis(ax, t, failure) -> None:
    """The record's time span; a failed run's a little past its end, so that the failure's
    marks at the last sample are not drawn on the axis' edge."""
    if t[-1] > t[0]:            # a run that failed at t = 0 has a single sample
        ax.set_xlim(t[0], t[-1] + (0.02 * (t[-1] - t[0]) if failure is not None else 0.0))


def _finish(fig, axes, t, title: str, names, failure=None) -> None:
    for ax, letter in zip(axes.flat, "abcd"):
        ax.grid(True, alpha=0.3)
        _time_axis(ax, t, failure)
        ax.set_title(f"({letter})", loc="left", fontsize=10, y=1.0)
    _time_labels(axes)
    _ticks(axes.flat)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if len(names) <= len(COLORS):
        fig.legend(handles[:len(names)], labels[:len(names)], loc="upper center",
                   ncol=min(len(names), 6), frameon=False, bbox_to_anchor=(0.5, 0.955))
    fig.suptitle(title, fontsize=12, y=0.995)
    _fixed_layout(fig)


def _ticks(axes) -> None:
    """Few ticks, once every limit is final (figure_axes.few_ticks): five intervals a panel (at
    least four ticks inside it), two on an inset's value axis."""
    for ax in axes:
        few_ticks(ax, 5, 5)
        for ins in ax.child_axes:
            few_ticks(ins, None, 2)


def _time_labels(axes) -> None:
    """The time axis' labels on the bottom row only: every panel has the same time span, and the
    labels of the rows above were a fifth of a figure's texts."""
    for ax in axes[:-1].flat:
        ax.tick_params(labelbottom=False)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")


def _fixed_layout(fig, top: float = 0.95, bottom: float = 0.5) -> None:
    """The axes at fixed places: ``top`` inches above them for the title and the legend,
    ``bottom`` inches below for the time axis' label (what tight_layout found, measured once)."""
    h = fig.get_figheight()
    fig.subplots_adjust(left=0.075, right=0.985, bottom=bottom / h, top=1 - top / h, wspace=0.2, hspace=0.28)


def _title(what: str, case, paper: bool, cite: str) -> str:
    head = f"{what}, {case.case}" + (f" (cf. paper {cite})" if paper else "")
    return head + (f"; {failure_label(case.failure)}" if case.failure is not None else "")


def _fail_marks(axes_keys, case, t, names) -> None:
    """The failure's time on every panel, and a cross on the panel of the signal it names."""
    key = panel_of(case.failure)
    for ax, k, Y in axes_keys:
        mark_failure(ax, case.failure, t, Y if k == key else None, names)


def _save(fig, path: Path) -> None:
    from synth.simulate.figure_canvas import save_png
    save_png(fig, path, DPI)


def draw_filter(case, names, paper: bool = False, marks: FigureMarks | None = None):
    """Paper Fig. 3: the distributed filter (the figure, not yet saved)."""
    tr = case.trajectory
    t = tr.t
    zoom = nice(0.5 * t[-1])
    fig = new_figure((11, 7.5))
    axes = fig.subplots(2, 2)
    ax = axes[0, 0]
    _agents(ax, t, tr["yhat"], names)
    _y0(ax, t, tr["y0"])
    ax.set_ylabel("$\\hat y_i$ and $y_0$")
    _bounded(axes[0, 1], t, tr["zbar"], tr["rho"], names, "$\\bar z_i$", "$\\rho$", zoom)
    _bounded(axes[1, 0], t, tr["delta"], tr["beta1"], names, "$\\delta_i = \\hat y_i - y_0$",
             "$\\beta_{i1}$", zoom)
    _agents(axes[1, 1], t, tr["nu"], names)
    axes[1, 1].set_ylabel("$\\nu_i$")
    _fail_marks([(axes[0, 0], "yhat", tr["yhat"]), (axes[0, 1], "zbar", tr["zbar"]),
                 (axes[1, 0], "delta", tr["delta"]), (axes[1, 1], "nu", tr["nu"])], case, t, names)
    _finish(fig, axes, t, _title("Filter response", case, paper, "Fig. 3"), names, case.failure)
    return fig


def filter_figure(case, names, path: Path, paper: bool = False, marks: FigureMarks | None = None) -> None:
    """Paper Fig. 3, written to ``path`` (PNG)."""
    _save(draw_filter(case, names, paper, marks), path)


def draw_controller(case, names, paper: bool = False, marks: FigureMarks | None = None):
    """Paper Figs. 4/5: the tracking controllers (the figure, not yet saved)."""
    tr = case.trajectory
    t = tr.t
    zoom = nice(0.5 * t[-1])
    early = nice(0.05 * t[-1])
    fig = new_figure((11, 7.5))
    axes = fig.subplots(2, 2)
    _bounded(axes[0, 0], t, tr["eps"], tr["beta2"], names, "$\\varepsilon_i = y_i - \\hat y_i$",
             "$\\beta_{i2}$", zoom)
    _bounded(axes[0, 1], t, tr["e"], tr["beta"], names, "$e_i = y_i - y_0$", "$\\beta_i$", zoom)
    ax = axes[1, 0]
    _agents(ax, t, tr["chi"], names)
    lin_chi = chi_scale(ax, tr["chi"])
    ax.set_ylabel("$\\chi_i$" + (" (symlog)" if lin_chi else ""))
    _early(ax, t, tr["chi"], early, symlog=lin_chi)
    ax = axes[1, 1]
    _agents(ax, t, tr["u"], names)
    limits = limit_values(marks)
    u = np.abs(tr["u"][np.isfinite(tr["u"])])
    lin = max(1.0, float(np.percentile(u, 50)) if u.size else 1.0)
    ax.set_yscale("symlog", linthresh=lin)
    decade_ticks(ax, lin, np.concatenate([tr["u"].ravel(), limits]), most=4)
    _early(ax, t, tr["u"], early, symlog=lin, extra=np.concatenate([limits, -limits]))
    handles = draw_u_max(ax, marks, COLORS)
    if handles:
        ax.legend(handles=handles, loc="lower left", fontsize=8)
    ax.set_ylabel("$u_i$ (symlog)")
    _fail_marks([(axes[0, 0], "eps", tr["eps"]), (axes[0, 1], "e", tr["e"]),
                 (axes[1, 0], "chi", tr["chi"]), (axes[1, 1], "u", tr["u"])], case, t, names)
    _finish(fig, axes, t, _title("Controller response", case, paper, "Figs. 4-5"), names, case.failure)
    return fig


def controller_figure(case, names, path: Path, paper: bool = False, marks: FigureMarks | None = None) -> None:
    """Paper Figs. 4/5, written to ``path`` (PNG)."""
    _save(draw_controller(case, names, paper, marks), path)


ENTRY_STYLES = ("-", "--", ":", "-.")


def _estimates(ax, t, th, names, marks: FigureMarks | None) -> None:
    """theta_hat_i, one line style per entry, the agent's colour; the true theta_i (where the
    spec's simulation gives it) as a faint wide line of the same colour; and a key to both."""
    from matplotlib.lines import Line2D
    many = len(names) > len(COLORS)
    used: set[int] = set()
    truth = marks.theta if marks is not None and len(marks.theta) == len(names) else None
    for i in range(len(names)):
        for j in range(th.shape[2]):
            if np.all(th[:, i, j] == 0.0):
                continue        # an unused slot of an agent with d_i < d_max, or a law without estimates
            used.add(j)
            col = None if many else COLORS[i]
            (h,) = _line(ax, t, th[:, i, j], lw=0.6 if many else 1.3, color=col, ls=ENTRY_STYLES[j % 4])
            if truth is not None and j < len(truth[i]):
                ax.axhline(truth[i][j], color=h.get_color(), lw=3.0, alpha=0.3, gid="true-theta")
    keys = [Line2D([], [], color="k", lw=1.3, ls=ENTRY_STYLES[j % 4],
                   label=f"$\\hat\\theta_{{i,{j + 1}}}$" if len(used) > 1 else "$\\hat\\theta_i$")
            for j in sorted(used)]
    if truth is not None and used:
        keys.append(Line2D([], [], color="k", lw=3.0, alpha=0.3, label="true $\\theta_i$ (faint)"))
    if keys:
        ax.legend(handles=keys, loc="best", fontsize=8, ncol=min(len(keys), 3))
    ax.set_ylabel("$\\hat\\theta_i$ (agent's colour)")


# long: the grid of n state panels, the estimates and the tracking error, then the shared labels
def draw_states(case, names, n: int, paper: bool = False, marks: FigureMarks | None = None):
    """The plant states x_{i,1..n} (x_1 against y0), the parameter estimates theta_hat_i and,
    when the grid has a slot left, the tracking error e_i = x_{i,1} - y0. A state panel where
    one agent's peak dwarfs the others' is drawn on a symlog axis."""
    tr = case.trajectory
    t = tr.t
    panels = n + 1
    cols = 2 if panels > 1 else 1
    rows = (panels + 1) // 2
    fig = new_figure((11, 3.6 * rows + 0.8))
    axes = fig.subplots(rows, cols, squeeze=False)
    x = tr["x"]
    for k in range(n):
        ax = axes.flat[k]
        _agents(ax, t, x[:, :, k], names)
        if k == 0:
            _y0(ax, t, tr["y0"])
        ax.set_ylabel(f"$x_{{i,{k + 1}}}$" + spread_scale(ax, x[:, :, k]))
    _estimates(axes.flat[n], t, tr["thhat"], names, marks)
    used = panels
    if rows * cols > panels:
        ax = axes.flat[panels]          # the slot left: the tracking error, on its own scale
        _agents(ax, t, tr["e"], names)
        ax.set_ylabel("$e_i = x_{i,1} - y_0$" + spread_scale(ax, tr["e"]))
        used += 1
    for extra in list(axes.flat)[used:]:
        extra.set_visible(False)
    for ax, letter in zip(list(axes.flat)[:used], "abcdefghijklm"):
        ax.grid(True, alpha=0.3)
        mark_failure(ax, case.failure, t)
        _time_axis(ax, t, case.failure)
        ax.set_title(f"({letter})", loc="left", fontsize=10, y=1.0)
    _time_labels(axes)
    _ticks(axes.flat)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if len(names) <= len(COLORS):
        fig.legend(handles[:len(names)], labels[:len(names)], loc="upper center",
                   ncol=min(len(names), 6), frameon=False, bbox_to_anchor=(0.5, 0.955))
    fig.suptitle(_title("States and estimates", case, False, ""), fontsize=12, y=0.995)
    _fixed_layout(fig)
    return fig


def states_figure(case, names, path: Path, n: int, paper: bool = False, marks: FigureMarks | None = None) -> None:
    """The states figure, written to ``path`` (PNG)."""
    _save(draw_states(case, names, n, paper, marks), path)


# The helpers other figures (synth.compare.overlay) draw with, by their public names, and the
# old private names the tests use.
_make_room = make_room
_spread_scale = spread_scale
_decade_ticks = decade_ticks
pyplot = _plt
line = _line
fixed_layout = _fixed_layout
