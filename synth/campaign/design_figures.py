"""A campaign's figure per design point (``per_design.png``): what a sweep of laws, or of any one
parameter, looks like design by design, each named by its parameters (a law by its family name).

The histograms of worst_ratios.png pool every design; for a sweep of laws that mixes laws that
hold with laws that do not. Here each design has its own column: (a) its hold rate with the
95 % Wilson interval and its sample count, (b) each sample's worst funnel ratio (the largest of
the four signals'), one dot per sample, above the red line at 1 a funnel was left.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from synth.campaign.stored import RATIOS

# More design points than this would not leave a readable column each (the hold-rate map and
# summary.json still cover them).
MAX_DESIGNS = 40
RATIO_TOP = 1.5            # the worst ratio is drawn at most here (as worst_ratios.png)


def design_label(params: dict[str, Any]) -> str:
    """A design point's name: the law's family name as it is, every other parameter as
    ``name = value``, one per line."""
    parts: list[str] = []
    for k, v in params.items():
        if k == "law":
            parts.insert(0, str(v))
        else:
            parts.append(f"{k} = {v:g}" if isinstance(v, (int, float)) else f"{k} = {v}")
    return "\n".join(parts) if parts else "(the spec)"


def wanted(designs: dict) -> bool:
    """The figure is drawn for a sweep of more than one design point (and not too many)."""
    return 1 < len(designs) <= MAX_DESIGNS


def _worst(r) -> float:
    v = [r.ratios[k] for k in RATIOS if not math.isnan(r.ratios[k])]
    return max(v) if v else math.nan


# long: the two panels (hold rate per design, worst ratio per sample) and their shared labels
def per_design_figure(per_design: list[dict[str, Any]], rows, save: Callable[[Any, str], None],
                      plt) -> None:
    """Draw per_design.png from summary.json's ``per_design`` and the store's rows; ``save(fig,
    name)`` writes it (the campaign's atomic writer)."""
    per = sorted(per_design, key=lambda d: d["point"])
    labels = [design_label(d["parameters"]) for d in per]
    x = np.arange(len(per))
    lines = max(lab.count("\n") + 1 for lab in labels)
    fig, (ax_h, ax_r) = plt.subplots(2, 1, figsize=(max(6.0, 0.9 * len(per) + 2.0), 6.0 + 0.3 * lines),
                                     sharex=True)
    rate = np.array([d["hold_rate"] if d["hold_rate"] is not None else np.nan for d in per], dtype=float)
    lo = np.array([d["wilson95"][0] for d in per], dtype=float)
    hi = np.array([d["wilson95"][1] for d in per], dtype=float)
    colors = ["tab:gray" if not d["samples"] else "tab:green" if r >= 0.95 else "tab:orange" if r >= 0.5
              else "tab:red" for d, r in zip(per, np.nan_to_num(rate))]
    ax_h.bar(x, np.nan_to_num(rate), color=colors, width=0.6, gid="hold-rate")
    ax_h.errorbar(x, np.nan_to_num(rate), yerr=[np.nan_to_num(rate) - lo, hi - np.nan_to_num(rate)], fmt="none",
                  ecolor="k", capsize=4, lw=1)
    for xi, d in zip(x, per):
        ax_h.text(xi, 1.03, f"{d['held']}/{d['samples']}", ha="center", va="bottom", fontsize=8)
    ax_h.set_ylim(0, 1.15)
    ax_h.set_ylabel("hold rate (95 % Wilson)")
    ax_h.set_title("(a) samples that kept every funnel, per design point", loc="left", fontsize=10)
    by_point = {d["point"]: i for i, d in enumerate(per)}
    rng = np.random.default_rng(0)            # the dots' horizontal jitter only: the figure is deterministic
    for r in rows:
        i = by_point.get(r.point)
        w = _worst(r)
        if i is None or math.isnan(w):
            continue
        ax_r.plot(i + rng.uniform(-0.18, 0.18), min(w, RATIO_TOP), "o", ms=4, alpha=0.6,
                  color="tab:blue" if r.held else "tab:red", mec="none")
    ax_r.axhline(1.0, color="tab:red", lw=1)
    ax_r.set_ylim(0, RATIO_TOP * 1.05)
    ax_r.set_ylabel(f"worst funnel ratio\n(drawn at most at {RATIO_TOP:g})")
    ax_r.set_title("(b) each sample's largest funnel ratio (above 1: a funnel was left)", loc="left", fontsize=10)
    ax_r.set_xticks(x, labels, rotation=30 if len(per) > 6 else 0, ha="right" if len(per) > 6 else "center")
    for ax in (ax_h, ax_r):
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Per design point", fontsize=11)
    fig.tight_layout()
    save(fig, "per_design.png")



# A figure of each design's worst sample, for a sweep of laws of at most this many design points.
MAX_WORST_ROWS = 8


def law_sweep(designs: dict) -> bool:
    """The sweep varies the tracking law (and has few enough points for a row each)."""
    return wanted(designs) and len(designs) <= MAX_WORST_ROWS and any(
        "law" in params for params, _s, _e in designs.values())


def worst_of_each(rows) -> dict[int, Any]:
    """Each design point's sample with the largest |eps|/beta_2 (a NaN ratio is no candidate)."""
    best: dict[int, Any] = {}
    for r in rows:
        v = r.ratios["eps_over_beta2"]
        if not math.isnan(v) and (r.point not in best or v > best[r.point].ratios["eps_over_beta2"]):
            best[r.point] = r
    return best


# long: one row of three panels per design point, then the shared labels
def worst_per_design_figure(worst: dict[int, tuple[Any, dict]], labels: dict[int, str],
                            limits: dict[int, tuple], save: Callable[[Any, str], None], plt,
                            names: tuple[str, ...] = ()) -> None:
    """Draw worst_per_design.png: per design point (a row, named by its law), its worst sample's
    eps_i/beta_2 within +-1, u_i (symlog, with +-u_max) and chi_i, and when its run stopped.
    ``worst``: point -> (row, stored trajectory); ``names``: the agents, for the key."""
    from synth.simulate.figure_axes import chi_scale, decade_ticks
    from synth.simulate.figure_marks import FAIL_COLOR
    points = sorted(worst)
    fig, axes = plt.subplots(len(points), 3, figsize=(13, 2.3 * len(points) + 1.0), squeeze=False)
    for ax_row, p in zip(axes, points):
        row, tr = worst[p]
        t = tr["t"]
        with np.errstate(all="ignore"):
            ratio = tr["eps"] / tr["beta2"][:, None]
        ax_e, ax_u, ax_c = ax_row
        ax_e.plot(t, ratio, lw=1.0)
        for s in (1, -1):
            ax_e.axhline(s, color="k", ls="--", lw=0.7)
        u = np.asarray(tr["u"], dtype=float)
        ax_u.plot(t, u, lw=1.0)
        fin = np.abs(u[np.isfinite(u)])
        lin = max(1.0, float(np.median(fin)) if fin.size else 1.0)
        ax_u.set_yscale("symlog", linthresh=lin)
        lim = np.array(sorted({v for v in limits.get(p, ()) if v is not None}), dtype=float)
        decade_ticks(ax_u, lin, np.concatenate([u.ravel(), lim]), most=3)
        for v in lim:
            ax_u.axhline(v, color="k", ls="-.", lw=0.8, gid="u_max")
            ax_u.axhline(-v, color="k", ls="-.", lw=0.8, gid="u_max")
        ax_c.plot(t, tr["chi"], lw=1.0)
        ax_c.set_ylabel("$\\chi_i$" + (" (symlog)" if chi_scale(ax_c, np.asarray(tr["chi"], float)) else ""),
                        fontsize=9)
        if row.failure_time is not None and math.isfinite(row.failure_time):
            for ax in ax_row:
                ax.axvline(row.failure_time, color=FAIL_COLOR, ls=":", lw=1.2, gid="failure")
        verdict = "held" if row.held else f"broke ({row.failure_kind or 'a funnel left'})"
        ax_e.set_ylabel(f"{labels[p]}\n$\\varepsilon_i / \\beta_2$", fontsize=9)
        ax_u.set_ylabel("$u_i$ (symlog)", fontsize=9)
        ax_e.set_title(f"point {p}, sample {row.j}: {verdict}", loc="left", fontsize=9)
        for ax in ax_row:
            ax.grid(True, alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("Each design point's worst sample (largest |eps|/beta_2)", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / fig.get_figheight()))
    if names:
        fig.legend(axes[0, 0].get_lines()[:len(names)], names, loc="upper center", ncol=min(len(names), 8),
                   frameon=False, fontsize=8, bbox_to_anchor=(0.5, 1 - 0.3 / fig.get_figheight()))
    save(fig, "worst_per_design.png")
