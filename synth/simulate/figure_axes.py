"""How the figures' axes are scaled: thinning a long line for plotting, room below the data
for an inset, symlog axes with decade ticks for signals that span decades."""

from __future__ import annotations

import numpy as np

MAX_POINTS = 2000          # per plotted line: about two per pixel column of a panel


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


def make_room(ax, lo: float, hi: float, share: float = 0.58) -> None:
    """Limits that put the data range [lo, hi] in the top ``share`` of the axis (on its own
    scale: linear or symlog), so that the strip below it is empty for an inset and a legend:
    an inset there never covers data."""
    tr = ax.yaxis.get_transform()
    a, b = (float(v) for v in tr.transform([lo, hi]))
    span = (b - a) if b > a else 1.0
    bottom = b - span / share
    ax.set_ylim(float(tr.inverted().transform([bottom])[0]), hi)


def branch(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """``v`` held a span beyond the axis' limits: the axes clip it at their edge, and the renderer
    is never handed a number such as 1e300."""
    span = hi - lo
    return np.clip(v, lo - span, hi + span)


def decade_ticks(ax, lin, Y, most=3):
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
    ax.yaxis.set_major_formatter(FuncFormatter(decade_label))


SUPERSCRIPT = str.maketrans("-0123456789", "\u207b\u2070\u00b9\u00b2\u00b3\u2074\u2075\u2076\u2077\u2078\u2079")


def decade_label(v: float, _pos=None) -> str:
    """``-10⁴`` for -1e4: plain text with superscript digits, not mathtext ($10^{4}$), which
    matplotlib parses again in every figure and draws at twice a plain label's cost."""
    if v == 0:
        return "0"
    return f"{'-' if v < 0 else ''}10{str(round(np.log10(abs(v)))).translate(SUPERSCRIPT)}"


def chi_scale(ax, chi) -> float | None:
    """A symlog axis for chi when it spans decades (its peak more than ten times the median of
    |chi|, and above 10): a chi that winds up to 1e21 would flatten every other agent's to a line
    at 0. Returns the linear threshold (None: a linear axis)."""
    a = np.abs(chi[np.isfinite(chi)])
    if not a.size:
        return None
    ref = max(1.0, float(np.median(a)))
    if not float(a.max()) > 10 * ref:
        return None
    ax.set_yscale("symlog", linthresh=ref)
    decade_ticks(ax, ref, chi, most=3)
    return ref


def spread_scale(ax, Y) -> str:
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
    decade_ticks(ax, med, Y, most=3)
    return " (symlog)"


def few_ticks(ax, x: int | None, y: int | None) -> None:
    """At most about ``x`` and ``y`` intervals between labelled ticks, only inside the axes' final
    limits, no minor ticks. Every tick is a label, a grid line and two marks that matplotlib
    builds, measures and draws on its own, and a locator's ticks past the limits are built too
    (ticks were half of a figure's drawing). A symlog axis keeps its decades (decade_ticks)."""
    from matplotlib.ticker import FixedLocator, MaxNLocator, NullLocator
    for axis, bins, (lo, hi) in ((ax.xaxis, x, ax.get_xlim()), (ax.yaxis, y, ax.get_ylim())):
        if bins is None:             # the axis' own ticks (none: an inset's time axis)
            continue
        if axis.get_scale() == "linear":
            lo, hi = min(lo, hi), max(lo, hi)
            ticks = MaxNLocator(nbins=bins, steps=[1, 2, 2.5, 5, 10], min_n_ticks=min(bins, 4)).tick_values(lo, hi)
            eps = 1e-9 * (hi - lo)
            axis.set_major_locator(FixedLocator([v for v in ticks if lo - eps <= v <= hi + eps]))
        axis.set_minor_locator(NullLocator())
    for axis in (ax.xaxis, ax.yaxis):
        if not axis.label.get_text():
            # An axis without a label: placed by hand, matplotlib skips placing it, for which it
            # builds and measures the axis' every tick label a second time on each draw.
            axis.set_label_coords(0.5, 0.5)
