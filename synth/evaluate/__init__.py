"""``synth eval``: one agent's law at one point, by the CasADi, SymPy or C backend."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from synth.evaluate import dispatch as _dispatch
from synth.evaluate.point import Point, load_point
from synth.evaluate.record import KEYS
from synth.law.backstepping import derive
from synth.spec.checks import choose_agent
from synth.spec.model import Design, PlantSpec, as_design

__all__ = ["KEYS", "Point", "evaluate", "load_point"]


def evaluate(plant: str | Path | PlantSpec | Design, agent: int | str, point: str | Path | dict, *,
             order: int | None = None, backend: str = "casadi") -> dict[str, Any]:
    """``synth eval``: the law of agent ``agent`` (its name, or its 1-based number) at ``point``.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    agent : int or str
        The agent: its name, or its 1-based number (an int or a string of digits).
    point : str, Path or dict
        A POINT.json file or its content (see the README).
    order : int, optional
        The system order n, when the spec leaves it open.
    backend : {"casadi", "sympy", "c"}
        Who computes the law: CasADi (the default), the independent SymPy derivation
        (n <= 3), or the generated C through its wrapper.

    Returns
    -------
    dict
        The record of :data:`KEYS`; ``status`` is a lowercase status name.
    """
    _dispatch.check_backend(backend)
    design = as_design(plant, order)
    agent = choose_agent([a.name for a in design.agents], agent, "--agent", design.source)
    law = derive(design)
    where = str(point) if not isinstance(point, dict) else "point"
    pt = load_point(point, law.agents[agent - 1], where=where)
    return _dispatch.evaluate(law, agent, pt, backend=backend)
