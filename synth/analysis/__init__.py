"""Analysis of a design: the guaranteed bounds of Proposition 1 (:mod:`synth.analysis.bounds`)
and the Markdown report of the derived law (:mod:`synth.analysis.report`)."""

from synth.analysis.bounds import Bounds, format_bounds, guaranteed_bounds
from synth.analysis.report import render_report, write_report

__all__ = ["Bounds", "format_bounds", "guaranteed_bounds", "render_report", "write_report"]
