"""The overlay figure of one case: every law's lines on the same axes, one row per agent.

Columns: (a) the tracking error eps_i = x_{i,1} - yhat_i within +-beta_2, (b) u_i on a symlog
axis (the Nussbaum gain spans decades), (c) the adaptive states theta_hat_i (solid) and chi_i
(dashed), where the law has them, and the true theta_i of the specs' simulation as a faint
grey line. One colour per law, in the rows' order.

A law that diverges must not flatten the others: panel (b) (symlog) is scaled to the laws but
any whose peak dwarfs the others' (the paper's law reaches |u| = 3.5e10 on case 1, and holds),
panel (c) to the laws that held (when some held and some did not), less any such law. The
other laws' lines run off the axis where they leave that range (marked there with a triangle
in the law's colour), a dotted line in its colour marks when a broken law's run stopped, and
the key says "broke" and "off scale". +-u_max (dash-dotted) is drawn on (b) when the laws have
a limit.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from synth.simulate.figures import COLORS, decade_ticks, fixed_layout, line, pyplot

# More agents than this would make rows too thin to read; the figure says which it shows.
MAX_ROWS = 6


def _finite(values) -> np.ndarray:
    v = np.concatenate([np.ravel(np.asarray(x, dtype=float)) for x in values]) if values else np.zeros(0)
    return v[np.isfinite(v)]


def _off_scale(ax, t, y, lo: float, hi: float, col) -> bool:
    """A triangle in ``col`` where ``y`` first leaves [lo, hi]; True when it does."""
    out = np.isfinite(y) & ((y > hi) | (y < lo))
    if not out.any():
        return False
    k = int(np.argmax(out))
    up = y[k] > hi
    ax.plot([t[k]], [hi if up else lo], marker="^" if up else "v", color=col, ms=7, mec="k", mew=0.5,
            ls="none", clip_on=False, gid="off-scale", zorder=5)
    return True


# A law whose peak on a panel is more than this many times the median of the other laws' peaks
# dwarfs them there: the panel is scaled without it. On the symlog u axis a hundredfold (the
# paper's law reaches |u| = 3.5e10 on case 1); on the linear axis of (c) tenfold (its theta_hat
# reaches 35 where the others stay near 1).
OUTLIER = 100.0
OUTLIER_LINEAR = 10.0


def _reference(peaks: list[float], held: set[int] | None, factor: float = OUTLIER) -> set[int]:
    """The laws (by index) a panel is scaled to: with ``held``, the laws that held when some held
    and some did not; of those, all but any whose peak on the panel dwarfs the other laws'
    (``factor`` times their median); every law when that would leave none."""
    every = set(range(len(peaks)))
    cand = held if held is not None and 0 < len(held) < len(peaks) else every
    if len(cand) > 1:
        def dwarfs(k: int) -> bool:
            others = [p for j, p in enumerate(peaks) if j in cand and j != k and math.isfinite(p)]
            return not math.isfinite(peaks[k]) or bool(others) and peaks[k] > factor * max(
                float(np.median(others)), 1e-300)
        calm = {k for k in cand if not dwarfs(k)}
        cand = calm or cand
    return cand or every


def _peak(y) -> float:
    v = np.abs(np.asarray(y, dtype=float))
    v = v[np.isfinite(v)]
    return float(v.max()) if v.size else math.inf


def _u_panel(ax, runs, i, limits) -> set[int]:
    """u_i of every law on a symlog axis scaled to all laws but those whose peak dwarfs the others';
    returns the laws (by index) drawn off scale."""
    # On a symlog axis only a law decades above the others flattens them: no law is left out
    # for having broken alone.
    ref_k = _reference([_peak(r.trajectory["u"][:, i]) for _, r in runs], None)
    U_ref = _finite([r.trajectory["u"][:, i] for k, (_, r) in enumerate(runs) if k in ref_k])
    lim = np.array(sorted({v[i] for v in limits if v is not None and i < len(v) and v[i] is not None}), float)
    ref = np.abs(np.concatenate([U_ref, lim]))
    lin = max(1.0, float(np.percentile(np.abs(U_ref), 50)) if U_ref.size else 1.0)
    ax.set_yscale("symlog", linthresh=lin)
    decade_ticks(ax, lin, ref if ref.size else np.ones(1), most=4)
    for v in lim:
        ax.axhline(v, color="k", ls="-.", lw=0.9)
        ax.axhline(-v, color="k", ls="-.", lw=0.9)
    off: set[int] = set()
    if len(ref_k) < len(runs) and ref.size:
        top = 1.5 * float(ref.max()) if ref.max() > 0 else 1.0
        ax.set_ylim(-top, top)
        for k, (_, r) in enumerate(runs):
            if k not in ref_k and _off_scale(ax, r.trajectory.t, r.trajectory["u"][:, i], -top, top,
                                            COLORS[k % len(COLORS)]):
                off.add(k)
    return off


def _states(r, i) -> list[tuple[np.ndarray, str]]:
    """The adaptive states of agent ``i`` a law has: theta_hat entries (solid), chi (dashed)."""
    tr = r.trajectory
    th = tr["thhat"][:, i, :]
    out = [(th[:, j], "-") for j in range(th.shape[1]) if np.isfinite(th[:, j]).any() and not np.all(th[:, j] == 0.0)]
    chi = tr["chi"][:, i]
    if np.any(chi != 0.0):
        out.append((chi, "--"))
    return out


def _state_panel(ax, runs, i, truth=()) -> set[int]:
    """theta_hat_i and chi_i of every law, scaled to the reference laws (:func:`_reference`),
    and the true theta_i (``truth``) as faint grey lines; returns the laws (by index) drawn off scale."""
    off: set[int] = set()
    for v in truth:
        ax.axhline(v, color="gray", lw=3.0, alpha=0.35, gid="true-theta")
    for k, (_, r) in enumerate(runs):
        for y, ls in _states(r, i):
            line(ax, r.trajectory.t, y, color=COLORS[k % len(COLORS)], lw=1.1, ls=ls)
    held = {k for k, (_, r) in enumerate(runs) if r.ok}
    ref_k = _reference([max([_peak(y) for y, _ls in _states(r, i)], default=0.0) for _, r in runs], held,
                       OUTLIER_LINEAR)
    if len(ref_k) == len(runs):
        return off
    ref = _finite([y for k, (_, r) in enumerate(runs) if k in ref_k for y, _ls in _states(r, i)] + [list(truth)])
    if not ref.size:
        return off
    lo, hi = float(ref.min()), float(ref.max())
    pad = 0.08 * (hi - lo) if hi > lo else max(1.0, abs(hi))
    lo, hi = lo - pad, hi + pad
    ax.set_ylim(lo, hi)
    for k, (_, r) in enumerate(runs):
        if k not in ref_k:
            for y, _ls in _states(r, i):
                if _off_scale(ax, r.trajectory.t, y, lo, hi, COLORS[k % len(COLORS)]):
                    off.add(k)
    return off


def _eps_panel(ax, runs, i) -> None:
    bound = None
    for k, (law, r) in enumerate(runs):
        tr = r.trajectory
        line(ax, tr.t, tr["eps"][:, i], color=COLORS[k % len(COLORS)], lw=1.2, label=law)
        if bound is None or len(tr.t) > len(bound[0]):
            bound = (tr.t, tr["beta2"])
    if bound is not None:
        eps = _finite([np.abs(r.trajectory["eps"][:, i]) for _, r in runs])
        top = 1.15 * max(float(eps.max()) if eps.size else 1.0, float(bound[1][-1]))
        b = np.clip(bound[1], None, 3 * top)      # both branches, clipped by the axes where they leave them
        ax.plot(bound[0], b, "k--", lw=1.0)
        ax.plot(bound[0], -b, "k--", lw=1.0)
        ax.set_ylim(-top, top)


def _stop_marks(axes_row, runs, held) -> None:
    """When a broken law's run stopped: a dotted line in its colour on each panel of the row."""
    for k, (_, r) in enumerate(runs):
        f = r.failure
        if k in held or f is None or not math.isfinite(f.time):
            continue
        for ax in axes_row:
            ax.axvline(f.time, color=COLORS[k % len(COLORS)], ls=":", lw=1.0, gid="law-stopped")


