"""The spec's records: the frozen dataclasses a spec becomes, and the limits every spec obeys.

Split out of :mod:`synth.spec.model` (which re-exports every name) so the parser, the graph
checks and the order-dependent resolution can share them without importing each other.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from synth.spec import expr as ex
from synth.spec.proof_box import DEFAULT_BOX, ProofBox

DEFAULT_NUSSBAUM = "exp(chi**2)*sin(pi*chi/2)"
MAX_ORDER = 12
MAX_AGENTS = 5000
MAX_DIM = 32
MAX_MAGNITUDE = 1e12        # any number in a spec; larger ones are typos, not designs
MIN_FUNNEL = 1e-9           # pinf; a narrower funnel stalls the solver (5e-324 was a hang)
MIN_HORIZON = 1e-6          # simulation.horizon, s; the output grid is horizon/2000


# ----------------------------------------------------------------------------- records

@dataclass(frozen=True)
class Performance:
    """A performance function p(t) = (p0 - pinf) exp(-iota t) + pinf."""
    p0: float
    pinf: float

    def value(self, t: float, iota: float, derivative: int = 0) -> float:
        return (self.p0 - self.pinf) * (-iota) ** derivative * math.exp(-iota * t) + (
            self.pinf if derivative == 0 else 0.0)


# The funnel of a low-complexity step k >= 2 the spec does not give (law.funnels).
DEFAULT_STEP_FUNNEL = Performance(10.0, 1.0)


@dataclass(frozen=True)
class AgentSim:
    """One agent's simulation data: true theta and initial conditions."""
    theta: tuple[float, ...]
    x0: tuple[float, ...]
    yhat0: tuple[float, ...]
    theta_hat0: tuple[float, ...]
    chi0: float


@dataclass(frozen=True)
class Case:
    """A simulation case: the true control gain g_i(x, t) of every agent."""
    name: str
    g: tuple[ex.Expr, ...]
    g_source: tuple[str, ...]


@dataclass(frozen=True)
class Simulation:
    horizon: float
    agents: tuple[AgentSim, ...]
    cases: tuple[Case, ...]
    # simulation.network: a synth.network.model.NetworkModel (typed loosely: records sit below it)
    network: Any = None


@dataclass(frozen=True)
class Agent:
    """Agent i of a design at fixed order n.

    phi[k-1] is the regressor phi_{i,k}(x_1..x_k), d expressions; c[k-1] is c_{i,k};
    gamma is Gamma_i (d x d, positive definite); filter_c is the filter gain c_i;
    neighbors lists the in-neighbours (j, a_ij) by 0-based index; b is b_i;
    gain is the nominal control gain b_i(x, t) of the known-gain law families (None when the
    spec gives no ``gain:``), gain_source its text. u_max is the agent's own actuator limit
    (``agents[i].u_max``; None: the spec's global ``u_max`` applies, see :meth:`Design.u_max_of`).
    """
    index: int
    name: str
    d: int
    phi: tuple[tuple[ex.Expr, ...], ...]
    phi_source: tuple[tuple[str, ...], ...]
    c: tuple[float, ...]
    gamma: tuple[tuple[float, ...], ...]
    filter_c: float
    neighbors: tuple[tuple[int, float], ...]
    b: float
    gain: ex.Expr | None = None
    gain_source: str = ""
    u_max: float | None = None


