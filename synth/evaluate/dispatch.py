"""The law of one agent at one point, as the JSON record that ``synth eval`` prints.

The record has exactly the keys of :data:`KEYS`. Status semantics match the generated C
(:mod:`synth.status` states them once): when the status is not ``ok`` the law's outputs are
zero (finite and documented) and only the diagnostics zbar, zeta_filter and zeta_track carry
values (zero when they are not finite themselves).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

import numpy as np

from synth import status
from synth.errors import SpecError
from synth.evaluate.c_backend import evaluate_c
from synth.evaluate.point import Point
from synth.evaluate.record import record
from synth.law.backstepping import AgentLaw, DerivedLaw, reference_function
from synth.law.sympy_law import derive_sympy_agent

BACKENDS = ("casadi", "sympy", "c")


class AgentBackend(Protocol):
    """What a backend offers for one agent: the CasADi Functions' signatures."""

    def filter(self, t: float, yhat: Sequence[float], y_nbr: Sequence[float]) -> Sequence[Any]: ...

    def control(self, t: float, x: Sequence[float], yhat: Sequence[float], theta_hat: Sequence[float],
                chi: float, nu: float, *w: Sequence[float]) -> Sequence[Any]: ...


def _flat(v: Any) -> list[float]:
    return [float(x) for x in np.asarray(v, dtype=float).ravel()]


def evaluate_with(backend: AgentBackend, law: AgentLaw, point: Point, *,
                  u_max: float | None = None) -> dict[str, Any]:
    """Evaluate filter then control with ``backend`` and apply the status rules and the
    actuator limit ``|u| <= u_max`` (the design's; None: none), as the generated C does."""
    n, d = law.n, law.d
    kinds: dict[str, Any] = dict(has_chi=law.has_chi, adapts=law.adapts, nw=law.nw)
    if not status.all_finite(point.t, point.yhat, point.y_nbr, point.y0 or ()):
        return record(status.NONFINITE_INPUT, n, d, **kinds)
    with np.errstate(all="ignore"):
        nu, zbar, zf = (float(_flat(v)[0]) for v in backend.filter(point.t, point.yhat, point.y_nbr))
    if not status.all_finite(point.x, point.theta_hat, point.chi if law.has_chi else 0.0, point.w):
        # As in the C: the filter's diagnostics survive a bad control input.
        return record(status.NONFINITE_INPUT, n, d, zbar=zbar, zeta_filter=zf, **kinds)
    fstatus = status.law_status(zf, nu, zbar)
    with np.errstate(all="ignore"):
        res = backend.control(point.t, point.x, point.yhat, point.theta_hat, point.chi,
                              nu if fstatus == status.OK else 0.0, *((point.w,) if law.nw else ()))
    u, ubar, chi_dot, thd, e, alpha, zt = res[:7]
    zt = _flat(zt)[0]
    outs: dict[str, Any] = dict(nu=nu, u=_flat(u)[0], ubar=_flat(ubar)[0], chi_dot=_flat(chi_dot)[0],
                theta_hat_dot=_flat(thd), e=_flat(e), alpha=_flat(alpha))
    if law.nw:
        outs["w_dot"] = _flat(res[7])
    cstatus = status.law_status(zt, *(outs[k] for k in ("u", "ubar", "chi_dot", "theta_hat_dot", "e", "alpha")),
                                outs.get("w_dot", ()))
    code = status.combine((fstatus, cstatus))
    outs["u_command"] = outs["u"]
    outs["u"] = status.saturate(outs["u"], u_max)
    return record(code, n, d, zbar=zbar, zeta_filter=zf, zeta_track=zt, limited=u_max is not None, **kinds,
                  **outs)


class _CasadiBackend:
    def __init__(self, law: AgentLaw, y0: Sequence[float] | None = None) -> None:
        self.law = law
        self.y0 = y0

    def filter(self, t, yhat, y_nbr):
        if self.y0 is not None:     # `leader: input`: the kernel the C prints, fed the point's y0
            return self.law.filter_kernel(t, list(self.y0), list(yhat), list(y_nbr))
        return self.law.filter(t, list(yhat), list(y_nbr))

    def control(self, t, x, yhat, theta_hat, chi, nu, *w):
        return self.law.control(t, list(x), list(yhat), list(theta_hat), chi, nu, *(list(v) for v in w))


class _FedSympy:
    """The SymPy law of a `leader: input` agent, fed the point's reference."""

    def __init__(self, impl: Any, y0: Sequence[float]) -> None:
        self.impl = impl
        self.y0 = y0

    def filter(self, t, yhat, y_nbr):
        return self.impl.filter_y0(t, self.y0, yhat, y_nbr)

    def control(self, t, x, yhat, theta_hat, chi, nu, *w):
        return self.impl.control(t, x, yhat, theta_hat, chi, nu, *w)


def point_reference(law: DerivedLaw, agent: AgentLaw, point: Point) -> tuple[float, ...] | None:
    """The y0..y0^(n) an agent pinned under `leader: input` is fed at ``point``: the point's
    ``y0``, else the spec's simulation reference at t; None for every other agent."""
    if not agent.y0_input:
        return None
    if point.y0 is not None:
        return point.y0
    if law.design.simulation is None:
        raise SpecError(f"agent {agent.index + 1} is pinned under `leader: input` and the spec has no "
                        "simulation.reference; give the reference in the point as \"y0\": "
                        f"[y0, y0', ..., y0^({law.n})]", field="y0")
    return tuple(float(v) for v in np.asarray(reference_function(law.design)(point.t)).ravel())


def check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise SpecError(f"unknown backend {backend!r}; use one of {', '.join(BACKENDS)}", field="--backend")


def check_agent(agent: int, count: int) -> None:
    if not 1 <= agent <= count:
        raise SpecError(f"agent {agent} does not exist; use 1..{count}", field="--agent")


def evaluate(law: DerivedLaw, agent: int, point: Point, backend: str = "casadi") -> dict[str, Any]:
    """``synth eval``: the law of agent ``agent`` (1-based) at a checked ``point``.

    Parameters
    ----------
    law : DerivedLaw
        The derived law (derived once, by the caller).
    agent : int
        The 1-based agent index.
    point : Point
        The point, from :func:`synth.evaluate.point.load_point`.
    backend : {"casadi", "sympy", "c"}
        Who computes the law: the CasADi Functions, the independent SymPy derivation
        (n <= 3), or the generated C through its wrapper.

    Returns
    -------
    dict
        The record of :data:`KEYS`.
    """
    check_backend(backend)
    check_agent(agent, len(law.agents))
    a = law.agents[agent - 1]
    y0 = point_reference(law, a, point)
    if backend == "c":
        # The generated C decides its own status: the record is what firmware would see.
        return evaluate_c(law, agent, point, y0)
    impl: AgentBackend
    if backend == "casadi":
        impl = _CasadiBackend(a, y0)
    else:
        impl = derive_sympy_agent(law.design, agent - 1)
        if y0 is not None:
            impl = _FedSympy(impl, y0)
    return evaluate_with(impl, a, point, u_max=law.design.u_max_of(agent - 1))
