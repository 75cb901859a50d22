"""The overlay figure of one case: every law's lines on the same axes, one row per agent.

Columns: (a) the tracking error eps_i = x_{i,1} - yhat_i within +-beta_2, (b) u_i on a symlog
axis (the Nussbaum gain spans decades), (c) the adaptive states theta_hat_i (solid) and chi_i
(dashed), where the law has them. One colour per law, in the rows' order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from synth.simulate.figures import COLORS, decade_ticks, fixed_layout, line, pyplot

# More agents than this would make rows too thin to read; the figure says which it shows.
MAX_ROWS = 6


# long: one loop over agents and laws, three panels each, then the shared labels and legend
def overlay_figure(case: str, runs, names: tuple[str, ...], path: Path) -> None:
    """Draw ``runs`` (a sequence of (law, CaseResult) of ``case``) into ``path`` (PNG)."""
    plt = pyplot()
    shown = names[:MAX_ROWS]
    rows = len(shown)
    fig, axes = plt.subplots(rows, 3, figsize=(13, 2.6 * rows + 1.1), squeeze=False, sharex=True)
    for i, nm in enumerate(shown):
        ax_e, ax_u, ax_s = axes[i]
        bound = None
        ulist = []
        for k, (law, r) in enumerate(runs):
            tr = r.trajectory
            t, col = tr.t, COLORS[k % len(COLORS)]
            line(ax_e, t, tr["eps"][:, i], color=col, lw=1.2, label=law)
            line(ax_u, t, tr["u"][:, i], color=col, lw=1.0)
            ulist.append(tr["u"][:, i])
            th = tr["thhat"][:, i, :]
            for j in range(th.shape[1]):
                if np.isfinite(th[:, j]).any() and not np.all(th[:, j] == 0.0):
                    line(ax_s, t, th[:, j], color=col, lw=1.1)
            chi = tr["chi"][:, i]
            if np.any(chi != 0.0):
                line(ax_s, t, chi, color=col, lw=1.1, ls="--")
            if bound is None or len(t) > len(bound[0]):
                bound = (t, tr["beta2"])
        if bound is not None:
            eps = np.concatenate([r.trajectory["eps"][:, i] for _, r in runs])
            eps = np.abs(eps[np.isfinite(eps)])
            top = 1.15 * max(float(eps.max()) if eps.size else 1.0, float(bound[1][-1]))
            b = np.where(bound[1] <= top, bound[1], np.nan)
            ax_e.plot(bound[0], b, "k--", lw=1.0)
            ax_e.plot(bound[0], -b, "k--", lw=1.0)
            ax_e.set_ylim(-top, top)
        U = np.concatenate(ulist) if ulist else np.zeros(1)
        finite = np.abs(U[np.isfinite(U)])
        lin = max(1.0, float(np.percentile(finite, 50)) if finite.size else 1.0)
        ax_u.set_yscale("symlog", linthresh=lin)
        decade_ticks(ax_u, lin, U[:, None], most=4)
        ax_e.set_ylabel(f"{nm}\n$\\varepsilon$ within $\\pm\\beta_2$", fontsize=9)
        ax_u.set_ylabel("$u$ (symlog)", fontsize=9)
        ax_s.set_ylabel("$\\hat\\theta$ (solid), $\\chi$ (dashed)", fontsize=9)
    for ax, letter in zip(axes[0], "abc"):
        ax.set_title(f"({letter})", loc="left", fontsize=10, y=1.0)
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=min(len(labels), 6), frameon=False,
               bbox_to_anchor=(0.5, 1 - 0.3 / fig.get_figheight()))
    more = f" (agents {', '.join(shown)} of {len(names)})" if len(names) > rows else ""
    fig.suptitle(f"Tracking laws compared, {case}{more}", fontsize=12, y=0.995)
    fixed_layout(fig, top=0.8)
    fig.savefig(path, dpi=100)
    plt.close(fig)
