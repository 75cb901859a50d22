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
    ax.yaxis.set_major_formatter(FuncFormatter(
        lambda v, _: "0" if v == 0 else f"{'-' if v < 0 else ''}$10^{{{round(np.log10(abs(v)))}}}$"))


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
