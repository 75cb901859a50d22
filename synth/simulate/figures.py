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

The bounds start far above the signals (beta_i1(0) is about 12 for the paper), so each
bounded panel is scaled to its signals, with the bound drawn dashed and an inset that
zooms on the tail where the bound is tight.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MAX_POINTS = 2000          # per plotted line: about two per pixel column of a panel
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
          "tab:pink", "tab:gray", "tab:olive", "tab:cyan")


def _plt():
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt
    return plt


def thin(t: np.ndarray, y: np.ndarray, most: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """(t, y) with at most about ``most`` points: each bucket's minimum and maximum, in order,
    and the first and last sample (NaNs are kept out of the extremes but not invented)."""
    n = len(t)
    if n <= most:
        return t, y
    b = max(1, most // 2)
    m = -(-n // b)
    pad = b * m - n
    v = np.concatenate([np.asarray(y, dtype=float), np.full(pad, np.nan)]).reshape(b, m)
    finite = np.isfinite(v)
    lo = np.argmin(np.where(finite, v, np.inf), axis=1)
    hi = np.argmax(np.where(finite, v, -np.inf), axis=1)
    base = np.arange(b) * m
    idx = np.unique(np.concatenate([[0, n - 1], base + lo, base + hi]))
    idx = idx[idx < n]
    return t[idx], y[idx]


def _line(ax, t, y, *args, **kw):
    ax.plot(*thin(t, y), *args, **kw)


def _agents(ax, t, Y, names, lw=1.3):
    many = len(names) > len(COLORS)
    for i, nm in enumerate(names):
        _line(ax, t, Y[:, i], lw=0.6 if many else lw, color=None if many else COLORS[i],
              label=None if many else nm)


def _make_room(ax, lo: float, hi: float, share: float = 0.58) -> None:
    """Limits that put the data range [lo, hi] in the top ``share`` of the axis (on its own
    scale: linear or symlog), so that the strip below it is empty for an inset and a legend:
    an inset there never covers data."""
    tr = ax.yaxis.get_transform()
    a, b = (float(v) for v in tr.transform([lo, hi]))
    span = (b - a) if b > a else 1.0
    bottom = b - span / share
    ax.set_ylim(float(tr.inverted().transform([bottom])[0]), hi)


def _mark_off_axis(ax, t, bound, top, blabel, below: bool = False):
    """Where the bound leaves the data's range [-top, top]: a mark there (and, at the top, its
    value at t = 0)."""
    above = bound > top
    if not (above.size and above[0]):
        return
    k = int(np.argmin(above)) if not above.all() else len(bound) - 1
    y = -top if below else top
    ax.plot([t[k]], [y], marker="v" if below else "^", color="k", ms=5)
    if blabel is not None:
        ax.annotate(f"{blabel}(0) = {bound[0]:.3g}", xy=(t[k], y), xytext=(5, -10), textcoords="offset points",
                    fontsize=8)


def _bounded(ax, t, Y, bound, names, label, blabel, zoom_from):
    _agents(ax, t, Y, names)
    finite = np.abs(Y[np.isfinite(Y)])
    m = 1.15 * max(float(finite.max()) if finite.size else 1.0, float(bound[-1]))
    # The bound is drawn from where it enters the data's range (marked, with its value at t = 0,
    # where it leaves the axis): so it never crosses the strip below, where the legend and the inset sit.
    inside = np.where(bound <= m, bound, np.nan)
    (h,) = ax.plot(*thin(t, inside), "k--", lw=1.1)
    _line(ax, t, -inside, "k--", lw=1.1)
    _make_room(ax, -m, m)
    _mark_off_axis(ax, t, bound, m, blabel)
    _mark_off_axis(ax, t, bound, m, None, below=True)
    # The legend and the inset sit in the empty strip below the data (see _make_room).
    ax.legend([h], [f"$\\pm${blabel}"], loc="lower left", fontsize=9)
    ax.set_ylabel(label)
    # Inset: the tail, where the bound has converged to its floor.
    tail = t >= zoom_from
    if tail.sum() > 10:
        ins = ax.inset_axes([0.55, 0.03, 0.42, 0.3])
        for i in range(Y.shape[1]):
            _line(ins, t[tail], Y[tail, i], lw=0.9, color=COLORS[i % len(COLORS)])
        _line(ins, t[tail], bound[tail], "k--", lw=0.9)
        _line(ins, t[tail], -bound[tail], "k--", lw=0.9)
        ins.set_ylim(-1.3 * bound[tail].max(), 1.3 * bound[tail].max())
        ins.tick_params(labelsize=7)
        ins.set_title(f"t $\\geq$ {zoom_from:g} s", fontsize=7, pad=2, y=1.0)


def _decade_ticks(ax, lin, Y, most=3):
    """Symlog ticks at 0 and +-10^k, at most ``most`` decades a sign (every m-th one), no minors.

    matplotlib's default symlog locator labels every decade and its minor ticks crowd them;
    u spans up to 20 decades of both signs.
    """
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullLocator
    finite = np.abs(Y[np.isfinite(Y)])
    top = float(finite.max()) if finite.size else lin
    lo = int(np.ceil(np.log10(lin)))
    hi = max(lo, int(np.floor(np.log10(max(top, lin)))))
    step = max(1, int(np.ceil((hi - lo + 1) / most)))
    ks = list(range(hi, lo - 1, -step))[::-1]
    ticks = [-(10.0 ** k) for k in ks[::-1]] + [0.0] + [10.0 ** k for k in ks]
    ax.yaxis.set_major_locator(FixedLocator(ticks))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_major_formatter(FuncFormatter(
        lambda v, _: "0" if v == 0 else f"{'-' if v < 0 else ''}$10^{{{round(np.log10(abs(v)))}}}$"))


def _early(ax, t, Y, until, symlog=None, where=(0.6, 0.03, 0.37, 0.3)):
    """Inset on the first ``until`` seconds, where the Nussbaum gain does its search; it sits
    in an empty strip below the data (the axis is first given room, see _make_room)."""
    head = t <= until
    if head.sum() < 5:
        return
    finite = Y[np.isfinite(Y)]
    if finite.size:
        lo, hi = float(finite.min()), float(finite.max())
        pad = 0.05 * (hi - lo) if symlog is None and hi > lo else 0.0
        _make_room(ax, lo - pad, (hi + pad) * (1.5 if symlog and hi > 0 else 1.0) if hi > lo else hi + 1)
    ins = ax.inset_axes(list(where))
    for i in range(Y.shape[1]):
        _line(ins, t[head], Y[head, i], lw=0.9, color=COLORS[i % len(COLORS)])
    if symlog:
        ins.set_yscale("symlog", linthresh=symlog)
        _decade_ticks(ins, symlog, Y[head], most=2)
    ins.tick_params(labelsize=7)
    ins.set_title(f"t $\\leq$ {until:g} s", fontsize=7, pad=2, y=1.0)


def _finish(fig, axes, t, title, path: Path, names):
    for ax, letter in zip(axes.flat, "abcd"):
        ax.grid(True, alpha=0.3)
        if t[-1] > t[0]:            # a run that failed at t = 0 has a single sample
            ax.set_xlim(t[0], t[-1])
        ax.set_title(f"({letter})", loc="left", fontsize=10, y=1.0)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if len(names) <= len(COLORS):
        fig.legend(handles[:len(names)], labels[:len(names)], loc="upper center",
                   ncol=min(len(names), 6), frameon=False, bbox_to_anchor=(0.5, 0.955))
    fig.suptitle(title, fontsize=12, y=0.995)
    _fixed_layout(fig)
    fig.savefig(path, dpi=110)


def _fixed_layout(fig, top: float = 0.95, bottom: float = 0.5) -> None:
    """The axes at fixed places: ``top`` inches above them for the title and the legend,
    ``bottom`` inches below for the time axis' label (what tight_layout found, measured once)."""
    h = fig.get_figheight()
    fig.subplots_adjust(left=0.075, right=0.985, bottom=bottom / h, top=1 - top / h, wspace=0.2, hspace=0.28)


def _title(what: str, case, paper: bool, cite: str) -> str:
    return f"{what}, {case.case}" + (f" (cf. paper {cite})" if paper else "")


def filter_figure(case, names, path: Path, paper: bool = False) -> None:
    """Paper Fig. 3: the distributed filter."""
    plt = _plt()
    tr = case.trajectory
    t = tr.t
    zoom = 0.5 * t[-1]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax = axes[0, 0]
    _agents(ax, t, tr["yhat"], names)
    _line(ax, t, tr["y0"], "k", lw=2.2, alpha=0.35, label="$y_0$")
    ax.set_ylabel("$\\hat y_i$ and $y_0$")
    ax.legend(loc="best", fontsize=8, ncol=2)
    _bounded(axes[0, 1], t, tr["zbar"], tr["rho"], names, "$\\bar z_i$", "$\\rho$", zoom)
    _bounded(axes[1, 0], t, tr["delta"], tr["beta1"], names, "$\\delta_i = \\hat y_i - y_0$",
             "$\\beta_{i1}$", zoom)
    _agents(axes[1, 1], t, tr["nu"], names)
    axes[1, 1].set_ylabel("$\\nu_i$")
    _finish(fig, axes, t, _title("Filter response", case, paper, "Fig. 3"), path, names)
    plt.close(fig)


def controller_figure(case, names, path: Path, paper: bool = False) -> None:
    """Paper Figs. 4/5: the tracking controllers."""
    plt = _plt()
    tr = case.trajectory
    t = tr.t
    zoom = 0.5 * t[-1]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    _bounded(axes[0, 0], t, tr["eps"], tr["beta2"], names, "$\\varepsilon_i = y_i - \\hat y_i$",
             "$\\beta_{i2}$", zoom)
    _bounded(axes[0, 1], t, tr["e"], tr["beta"], names, "$e_i = y_i - y_0$", "$\\beta_i$", zoom)
    _agents(axes[1, 0], t, tr["chi"], names)
    axes[1, 0].set_ylabel("$\\chi_i$")
    _early(axes[1, 0], t, tr["chi"], 0.05 * t[-1])
    ax = axes[1, 1]
    _agents(ax, t, tr["u"], names)
    u = np.abs(tr["u"][np.isfinite(tr["u"])])
    lin = max(1.0, float(np.percentile(u, 50)) if u.size else 1.0)
    ax.set_yscale("symlog", linthresh=lin)
    _decade_ticks(ax, lin, tr["u"], most=4)
    _early(ax, t, tr["u"], 0.05 * t[-1], symlog=lin)
    ax.set_ylabel("$u_i$ (symlog)")
    _finish(fig, axes, t, _title("Controller response", case, paper, "Figs. 4-5"), path, names)
    plt.close(fig)


def _spread_scale(ax, Y) -> str:
    """A symlog axis when one agent's peak dwarfs the others' (more than 10x the median peak),
    so that every agent stays readable; returns the label's note."""
    peaks = np.array([np.nanmax(np.abs(c)) if np.isfinite(c).any() else 0.0 for c in Y.T])
    peaks = peaks[peaks > 0]
    if peaks.size < 2:
        return ""
    med = float(np.median(peaks))
    if not peaks.max() > 10 * med:
        return ""
    ax.set_yscale("symlog", linthresh=med)
    _decade_ticks(ax, med, Y, most=3)
    return " (symlog)"


def states_figure(case, names, path: Path, n: int, paper: bool = False) -> None:
    """The plant states x_{i,1..n} (x_1 against y0), the parameter estimates theta_hat_i and,
    when the grid has a slot left, the tracking error e_i = x_{i,1} - y0. A state panel where
    one agent's peak dwarfs the others' is drawn on a symlog axis."""
    plt = _plt()
    tr = case.trajectory
    t = tr.t
    panels = n + 1
    cols = 2 if panels > 1 else 1
    rows = (panels + 1) // 2
    fig, axes = plt.subplots(rows, cols, figsize=(11, 3.6 * rows + 0.8), squeeze=False)
    x = tr["x"]
    for k in range(n):
        ax = axes.flat[k]
        _agents(ax, t, x[:, :, k], names)
        if k == 0:
            _line(ax, t, tr["y0"], "k", lw=2.2, alpha=0.35, label="$y_0$")
            ax.legend(loc="best", fontsize=8, ncol=2)
        ax.set_ylabel(f"$x_{{i,{k + 1}}}$" + _spread_scale(ax, x[:, :, k]))
    ax = axes.flat[n]
    th = tr["thhat"]
    many = len(names) > len(COLORS)
    for i in range(len(names)):
        for j in range(th.shape[2]):
            if np.all(th[:, i, j] == 0.0):
                continue        # an unused slot of an agent with d_i < d_max
            _line(ax, t, th[:, i, j], lw=0.6 if many else 1.3, color=None if many else COLORS[i],
                    ls=("-", "--", ":", "-.")[j % 4])
    ax.set_ylabel("$\\hat\\theta_i$ (one line per entry)")
    used = panels
    if rows * cols > panels:
        ax = axes.flat[panels]          # the slot left: the tracking error, on its own scale
        _agents(ax, t, tr["e"], names)
        ax.set_ylabel("$e_i = x_{i,1} - y_0$" + _spread_scale(ax, tr["e"]))
        used += 1
    for extra in list(axes.flat)[used:]:
        extra.set_visible(False)
    for ax, letter in zip(list(axes.flat)[:used], "abcdefghijklm"):
        ax.grid(True, alpha=0.3)
        if t[-1] > t[0]:
            ax.set_xlim(t[0], t[-1])
        ax.set_title(f"({letter})", loc="left", fontsize=10, y=1.0)
        ax.set_xlabel("t [s]")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if len(names) <= len(COLORS):
        fig.legend(handles[:len(names)], labels[:len(names)], loc="upper center",
                   ncol=min(len(names), 6), frameon=False, bbox_to_anchor=(0.5, 0.955))
    fig.suptitle(f"States and estimates, {case.case}", fontsize=12, y=0.995)
    _fixed_layout(fig)
    fig.savefig(path, dpi=110)
    plt.close(fig)


# The helpers other figures (synth.compare.overlay) draw with, by their public names.
pyplot = _plt
line = _line
decade_ticks = _decade_ticks
fixed_layout = _fixed_layout
