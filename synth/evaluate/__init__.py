"""``synth eval``: one agent's law at one point, by the CasADi, SymPy or C backend."""

from synth.evaluate.dispatch import KEYS, Point, evaluate, load_point

__all__ = ["KEYS", "Point", "evaluate", "load_point"]
