"""The Agg canvas that a run's figures are drawn on, and their PNG bytes.

Imported when the first figure is made (matplotlib is not imported by a run without figures).
No pyplot: a figure here is drawn once, saved and dropped, and needs no figure manager (pyplot's
import is 0.01 to 0.04 s more of a worker's start).

matplotlib's Agg renderer keeps its mathtext layouts per renderer, and every figure has its own
renderer: each figure parsed every label again (about 5 ms each, 16 in the controller figure).
Here the canvases of one process share one parser, so that a case's figures reuse the layouts
of the case before (the same labels); its cache is keyed by the text, the font and the dpi.
"""

from __future__ import annotations

import io
import os

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.mathtext import MathTextParser

_MATHTEXT = MathTextParser("path")       # what RendererAgg makes for itself


def _fresh_parser() -> None:
    """A forked process starts with a parser of its own. The parser's cache holds the parent's
    font objects, whose files the two processes would read through one shared file offset
    (matplotlib clears its own font cache in a forked child for the same reason): a figure
    drawn in the parent beside a worker failed with FreeType's "invalid outline"."""
    global _MATHTEXT
    _MATHTEXT = MathTextParser("path")


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_fresh_parser)


class Canvas(FigureCanvasAgg):
    """FigureCanvasAgg whose renderers share one mathtext parser (see the module's note)."""

    def get_renderer(self):
        renderer = super().get_renderer()
        renderer.mathtext_parser = _MATHTEXT       # looked up now: a forked child has its own
        return renderer


def new_figure(figsize) -> Figure:
    """A figure of ``figsize`` inches on its own :class:`Canvas`."""
    fig = Figure(figsize=figsize)
    Canvas(fig)
    return fig


def save_png(fig: Figure, target, dpi: float) -> None:
    """``fig`` as a PNG at ``dpi`` into ``target`` (a path or a binary file). zlib's level 1: the
    default level 6 took 0.02 to 0.05 s more a figure, for files 8 % smaller (138 KB, not 150)."""
    fig.savefig(target, dpi=dpi, format="png", pil_kwargs={"compress_level": 1})


def png_bytes(fig: Figure, dpi: float) -> bytes:
    """The PNG of ``fig`` at ``dpi`` (the bytes that :func:`save_png` writes)."""
    buf = io.BytesIO()
    save_png(fig, buf, dpi)
    return buf.getvalue()


def warm() -> None:
    """What every process pays on its first figure, paid now (a figure worker, while the first
    case integrates): the mathtext grammar, and the fonts of plain and of math text."""
    fig = new_figure((1, 1))
    fig.text(0.5, 0.5, "t [s] $\\hat y_i$")
    fig.canvas.draw()