@dataclass(frozen=True)
class Design:
    """A spec at one order n: everything the derivation and the simulator need.

    Attributes
    ----------
    name : str
        The plant name, a C identifier: the prefix of every generated symbol.
    source : str
        The spec's file name without directories, for file headers.
    digest : str
        The sha256 of the spec file's bytes.
    n : int
        The system order.
    agents : tuple of Agent
        Every agent, with its regressors, gains, neighbours and pinning at order n.
    y0 : Expr
        The leader trajectory y0(t), parsed. With ``leader: input`` it is the simulation's
        ``reference`` (the y0(t) the simulator, ``synth eval`` and the wrapper feed in), or
        the constant 0 when the spec has no ``simulation.reference``.
    y0_source : str
        The leader trajectory as written in the spec (the reference with ``leader: input``).
    rho : Performance
        The filter funnel rho(t).
    beta2 : Performance
        The tracking funnel beta_2(t).
    iota : float
        The decay rate of both funnels.
    lam : float
        The filter pole lambda.
    nussbaum : Expr
        The Nussbaum function N(chi), parsed.
    nussbaum_source : str
        The Nussbaum function as written in the spec.
    u_max : float or None
        The global actuator limit |u| <= u_max, or None for no limit. An agent's own
        ``agents[i].u_max`` overrides it (:meth:`u_max_of`, :attr:`u_limits`).
    simulation : Simulation or None
        The spec's ``simulation:`` section, checked at order n, or None.
    leader_input : bool
        True for ``leader: input``: the pinned agents' filter and step take y0, y0', ...,
        y0^(n) as an argument instead of computing them from ``y0``.
    filter_law : str
        ``"proof"`` (default): nu_i = -(c_i/rho) M_i O_i, the form eqs. (9) and (12) use and
        Theorem 1 covers; ``"printed"``: nu_i = -(c_i/rho) O_i / M_i, eq. (7) as printed.
    law : str
        The tracking-law family (``law:`` in the spec; :mod:`synth.families`), ``"paper"``
        by default.
    law_params : tuple of (str, float)
        The family's parameters, sorted by name (defaults filled in).
    law_saturation : str
        The law's saturation strategy (``law: {family: F, saturation: S}``; ``auxiliary`` or
        ``smooth``, :mod:`synth.families.saturation`), "" for none. It needs ``u_max``.
    law_funnels : tuple of Performance
        The funnels rho_k(t) of a family that takes them (low-complexity): n of them, step 1
        first (default: beta2 for step 1, :data:`DEFAULT_STEP_FUNNEL` for the others); else empty.
    proof : ProofBox
        The spec's ``proof:`` box, defaults filled in: the inputs over which ``synth --proof eva``
        proves step() free of run-time errors (:mod:`synth.spec.proof`).
    """
    name: str
    source: str                 # spec file name (no directories), for file headers
    digest: str                 # sha256 of the spec bytes
    n: int
    agents: tuple[Agent, ...]
    y0: ex.Expr
    y0_source: str
    rho: Performance
    beta2: Performance
    iota: float
    lam: float
    nussbaum: ex.Expr
    nussbaum_source: str
    u_max: float | None
    simulation: Simulation | None
    leader_input: bool = False
    filter_law: str = "proof"   # FILTER_LAWS; a default so that hand-built Designs keep working
    law: str = "paper"
    law_params: tuple[tuple[str, float], ...] = ()
    law_funnels: tuple[Performance, ...] = ()
    law_saturation: str = ""    # the saturation strategy (synth.families.saturation), "" for none
    proof: ProofBox = DEFAULT_BOX   # `proof:`, the box of synth --proof eva (synth.spec.proof)

    @property
    def N(self) -> int:
        return len(self.agents)

    def u_max_of(self, i: int) -> float | None:
        """Agent i's actuator limit: its own ``agents[i].u_max``, else the global ``u_max``
        (None: no limit). Every loop, the C and the wrapper apply this one value."""
        own = self.agents[i].u_max
        return own if own is not None else self.u_max

    @property
    def u_limits(self) -> tuple[float | None, ...]:
        """Every agent's actuator limit (:meth:`u_max_of`), in network order."""
        return tuple(self.u_max_of(i) for i in range(len(self.agents)))

    @property
    def has_u_max(self) -> bool:
        """Whether any agent has an actuator limit."""
        return any(v is not None for v in self.u_limits)



@dataclass(frozen=True)
class RawAgent:
    name: str
    d: int
    phi: dict                   # int | "k" -> tuple[ParsedExpr, ...]
    phi_line: int | None
    c: tuple[float, ...]        # length 1 (applies to all k) or n
    c_line: int | None
    gamma: tuple[tuple[float, ...], ...]
    filter_c: float
    gain: ex.ParsedExpr | None = None
    u_max: float | None = None          # agents[i].u_max: the agent's own actuator limit
    gain_line: int | None = None
