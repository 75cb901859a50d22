"""The controller figure's u axis (symlog) stays readable when u spans many decades."""

from __future__ import annotations

import numpy as np

from synth.simulate.figures import _decade_ticks, _plt


def _ticks(low: float, high: float, lin: float, most: int) -> tuple[list[float], list[str], int]:
    plt = _plt()
    fig, ax = plt.subplots()
    u = np.linspace(low, high, 1001)[:, None]
    ax.plot(u)
    ax.set_yscale("symlog", linthresh=lin)
    _decade_ticks(ax, lin, u, most=most)
    fig.canvas.draw()
    ticks = [float(v) for v in ax.get_yticks()]
    labels = [tick.get_text() for tick in ax.get_yticklabels()]
    minors = len(ax.yaxis.get_minorticklocs())
    plt.close(fig)
    return ticks, labels, minors


def test_u_axis_of_the_paper_case1_span() -> None:
    # case 1 of the paper: u from -1e10 to 1e7, linthresh about 1: matplotlib's own locator
    # labels all 21 decades with minor ticks between them
    ticks, labels, minors = _ticks(-1.1e10, 7e6, 1.0, most=4)
    assert 0.0 in ticks and len(ticks) <= 2 * 4 + 1
    assert minors == 0
    assert labels[-1] == "10\u00b9\u2070" and labels[0].startswith("-")        # 10 to the 10th
    assert all(np.isclose(abs(v), 10.0 ** round(np.log10(abs(v)))) for v in ticks if v)


def test_u_axis_of_a_gentle_run() -> None:
    # |u| below 10 linthresh 1: 0 and +-1, +-10 at most
    ticks, _, _ = _ticks(-3.0, 8.0, 1.0, most=4)
    assert set(ticks) <= {-10.0, -1.0, 0.0, 1.0, 10.0} and 0.0 in ticks
