"""What a figure marks beside the signals: the actuator limit +-u_max, the failure that stopped
a run, the true theta behind theta_hat, and round numbers for the insets' titles.

The design's limit is read through :func:`u_limits` alone, one value per agent, so that a
per-agent ``u_max`` changes one function and no figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

FAIL_COLOR = "tab:red"


@dataclass(frozen=True)
class FigureMarks:
    """What the figures of one run draw beside its record (from the design; empty: nothing).

    ``u_max``: per agent, its actuator limit or None; ``theta``: per agent, the true theta of
    the spec's simulation (the same in every case)."""
    u_max: tuple[float | None, ...] = ()
    theta: tuple[tuple[float, ...], ...] = ()


def u_limits(design) -> tuple[float | None, ...]:
    """Each agent's actuator limit |u_i| <= u_max: the agent's own ``u_max`` where it has one,
    else the design's (None: no limit)."""
    default = getattr(design, "u_max", None)
    out = []
    for a in design.agents:
        own = getattr(a, "u_max", None)
        out.append(float(own) if own is not None else (float(default) if default is not None else None))
    return tuple(out)


def u_limits_of_data(spec: dict) -> tuple[float | None, ...]:
    """:func:`u_limits` of a spec as plain YAML data (a campaign's stored design)."""
    agents = [SimpleNamespace(u_max=a.get("u_max")) if isinstance(a, dict) else SimpleNamespace()
              for a in spec.get("agents") or ()]
    return u_limits(SimpleNamespace(u_max=spec.get("u_max"), agents=agents))


def marks_of(design) -> FigureMarks:
    """The marks of ``design``'s figures: its limits and, when it has a simulation, the true theta."""
    sim = getattr(design, "simulation", None)
    theta = tuple(tuple(float(v) for v in a.theta) for a in sim.agents) if sim is not None else ()
    return FigureMarks(u_max=u_limits(design), theta=theta)


def nice(x: float) -> float:
    """``x`` to the nearest of 1, 2, 5 times a power of ten (on a log scale): an inset's
    boundary that reads as a number a person would pick (10 s, not 9.935 s)."""
    if not (x > 0 and math.isfinite(x)):
        return x
    k = math.floor(math.log10(x))
    cands = [m * 10.0 ** e for e in (k, k + 1) for m in (1, 2, 5)]
    return float(min(cands, key=lambda c: abs(math.log(c / x))))


def limit_values(marks: FigureMarks | None) -> np.ndarray:
    """The distinct finite limits of ``marks`` (empty: no agent has one)."""
    if marks is None:
        return np.zeros(0)
    return np.array(sorted({v for v in marks.u_max if v is not None and math.isfinite(v)}), dtype=float)


def draw_u_max(ax, marks: FigureMarks | None, colors) -> list:
    """+-u_max as dash-dotted lines (one pair when every agent has the same limit, else one
    pair per agent in its colour); returns the handles for a legend (empty: no limit)."""
    vals = limit_values(marks)
    if vals.size == 0 or marks is None:
        return []
    if vals.size == 1:
        h = ax.axhline(vals[0], color="k", ls="-.", lw=1.0, label=f"$\\pm u_{{\\max}}$ = {vals[0]:g}")
        ax.axhline(-vals[0], color="k", ls="-.", lw=1.0)
        return [h]
    handles = []
    for i, v in enumerate(marks.u_max):
        if v is None:
            continue
        col = colors[i % len(colors)]
        h = ax.axhline(v, color=col, ls="-.", lw=0.9, alpha=0.8)
        ax.axhline(-v, color=col, ls="-.", lw=0.9, alpha=0.8)
        handles.append(h)
    handles[0].set_label("$\\pm u_{\\max,i}$ (agent's colour)")
    return handles[:1]


def failure_label(failure) -> str:
    """A short account of the failure for the figure: when, which agent and signal, what."""
    who = ", ".join(s for s in (failure.agent, failure.signal) if s)
    return f"stopped at t = {failure.time:.4g} s" + (f" ({who}: {failure.kind})" if who else f" ({failure.kind})")


def mark_failure(ax, failure, t: np.ndarray, Y: np.ndarray | None = None, names=(), text: bool = False) -> None:
    """A vertical dotted line at the failure's time; with ``Y`` (this panel's signal, one column
    per agent) a cross on the failing agent's value there; with ``text`` the failure's label."""
    if failure is None or not math.isfinite(failure.time):
        return
    tf = float(failure.time)
    ax.axvline(tf, color=FAIL_COLOR, ls=":", lw=1.2, gid="failure")
    if Y is not None and failure.agent in names and len(t):
        col = Y[:, list(names).index(failure.agent)]
        k = int(np.clip(np.searchsorted(t, tf, side="right") - 1, 0, len(t) - 1))
        ok = np.isfinite(col[: k + 1])
        if ok.any():
            j = int(np.flatnonzero(ok)[-1])
            ax.plot([t[j]], [col[j]], marker="X", ms=8, color=FAIL_COLOR, mec="k", mew=0.6, ls="none",
                    gid="failure-point", zorder=5, clip_on=False)
    if text:
        # to the left of the line, unless the run failed in the left half (the label would leave the axes)
        left = len(t) > 1 and tf > 0.5 * (t[0] + t[-1])
        ax.annotate(failure_label(failure), xy=(tf, 1.0), xycoords=("data", "axes fraction"),
                    xytext=(-3 if left else 3, -3), textcoords="offset points", ha="right" if left else "left",
                    va="top", fontsize=7,
                    color=FAIL_COLOR, gid="failure-text",
                    bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": FAIL_COLOR, "alpha": 0.85})


# The panel that shows the signal a failure names (synth.simulate.integrator's labels).
FAILURE_PANELS = {"u": "u", "zeta_track": "eps", "zeta_filter": "zbar"}


def panel_of(failure) -> str | None:
    """The record key of the signal ``failure`` names, or None (a state, a backend status)."""
    if failure is None or failure.signal is None:
        return None
    return FAILURE_PANELS.get(failure.signal)
