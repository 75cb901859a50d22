"""Numbers in console tables: huge ones in engineering notation, so that a column stays a column.

A ratio of 1e30 through ``{:10.4f}`` is a 36-character string that pushes every column after it
to the right; ``{:.4g}`` gives 1.235e+15, whose exponent a reader has to divide by three to read
as a unit prefix. Past :data:`HUGE` a cell is written m e+k with k a multiple of 3 and 1 <= |m| < 1000.
"""

from __future__ import annotations

import math

HUGE = 1e4      # from here on a cell is in engineering notation


def engineering(v: float, digits: int = 3) -> str:
    """``v`` as m e+k, k a multiple of 3 and 1 <= |m| < 1000, ``digits`` significant digits."""
    v = float(v)
    if not math.isfinite(v) or v == 0:
        return f"{v:g}"
    k = 3 * math.floor(math.log10(abs(v)) / 3)
    m = v / 10.0 ** k
    if abs(float(f"{m:.{digits}g}")) >= 1000:       # rounding carried into the next power of 1000
        k, m = k + 3, m / 1000
    return f"{float(f'{m:.{digits}g}'):g}e{k:+03d}"


def cell(v: float, spec: str) -> str:
    """``format(v, spec)`` for an ordinary value; a huge one (|v| >= HUGE) in engineering notation,
    right-aligned in the spec's width."""
    v = float(v)
    if not (math.isfinite(v) and abs(v) >= HUGE):
        return format(v, spec)
    width = "".join(ch for ch in spec.split(".")[0] if ch.isdigit())
    return engineering(v).rjust(int(width) if width else 0)
