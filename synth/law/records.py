"""The records a derivation hands off: the law of one agent (:class:`AgentLaw`) and of the
whole network (:class:`DerivedLaw`). Built by :func:`synth.law.backstepping.derive`, which
re-exports both."""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca

from synth.spec.model import Design


@dataclass(frozen=True)
class Symbols:
    """The raw inputs of the tracking law."""
    x: ca.SX
    yhat: ca.SX
    nu: ca.SX
    beta: ca.SX
    theta_hat: ca.SX
    chi: ca.SX
    t: ca.SX                # only the known gain b_i(x, t) reads it
    w: ca.SX = field(default_factory=lambda: ca.SX(0, 1))   # the family's extra states (Family.step_states)


@dataclass(frozen=True)
class TrackingLaw:
    """Every intermediate quantity of the backstepping recursion, as SX on ``Symbols``."""
    sym: Symbols
    zeta: ca.SX
    mu: ca.SX
    e: list
    alpha: list            # alpha_1..alpha_{n-1} (alpha_n is folded into ubar)
    omega: list
    tau: list
    ubar: ca.SX
    u: ca.SX
    chi_dot: ca.SX
    theta_hat_dot: ca.SX
    w_dot: ca.SX = field(default_factory=lambda: ca.SX(0, 1))
    w0: ca.SX = field(default_factory=lambda: ca.SX(0, 1))   # w at the start, in (t, x, yhat, theta_hat)


@dataclass(frozen=True)
class AgentLaw:
    """The derived law of one agent.

    Attributes
    ----------
    index : int
        0-based position of the agent in the spec.
    name : str
        The agent's name in the spec.
    n : int
        The system order.
    d : int
        The parameter dimension d_i.
    neighbors : tuple of int
        0-based indices of the in-neighbours, in the order ``y_nbr`` stacks them.
    weights : tuple of float
        The edge weights a_ij, in the order of ``neighbors``.
    b : float
        The pinning gain b_i (0 when the agent does not hear the leader).
    c : tuple of float
        The gains c_{i,1..n}.
    gamma : tuple of tuple of float
        The adaptation gain Gamma_i, d x d.
    filter : casadi.Function
        (t, yhat[n], y_nbr[m*n]) -> (nu, zbar, zeta_filter); y_nbr stacks the filter
        states of the in-neighbours in the order of ``neighbors``. Under ``leader: input``
        this is ``filter_kernel`` fed with the design's reference ``y0`` (what the simulator runs).
    control : casadi.Function
        (t, x[n], yhat[n], theta_hat[d], chi, nu) ->
        (u, ubar, chi_dot, theta_hat_dot[d], e[n], alpha[n-1], zeta_track).
    control_raw : casadi.Function
        The same law with beta^(0..n) as an input instead of t:
        (x, yhat, nu, beta[n+1], theta_hat, chi) -> the outputs of ``control``.
    filter_kernel : casadi.Function
        The filter the generated C prints: ``filter`` itself, or for ``y0_input`` agents
        (t, y0[n+1], yhat[n], y_nbr[m*n]) -> (nu, zbar, zeta_filter), y0 = y0, ..., y0^(n).
    y0_input : bool
        True when the agent is pinned and the spec says ``leader: input``.
    has_chi : bool
        The law has a Nussbaum gain (chi is a controller state). Without one, ``control``
        still takes chi (ignored) and returns chi_dot = 0, so every consumer has one signature.
    adapts : bool
        The law estimates theta; without (low-complexity) theta_hat' is 0 and ``synth eval``
        prints it empty.
    nw : int
        The length of the family's extra controller state ``w`` (``Family.step_states``; 0 for
        most families). When it is positive, ``control`` and ``control_raw`` take ``w[nw]`` as
        their last input and return ``w_dot[nw]`` as their last output.
    w0 : casadi.Function or None
        (t, x[n], yhat[n], theta_hat[d]) -> w[nw]: where the law starts w (None when nw = 0).
    """
    index: int
    name: str
    n: int
    d: int
    neighbors: tuple[int, ...]
    weights: tuple[float, ...]
    b: float
    c: tuple[float, ...]
    gamma: tuple[tuple[float, ...], ...]
    filter: ca.Function
    control: ca.Function
    control_raw: ca.Function
    filter_kernel: ca.Function
    y0_input: bool
    has_chi: bool = True
    adapts: bool = True
    nw: int = 0
    w0: ca.Function | None = None


@dataclass(frozen=True)
class DerivedLaw:
    """The whole network's law at order n: the hand-off to code generation.

    Agents may share Function objects (kernels): compare ``AgentLaw.control.name()``.

    Attributes
    ----------
    design : Design
        The spec at the order the law was derived for.
    agents : tuple of AgentLaw
        The law of every agent, in the spec's order.
    """
    design: Design
    agents: tuple[AgentLaw, ...]

    @property
    def n(self) -> int:
        return self.design.n