def _key(law: str, r, off: bool) -> str:
    if r.ok:
        return f"{law} (off scale)" if off else law
    when = f" at t = {r.failure.time:.3g} s" if r.failure is not None and math.isfinite(r.failure.time) else ""
    return f"{law} (broke{when}{', off scale' if off else ''})"


def overlay_figure(case: str, runs, names: tuple[str, ...], path: Path, limits=(), theta=()) -> None:
    """Draw ``runs`` (a sequence of (law, CaseResult) of ``case``) into ``path`` (PNG);
    ``limits``: per law, its agents' actuator limits (synth.simulate.figure_marks.u_limits);
    ``theta``: per agent, the true theta of the specs' simulation (empty: not drawn)."""
    plt = pyplot()
    fig = draw_overlay(case, runs, names, limits, theta)
    try:
        fig.savefig(path, dpi=100)
    finally:
        plt.close(fig)


# long: one row per agent (three panels each), then the shared labels and the key
def draw_overlay(case: str, runs, names: tuple[str, ...], limits=(), theta=()):
    """The overlay figure (not yet saved); see :func:`overlay_figure`."""
    plt = pyplot()
    shown = names[:MAX_ROWS]
    rows = len(shown)
    fig, axes = plt.subplots(rows, 3, figsize=(13, 2.6 * rows + 1.1), squeeze=False, sharex=True)
    held = {k for k, (_, r) in enumerate(runs) if r.ok}
    off: set[int] = set()
    for i, nm in enumerate(shown):
        ax_e, ax_u, ax_s = axes[i]
        _eps_panel(ax_e, runs, i)
        for k, (_, r) in enumerate(runs):
            line(ax_u, r.trajectory.t, r.trajectory["u"][:, i], color=COLORS[k % len(COLORS)], lw=1.0)
        off |= _u_panel(ax_u, runs, i, limits)
        off |= _state_panel(ax_s, runs, i, theta[i] if i < len(theta) else ())
        _stop_marks(axes[i], runs, held)
        ax_e.set_ylabel(f"{nm}\n$\\varepsilon$ within $\\pm\\beta_2$", fontsize=9)
        ax_u.set_ylabel("$u$ (symlog)", fontsize=9)
        ax_s.set_ylabel("$\\hat\\theta$ solid, $\\chi$ dashed" + (", true $\\theta$ grey" if theta else ""),
                        fontsize=9)
    for ax, letter in zip(axes[0], "abc"):
        ax.set_title(f"({letter})", loc="left", fontsize=10, y=1.0)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    handles, _labels = axes[0, 0].get_legend_handles_labels()
    keys = [_key(law, r, k in off) for k, (law, r) in enumerate(runs)]
    ncol = min(len(keys), 4 if off else 6)
    fig.legend(handles, keys, loc="upper center", ncol=ncol, frameon=False,
               bbox_to_anchor=(0.5, 1 - 0.3 / fig.get_figheight()))
    more = f" (agents {', '.join(shown)} of {len(names)})" if len(names) > rows else ""
    scaled = "; a law off scale is marked where it leaves the axis" if off else ""
    fig.suptitle(f"Tracking laws compared, {case}{more}{scaled}", fontsize=12, y=0.995)
    fixed_layout(fig, top=0.8 + 0.22 * (-(-len(keys) // ncol) - 1))     # a row more of the key: room for it
    return fig
