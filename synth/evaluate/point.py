"""The evaluation point of ``synth eval``: read, checked against one agent's sizes.

A point is ``{"t", "x": [n], "yhat": [n], "neighbors": {"<1-based j>": [n]},
"theta_hat": [d], "chi"}``, plus ``"w": [nw]`` (the law's own states, for a family that has them;
without it they start where the simulator starts them) and ``"y0": [n+1]`` (y0, y0', ..., y0^(n)
at t) for an agent pinned under ``leader: input``; without it the spec's ``simulation.reference`` at t is fed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from synth.errors import SpecError
from synth.evaluate.jsonio import Refused, read_json
from synth.law.backstepping import AgentLaw
from synth.spec.model import MAX_MAGNITUDE


@dataclass(frozen=True)
class Point:
    """A validated evaluation point for one agent."""
    t: float
    x: tuple[float, ...]
    yhat: tuple[float, ...]
    y_nbr: tuple[float, ...]     # in-neighbour states stacked in AgentLaw.neighbors order
    theta_hat: tuple[float, ...]
    chi: float
    y0: tuple[float, ...] | None = None   # the reference at t, for `leader: input` agents
    w: tuple[float, ...] = ()             # the family's extra states (AgentLaw.nw entries)


def _start_of_w(law: AgentLaw, t: float, x, yhat, theta_hat) -> tuple[float, ...]:
    """A law's own states where the point gives none: where the simulator starts them."""
    if law.w0 is None:
        return ()
    with np.errstate(all="ignore"):
        return tuple(float(v) for v in np.asarray(law.w0(t, list(x), list(yhat), list(theta_hat))).ravel())


def load_point(source: str | Path | dict, law: AgentLaw, where: str = "point") -> Point:
    """Check a point against the agent's sizes; errors name the field."""
    # Size, depth and number literals are bounded by the reader (the file is untrusted).
    p = source if isinstance(source, dict) else read_json(source, where=str(where))
    if not isinstance(p, dict):
        raise SpecError("the point must be a JSON object", path=where)
    allowed = ({"t", "x", "yhat", "neighbors", "theta_hat", "chi"} | ({"y0"} if law.y0_input else set())
               | ({"w"} if law.nw else set()))
    for key in p:
        if key not in allowed:
            raise SpecError(f"unknown key; expected {', '.join(sorted(allowed))}", path=where, field=key)

    def num(v: Any, field: str) -> float:
        if isinstance(v, Refused):
            raise SpecError(f"{v.why}; give a finite number of magnitude at most {MAX_MAGNITUDE:g}",
                            path=where, field=field)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise SpecError(f"expected a number, got {type(v).__name__}", path=where, field=field)
        # NaN and inf pass (from a dict only; a file cannot hold them): they are what the
        # nonfinite_input status is for. A finite number is bounded as in a spec.
        if (isinstance(v, int) or math.isfinite(v)) and abs(v) > MAX_MAGNITUDE:
            raise SpecError(f"magnitude {float(min(abs(v), 1e308)):.3g} is too large; give a number "
                            f"of magnitude at most {MAX_MAGNITUDE:g}", path=where, field=field)
        return float(v)

    def vec(v: Any, field: str, length: int) -> tuple[float, ...]:
        if length == 1 and isinstance(v, (int, float, Refused)) and not isinstance(v, bool):
            v = [v]
        if not isinstance(v, list) or len(v) != length:
            raise SpecError(f"expected a list of {length} numbers", path=where, field=field)
        return tuple(num(x, f"{field}[{i}]") for i, x in enumerate(v))

    # A law without a Nussbaum gain ignores chi: the same point serves every family.
    for key in ("t", "x", "yhat", "theta_hat") + (("chi",) if law.has_chi else ()):
        if key not in p:
            raise SpecError("is missing", path=where, field=key)
    n = law.n
    nb = p.get("neighbors", {})
    if not isinstance(nb, dict):
        raise SpecError("expected an object mapping 1-based agent indices to filter states",
                        path=where, field="neighbors")
    wanted = {str(j + 1) for j in law.neighbors}
    for key in nb:
        if key not in wanted:
            raise SpecError(f"agent {key} is not an in-neighbour of agent {law.index + 1}; expected "
                            f"{sorted(wanted) or 'none'}", path=where, field=f"neighbors.{key}")
    y_nbr: list[float] = []
    for j in law.neighbors:
        key = str(j + 1)
        if key not in nb:
            raise SpecError(f"the filter states of in-neighbour {key} are missing", path=where,
                            field=f"neighbors.{key}")
        y_nbr.extend(vec(nb[key], f"neighbors.{key}", n))
    y0 = vec(p["y0"], "y0", n + 1) if "y0" in p else None
    t, x, yhat, theta_hat = num(p["t"], "t"), vec(p["x"], "x", n), vec(p["yhat"], "yhat", n), vec(
        p["theta_hat"], "theta_hat", law.d)
    w = vec(p["w"], "w", law.nw) if "w" in p else _start_of_w(law, t, x, yhat, theta_hat)
    return Point(t=t, x=x, yhat=yhat, y_nbr=tuple(y_nbr), theta_hat=theta_hat, chi=num(p.get("chi", 0.0), "chi"),
                 y0=y0, w=w)
