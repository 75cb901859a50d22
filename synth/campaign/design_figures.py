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

