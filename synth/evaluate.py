"""The law of one agent at one point, as the JSON record that ``synth eval`` prints.

A point is ``{"t", "x": [n], "yhat": [n], "neighbors": {"<1-based j>": [n]},
"theta_hat": [d], "chi"}``. The record has exactly the keys of :data:`KEYS`. Status
semantics match the generated C: when the status is not ``ok`` the law's outputs are
zero (finite and documented) and only the diagnostics zbar, zeta_filter and
zeta_track carry values (zero when they are not finite themselves).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, Sequence

import numpy as np

from . import status
from .derive import AgentLaw, derive, saturate
from .errors import SpecError
from .jsonio import Refused, read_json
from .spec import MAX_MAGNITUDE, Design, PlantSpec, as_design

KEYS = ("nu", "u", "ubar", "chi_dot", "theta_hat_dot", "e", "alpha", "zbar", "zeta_filter",
        "zeta_track", "status")
STATUS_OK = status.NAMES[status.OK]
STATUS_PERFORMANCE = status.NAMES[status.PERFORMANCE_VIOLATED]
STATUS_NONFINITE_INPUT = status.NAMES[status.NONFINITE_INPUT]
STATUS_NONFINITE_OUTPUT = status.NAMES[status.NONFINITE_OUTPUT]
BACKENDS = ("casadi", "sympy", "c")


@dataclass(frozen=True)
class Point:
    """A validated evaluation point for one agent."""
    t: float
    x: tuple[float, ...]
    yhat: tuple[float, ...]
    y_nbr: tuple[float, ...]     # in-neighbour states stacked in AgentLaw.neighbors order
    theta_hat: tuple[float, ...]
    chi: float


class AgentBackend(Protocol):
    """What a backend offers for one agent: the CasADi Functions' signatures."""

    def filter(self, t: float, yhat: Sequence[float], y_nbr: Sequence[float]) -> Sequence[Any]: ...

    def control(self, t: float, x: Sequence[float], yhat: Sequence[float], theta_hat: Sequence[float],
                chi: float, nu: float) -> Sequence[Any]: ...


def load_point(source: str | Path | dict, law: AgentLaw, where: str = "point") -> Point:
    """Check a point against the agent's sizes; errors name the field."""
    if not isinstance(source, dict):
        # Size, depth and number literals are bounded by the reader (the file is untrusted).
        source = read_json(source, where=str(where))
    p = source
    if not isinstance(p, dict):
        raise SpecError("the point must be a JSON object", path=where)
    allowed = {"t", "x", "yhat", "neighbors", "theta_hat", "chi"}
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

    for key in ("t", "x", "yhat", "theta_hat", "chi"):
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
    return Point(t=num(p["t"], "t"), x=vec(p["x"], "x", n), yhat=vec(p["yhat"], "yhat", n),
                 y_nbr=tuple(y_nbr), theta_hat=vec(p["theta_hat"], "theta_hat", law.d), chi=num(p["chi"], "chi"))


def _flat(v: Any) -> list[float]:
    return [float(x) for x in np.asarray(v, dtype=float).ravel()]


def _finite(*values: Any) -> bool:
    return all(math.isfinite(v) for val in values for v in _flat(val))


def evaluate_with(backend: AgentBackend, law: AgentLaw, point: Point, *,
                  u_max: float | None = None) -> dict[str, Any]:
    """Evaluate filter then control with ``backend`` and apply the status rules and the
    actuator limit ``|u| <= u_max`` (the design's; None: none), as the generated C does."""
    n, d = law.n, law.d
    zero = {"nu": 0.0, "u": 0.0, "ubar": 0.0, "chi_dot": 0.0, "theta_hat_dot": [0.0] * d,
            "e": [0.0] * n, "alpha": [0.0] * (n - 1)}

    def record(status: str, zbar: float = 0.0, zf: float = 0.0, zt: float = 0.0, **law_out: Any):
        out = dict(zero)
        out.update(law_out)
        clean = lambda v: v if math.isfinite(v) else 0.0  # noqa: E731
        out.update(zbar=clean(zbar), zeta_filter=clean(zf), zeta_track=clean(zt), status=status)
        return {k: out[k] for k in KEYS}

    filter_inputs_ok = _finite(point.t, point.yhat, point.y_nbr)
    with np.errstate(all="ignore"):
        if filter_inputs_ok:
            nu, zbar, zf = (float(_flat(v)[0]) for v in backend.filter(point.t, point.yhat, point.y_nbr))
    if not (filter_inputs_ok and _finite(point.x, point.theta_hat, point.chi)):
        # As in the C: the filter's diagnostics survive a bad control input.
        return record(STATUS_NONFINITE_INPUT, *((zbar, zf) if filter_inputs_ok else ()))
    with np.errstate(all="ignore"):
        res = backend.control(point.t, point.x, point.yhat, point.theta_hat, point.chi,
                              nu if math.isfinite(nu) else 0.0)
    u, ubar, chi_dot, thd, e, alpha, zt = res
    zt = _flat(zt)[0]
    if not (abs(zf) < 1 and abs(zt) < 1):
        return record(STATUS_PERFORMANCE, zbar, zf, zt)
    outs = dict(nu=nu, u=_flat(u)[0], ubar=_flat(ubar)[0], chi_dot=_flat(chi_dot)[0],
                theta_hat_dot=_flat(thd), e=_flat(e), alpha=_flat(alpha))
    if not _finite(*outs.values(), zbar):
        return record(STATUS_NONFINITE_OUTPUT, zbar, zf, zt)
    outs["u"] = saturate(outs["u"], u_max)
    return record(STATUS_OK, zbar, zf, zt, **outs)


class _CasadiBackend:
    def __init__(self, law: AgentLaw) -> None:
        self.law = law

    def filter(self, t, yhat, y_nbr):
        return self.law.filter(t, list(yhat), list(y_nbr))

    def control(self, t, x, yhat, theta_hat, chi, nu):
        return self.law.control(t, list(x), list(yhat), list(theta_hat), chi, nu)


def evaluate(spec: PlantSpec | Design, agent: int, point: str | Path | dict, *, order: int | None = None,
             backend: str = "casadi") -> dict[str, Any]:
    """``synth eval``: the law of agent ``agent`` (1-based) at ``point``."""
    design = as_design(spec, order)
    if backend not in BACKENDS:
        raise SpecError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}", field="--backend")
    if not 1 <= agent <= design.N:
        raise SpecError(f"agent {agent} does not exist; use 1..{design.N}", field="--agent")
    if backend == "c":
        # The generated C decides its own status: the record is what firmware would see.
        from .backends.c.evaluate import evaluate_c
        return evaluate_c(design, None, agent, point)
    law = derive(design)
    a = law.agents[agent - 1]
    pt = load_point(point, a, where=str(point) if not isinstance(point, dict) else "point")
    if backend == "casadi":
        impl: AgentBackend = _CasadiBackend(a)
    else:
        from .sympy_law import derive_sympy_agent
        impl = derive_sympy_agent(design, agent - 1)
    return evaluate_with(impl, a, pt, u_max=design.u_max)

