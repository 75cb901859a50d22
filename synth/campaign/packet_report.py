"""The packets a triggered campaign sent against what held: ``packets_map.png`` and ``packets.md``.

For a study whose samples trigger their sending (synth.spec.trigger), each stored row has the
packets sent over the periodic ones (``packet_fraction``: total sent / total periodic over the
triggered edges) and the smallest inter-event time. Per design point the report gives the mean
fraction over the samples that ran and the smallest interval; the figure shows the packets saved
(1 - mean fraction) against the hold rate: (a) over the grid of a sweep of two numbers (such as
sigma x dwell), each cell naming both, and (b) every point as a dot, saved against held, so the
trade-off reads off one axis pair. ``packets.md`` names the figure and tables the same numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

FIGURE = "packets_map.png"
MARKDOWN = "packets.md"


def triggered(rows) -> bool:
    """Some stored sample triggered its sending (a study without a trigger draws none of this)."""
    return any(not math.isnan(r.packet_fraction) for r in rows)


def per_point(rows, point: int) -> dict[str, float | None]:
    """A design point's mean packet fraction over its samples that ran and its smallest interval."""
    fr = [r.packet_fraction for r in rows if r.point == point and not math.isnan(r.packet_fraction)]
    gaps = [r.min_interval for r in rows if r.point == point and not math.isnan(r.min_interval)]
    return {"packet_fraction": sum(fr) / len(fr) if fr else None, "min_interval": min(gaps) if gaps else None}


def _grid(per: list[dict[str, Any]]) -> tuple[str, str] | None:
    """The two swept numbers of a 2-D sweep, or None."""
    names = list(per[0]["parameters"]) if per else []
    if len(names) != 2 or any(isinstance(d["parameters"][n], str) for d in per for n in names):
        return None
    return names[0], names[1]


def _pct(v: float | None, digits: str = ".3g") -> str:
    return "-" if v is None else f"{100 * v:{digits}} %"


# long: the grid panel (when two numbers are swept) and the scatter panel, with their labels
def packets_figure(per: list[dict[str, Any]], save: Callable[[Any, str], None], plt) -> None:
    """Draw packets_map.png from summary.json's ``per_design`` (with the packet entries)."""
    per = sorted(per, key=lambda d: d["point"])
    grid = _grid(per)
    fig, axes = plt.subplots(1, 2 if grid else 1, figsize=(11 if grid else 5.5, 4.4), squeeze=False)
    ax_s = axes[0, -1]
    if grid:
        ax = axes[0, 0]
        xs = sorted({d["parameters"][grid[0]] for d in per})
        ys = sorted({d["parameters"][grid[1]] for d in per})
        saved = np.full((len(ys), len(xs)), np.nan)
        for d in per:
            i, j = ys.index(d["parameters"][grid[1]]), xs.index(d["parameters"][grid[0]])
            if d["packet_fraction"] is not None:
                saved[i, j] = 1 - d["packet_fraction"]
            rate = "-" if d["hold_rate"] is None else f"{d['held']}/{d['samples'] - d['errors']}"
            ax.text(j, i, f"saved {_pct(None if math.isnan(saved[i, j]) else saved[i, j])}\nheld {rate}",
                    ha="center", va="center", fontsize=7,
                    color="tab:red" if d["hold_rate"] is not None and d["hold_rate"] < 1 else "k")
        # the colours span the cells' own range (at a short horizon every cell saves over 90 %)
        low = float(np.nanmin(saved)) if np.isfinite(saved).any() else 0.0
        im = ax.imshow(saved, origin="lower", cmap="viridis", vmin=min(low, 0.999), vmax=1, aspect="auto",
                       alpha=0.8)
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
        ax.set_xlabel(grid[0])
        ax.set_ylabel(grid[1])
        fig.colorbar(im, ax=ax, label="packets saved (1 - sent / periodic)")
        ax.set_title("(a) packets saved per design point (red: a sample broke)", loc="left", fontsize=9)
    xs_all = []
    for d in per:
        if d["packet_fraction"] is None or d["hold_rate"] is None:
            continue
        x, y = 1 - d["packet_fraction"], d["hold_rate"]
        xs_all.append(x)
        ax_s.plot(x, y, "o", color="tab:blue" if y >= 1 else "tab:red", ms=6)
        # the point's number (packets.md names its parameters): full labels of close points overlap
        ax_s.annotate(str(d["point"]), (x, y), textcoords="offset points", xytext=(3, 3 + 6 * (d["point"] % 3)),
                      fontsize=7)
    left = min(xs_all, default=0.0)
    ax_s.set_xlim(max(0.0, left - 0.1 * (1 - left) - 0.005), 1.0 + 0.1 * (1 - left) + 0.005)
    ax_s.set_ylim(-0.05, 1.1)
    ax_s.set_xlabel("packets saved (1 - mean sent / periodic)")
    ax_s.set_ylabel("hold rate (samples that kept every funnel)")
    ax_s.grid(True, alpha=0.3)
    ax_s.set_title(f"({'b' if grid else 'a'}) saved against held, per point (numbers: packets.md)",
                   loc="left", fontsize=9)
    fig.suptitle("Event-triggered sending: packets saved against held", fontsize=10)
    fig.tight_layout()
    save(fig, FIGURE)


def packets_markdown(per: list[dict[str, Any]], horizon: float, spec: str) -> str:
    """packets.md: the figure's name and the table of every point's hold rate and packets."""
    per = sorted(per, key=lambda d: d["point"])
    names = list(per[0]["parameters"]) if per else []
    head = ["point", *names, "samples", "held", "hold rate", "mean sent / periodic", "packets saved",
            "min inter-event (s)"]
    lines = [f"# Packets against held ({spec}, {horizon:g} s per sample)", "",
             f"![packets saved against held]({FIGURE})", "",
             "Per design point: samples held (every funnel kept) over those that ran, the mean over them of "
             "the packets sent over the periodic ones (total over the triggered edges), and the smallest "
             "inter-event time of any edge.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for d in per:
        fr, gap = d["packet_fraction"], d["min_interval"]
        ran = d["samples"] - d["errors"]
        lines.append("| " + " | ".join([str(d["point"]), *(f"{d['parameters'][n]:g}" for n in names),
                                        str(d["samples"]), f"{d['held']}/{ran}",
                                        "-" if d["hold_rate"] is None else f"{d['hold_rate']:.2f}",
                                        _pct(fr), _pct(None if fr is None else 1 - fr),
                                        "-" if gap is None else f"{gap:.3g}"]) + " |")
    return "\n".join(lines) + "\n"
