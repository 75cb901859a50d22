"""Fixing the order n: :class:`PlantSpec`, its :meth:`~PlantSpec.at_order`, the ``simulation:``
section and the initial-funnel checks of Theorems 1-2.

PlantSpec lives here, not in :mod:`synth.spec.records`, because ``at_order`` calls the
resolution below; the simulation section is read here too because it is checked only at a
fixed order and needs the spec (a separate module would import this one and be imported by it).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb
from pathlib import Path
from typing import Any

import numpy as np

from synth import families
from synth.spec import expr as ex
from synth.spec import probe
from synth.spec.checks import C_IDENT, X_NAME, Ctx, check_order, check_strict_feedback, states_upto
from synth.spec.fields import SECTIONS
from synth.spec.gain_check import check_gain_points
from synth.spec.network import parse_network
from synth.spec.proof_box import DEFAULT_BOX, ProofBox
from synth.spec.records import (
    DEFAULT_STEP_FUNNEL,
    MIN_HORIZON,
    Agent,
    AgentSim,
    Case,
    Design,
    Performance,
    RawAgent,
    Simulation,
)


@dataclass(frozen=True)
class PlantSpec:
    """A validated spec whose order may still be open (``order is None``).

    Use :meth:`at_order` to fix the order; the other stages take the resulting ``Design``.

    Attributes
    ----------
    path : str
        The spec file as given.
    name : str
        The plant name, a C identifier.
    digest : str
        The sha256 of the spec file's bytes.
    order : int or None
        The system order the spec fixes, or None when it is generic.
    agents : tuple
        The agents as parsed, before the order is fixed.
    neighbors : tuple
        Per agent, its in-neighbours as (0-based index, weight) pairs.
    b : tuple of float
        Per agent, its pinning gain b_i.
    y0 : ParsedExpr
        The leader trajectory y0(t).
    rho : Performance
        The filter funnel rho(t).
    beta2 : Performance
        The tracking funnel beta_2(t).
    iota : float
        The decay rate of both funnels.
    lam : float
        The filter pole lambda.
    nussbaum : ParsedExpr
        The Nussbaum function N(chi).
    u_max : float or None
        The actuator limit, or None for no limit.
    simulation : object
        The raw ``simulation:`` section, checked by :meth:`at_order`.
    sim_line : int or None
        The YAML line of the ``simulation:`` section, for messages.
    order_line : int or None
        The YAML line of ``order``, for messages.
    y0_line : int or None
        The YAML line of ``leader``, for messages.
    leader_input : bool
        True for ``leader: input`` (``y0`` is then the simulation's reference, or 0).
    filter_law : str
        ``"proof"`` or ``"printed"``: which form of the filter input nu_i (see Design).
    law : str
        The tracking-law family (see Design).
    law_params : tuple of (str, float)
        The family's parameters, defaults filled in.
    law_saturation : str
        The law's saturation strategy (``law: {family: F, saturation: S}``; ``auxiliary`` or
        ``smooth``, :mod:`synth.families.saturation`), "" for none. It needs ``u_max``.
    law_funnels : tuple of Performance
        The funnels a low-complexity law gives, step 1 first (as written; at most n).
    proof : ProofBox
        The ``proof:`` box of ``synth --proof eva``, defaults filled in.
    """
    path: str
    name: str
    digest: str
    order: int | None
    agents: tuple[RawAgent, ...]
    neighbors: tuple[tuple[tuple[int, float], ...], ...]
    b: tuple[float, ...]
    y0: ex.ParsedExpr
    rho: Performance
    beta2: Performance
    iota: float
    lam: float
    nussbaum: ex.ParsedExpr
    u_max: float | None
    simulation: Any             # raw simulation data, checked by at_order
    sim_line: int | None
    order_line: int | None = None
    y0_line: int | None = None
    leader_input: bool = False
    filter_law: str = "proof"
    law: str = "paper"
    law_params: tuple[tuple[str, float], ...] = ()
    law_funnels: tuple[Performance, ...] = ()
    law_saturation: str = ""    # the saturation strategy (synth.families.saturation), "" for none
    proof: ProofBox = DEFAULT_BOX   # `proof:` (synth.spec.proof)

    def at_order(self, order: int | None = None) -> Design:
        """Fix the order n and check everything that depends on it.

        Parameters
        ----------
        order : int, optional
            The system order n. Required when the spec leaves it open; when the spec fixes
            it, ``order`` must be None or the same number.

        Returns
        -------
        Design
            The spec at order n.

        Raises
        ------
        SpecError
            When the order is missing, below 1 or contradicts the spec, or when a check that
            depends on n fails (regressors, initial conditions inside the funnels).
        """
        return _resolve(self, order)

# ----------------------------------------------------------------------------- fixing n

# long: one pass over the agents checks every order-dependent field (phi per step, c, gain) and builds the Design
def _resolve(spec: PlantSpec, order: int | None) -> Design:
    ctx = Ctx(spec.path)
    if order is not None:
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
            raise ctx.error("--order", f"expected an integer order, got {order!r}", None)
        order = int(order)
        check_order(order, ctx, "--order", None)
        if spec.order is not None and order != spec.order:
            raise ctx.error("order", f"the spec fixes n = {spec.order} but --order {order} was given; "
                            f"drop --order (or pass --order {spec.order}) or change 'order' in the spec",
                            spec.order_line)
    n = order if order is not None else spec.order
    if n is None:
        raise ctx.error("order", "the spec leaves the order open (its regressors are generic in k); "
                        "pass --order N", None)

    agents = []
    for i, ra in enumerate(spec.agents):
        field = f"agents[{i}] ({ra.name})"
        phi, src = [], []
        for k in range(1, n + 1):
            items = ra.phi.get(k, ra.phi.get("k"))
            if items is None:
                raise ctx.error(f"{field}.phi", f"phi_{k} is missing; give step {k} or a generic 'k' entry",
                                ra.phi_line)
            trees = tuple(ex.substitute_k(p.tree, k) for p in items)
            for j, t in enumerate(trees):
                bad = ex.nonfinite_constant(t) if k not in ra.phi else None    # listed steps: checked at parse
                if bad is not None:
                    raise ctx.error(f"{field}.phi.k[{j}]", f"at step k = {k} the generic entry simplifies to the "
                                    f"constant {bad}; list phi_{k} explicitly or rewrite the entry", ra.phi_line)
                for sym in ex.free_symbols(t):
                    mt = X_NAME.match(sym)
                    if not mt or int(mt.group(1)) < 1:
                        raise ctx.error(f"{field}.phi.{'k' if k not in ra.phi else k}",
                                        f"at step k = {k} the regressor refers to a state below x1", ra.phi_line)
            check_strict_feedback(trees, k, f"{field}.phi.{'k' if k not in ra.phi else k}", ra.phi_line, ctx)
            phi.append(trees)
            src.append(tuple(p.source for p in items))
        if len(ra.c) not in (1, n):
            raise ctx.error(f"{field}.c", f"has {len(ra.c)} gains; give one number or n = {n}", ra.c_line)
        c = ra.c * n if len(ra.c) == 1 else ra.c
        if ra.gain is not None:
            for sym in ra.gain.symbols():
                mt = X_NAME.match(sym)
                if mt and int(mt.group(1)) > n:
                    raise ctx.error(f"{field}.gain", f"uses {sym}, but the plant has the states {states_upto(n)} "
                                    f"at n = {n}", None)
        agents.append(Agent(index=i, name=ra.name, d=ra.d, phi=tuple(phi), phi_source=tuple(src), c=c,
                            gamma=ra.gamma, filter_c=ra.filter_c, neighbors=spec.neighbors[i], b=spec.b[i],
                            gain=ra.gain.tree if ra.gain is not None else None,
                            gain_source=ra.gain.source if ra.gain is not None else "", u_max=ra.u_max))
    agents_t = tuple(agents)
    funnels: tuple[Performance, ...] = ()
    if families.get(spec.law).takes_funnels:
        # a generic spec may list more funnels than the order it is fixed at uses: the first n serve
        funnels = tuple(spec.law_funnels[:n]) + tuple(
            spec.beta2 if k == 0 else DEFAULT_STEP_FUNNEL for k in range(len(spec.law_funnels), n))
    y0d = _leader_at_zero(spec, n, ctx)
    sim = None
    if spec.simulation is not None:
        sim = _simulation(spec, agents_t, n, ctx, y0d)
        if funnels:
            _check_step_funnels(spec, agents_t, sim, funnels, ctx)
    family = families.get(spec.law)
    for i, (a, ra) in enumerate(zip(agents_t, spec.agents)):
        if family.reads_gain and a.gain is not None:
            starts = [sim.agents[i].x0] if sim is not None else []
            check_gain_points(ctx, f"agents[{i}] ({a.name}).gain", ra.gain_line, a.gain, n, starts, spec.law,
                              divides=family.needs_gain)
    return Design(name=spec.name, source=Path(spec.path).name, digest=spec.digest, n=n, agents=agents_t,
                  y0=spec.y0.tree, y0_source=spec.y0.source, rho=spec.rho, beta2=spec.beta2, iota=spec.iota,
                  lam=spec.lam, nussbaum=spec.nussbaum.tree, nussbaum_source=spec.nussbaum.source,
                  u_max=spec.u_max, simulation=sim, leader_input=spec.leader_input,
                  filter_law=spec.filter_law, law=spec.law, law_params=spec.law_params,
                  law_funnels=funnels, law_saturation=spec.law_saturation, proof=spec.proof)


def _simulation(spec: PlantSpec, agents: tuple[Agent, ...], n: int, ctx: Ctx,
                y0d: list[float] | None = None) -> Simulation:
    s = ctx.mapping(spec.simulation, "simulation", spec.sim_line)
    ctx.keys(s, "simulation", *SECTIONS["simulation"])
    if spec.leader_input and "reference" not in s:
        raise ctx.error("simulation.reference", "is missing; with `leader: input` the simulation needs the "
                        "reference it feeds in, e.g. reference: sin(t)", spec.sim_line)
    horizon = float(ctx.number(s.get("horizon", 20.0), "simulation.horizon", s.lines.get("horizon"),
                               positive=True))
    if horizon < MIN_HORIZON:
        raise ctx.error("simulation.horizon", f"horizon = {horizon:g} s is shorter than {MIN_HORIZON:g} s; "
                        "give the simulated time in seconds, such as 20", s.lines.get("horizon"))
    am = ctx.mapping(s["agents"], "simulation.agents", s.lines.get("agents"))
    names = [a.name for a in agents]
    for key in am:
        if key not in names:
            raise ctx.error(f"simulation.agents.{key}", f"{key!r} is not an agent name", am.lines.get(key))
    sims = []
    lines: dict[str, tuple[int | None, int | None]] = {}
    for a in agents:
        f = f"simulation.agents.{a.name}"
        if a.name not in am:
            raise ctx.error(f, "is missing; give theta and x0 for every agent", s.lines.get("agents"))
        m = ctx.mapping(am[a.name], f, am.lines.get(a.name))
        ctx.keys(m, f, *SECTIONS["agent_sim"])
        ln = m.lines.get
        lines[a.name] = (ln("yhat0", am.lines.get(a.name)), ln("x0", am.lines.get(a.name)))
        sims.append(AgentSim(
            theta=ctx.vector(m["theta"], f"{f}.theta", ln("theta"), length=a.d, hint=f"d = {a.d}"),
            x0=ctx.vector(m["x0"], f"{f}.x0", ln("x0"), length=n, hint=f"x1(0)..x{n}(0) at n = {n}"),
            yhat0=ctx.vector(m.get("yhat0", [0.0] * n), f"{f}.yhat0", ln("yhat0"), length=n,
                             hint=f"yhat(0) and its first {n - 1} derivatives at n = {n}"),
            theta_hat0=ctx.vector(m.get("theta_hat0", [0.0] * a.d), f"{f}.theta_hat0", ln("theta_hat0"),
                                  length=a.d, hint=f"d = {a.d}"),
            chi0=float(ctx.number(m.get("chi0", 0.0), f"{f}.chi0", ln("chi0")))))
    cm = ctx.mapping(s["cases"], "simulation.cases", s.lines.get("cases"))
    if not cm:
        raise ctx.error("simulation.cases", "give at least one case", s.lines.get("cases"))
    state_names = {f"x{j}" for j in range(1, n + 1)} | {"t"}
    cases = []
    for cname, cval in cm.items():
        f = f"simulation.cases.{cname}"
        if not isinstance(cname, str) or not C_IDENT.match(cname):
            raise ctx.error(f, "case names must be identifiers such as case1", cm.lines.get(cname))
        gm = ctx.mapping(cval, f, cm.lines.get(cname))
        ctx.keys(gm, f, set(names), set())
        g = tuple(ex.parse(gm[nm], allowed=lambda sym: sym in state_names, field=f"{f}.{nm}", path=ctx.path,
                           line=gm.lines.get(nm), expected=f"{states_upto(n)} and t") for nm in names)
        cases.append(Case(name=cname, g=tuple(p.tree for p in g), g_source=tuple(p.source for p in g)))
    network = None
    if "network" in s:
        network = parse_network(s["network"], path=ctx.path, field="simulation.network",
                                line=s.lines.get("network"), names=tuple(names),
                                in_neighbors=tuple(tuple(j for j, _w in a.neighbors) for a in agents),
                                pinned=tuple(a.b > 0 for a in agents), leader_input=spec.leader_input)
    sim = Simulation(horizon=horizon, agents=tuple(sims), cases=tuple(cases), network=network)
    _check_initial_funnels(spec, agents, sim, n, ctx, lines, y0d)
    return sim



def initial_z(design_agents: tuple[Agent, ...], yhat0: list[tuple[float, ...]], y0_derivs: list[float],
              n: int) -> list[list[float]]:
    """z_i^(m)(0), m = 0..n-1, for every agent (eq. 3 at t = 0)."""
    out = []
    for a in design_agents:
        zi = []
        for m in range(n):
            z = sum(w * (yhat0[a.index][m] - yhat0[j][m]) for j, w in a.neighbors)
            z += a.b * (yhat0[a.index][m] - y0_derivs[m])
            zi.append(z)
        out.append(zi)
    return out


def zbar_from_z(z: list[float], lam: float) -> float:
    """zbar = sum_k C(n-1,k) lambda^k z^(n-1-k) (eq. 4)."""
    n = len(z)
    return sum(comb(n - 1, k) * lam ** k * z[n - 1 - k] for k in range(n))


def _leader_at_zero(spec: PlantSpec, n: int, ctx: Ctx) -> list[float]:
    """y0^(m)(0) for m = 0..n-1; the filter of a pinned agent needs them finite.

    Computed in double precision on a size budget (synth.probe): SymPy's exact evalf and
    diff do not return on leaders such as exp(exp(exp(exp(exp(exp(t)))))).
    """
    try:
        return probe.leader_at_zero(spec.y0.tree, n, spec.y0.source)
    except probe.ProbeError as exc:
        # With `leader: input` y0 is the simulation's reference: name the field that holds it.
        raise ctx.error("simulation.reference" if spec.leader_input else "leader", str(exc), spec.y0_line) from None


def _check_initial_funnels(spec: PlantSpec, agents, sim: Simulation, n: int, ctx: Ctx,
                           lines: dict[str, tuple[int | None, int | None]] | None = None,
                           y0d: list[float] | None = None) -> None:
    """Theorems 1-2 need |zbar_i(0)| < rho(0) = rho.p0 and |eps_i(0)| < beta_2(0) = beta2.p0."""
    lines = lines or {}
    y0d = y0d if y0d is not None else _leader_at_zero(spec, n, ctx)
    z = initial_z(agents, [a.yhat0 for a in sim.agents], y0d, n)
    for a, s, zi in zip(agents, sim.agents, z):
        zbar = zbar_from_z(zi, spec.lam)
        if abs(zbar) >= spec.rho.p0:
            raise ctx.error(f"simulation.agents.{a.name}.yhat0",
                            f"agent {a.name} starts outside the filter funnel: |zbar(0)| = {abs(zbar):.6g} >= "
                            f"rho.p0 = {spec.rho.p0:g} (Theorem 1); raise performance.rho.p0 above "
                            f"{abs(zbar):.6g} (any p0 > {abs(zbar):.6g} will do) or move the initial filter states "
                            "yhat0 of this agent or its neighbours", lines.get(a.name, (spec.sim_line,))[0])
        eps = s.x0[0] - s.yhat0[0]
        if abs(eps) >= spec.beta2.p0:
            raise ctx.error(f"simulation.agents.{a.name}.x0",
                            f"agent {a.name} starts outside the tracking funnel: |eps(0)| = |x1(0) - yhat(0)| = "
                            f"{abs(eps):.6g} >= beta2.p0 = {spec.beta2.p0:g} (Theorem 2); raise "
                            f"performance.beta2.p0 above {abs(eps):.6g} (any p0 > {abs(eps):.6g} will do) "
                            "or move x0", lines.get(a.name, (None, spec.sim_line))[1])


def _check_step_funnels(spec: PlantSpec, agents: tuple[Agent, ...], sim: Simulation,
                        funnels: tuple[Performance, ...], ctx: Ctx) -> None:
    """The low-complexity law starts inside every funnel: |x_k(0) - alpha_{k-1}(0)| < rho_k(0) = p0,
    alpha_k = -c_k ln((1+xi_k)/(1-xi_k)), xi_1 = (x_1 - yhat)/rho_1 (its closed form at t = 0)."""
    for a, s in zip(agents, sim.agents):
        alpha = s.yhat0[0]             # step 1 tracks yhat
        for k, f in enumerate(funnels):
            gap = s.x0[k] - alpha
            if not abs(gap) < f.p0:
                raise ctx.error(f"law.funnels[{k}].p0",
                                f"agent {a.name} starts outside the funnel of step {k + 1}: |x{k + 1}(0) - "
                                f"{'yhat(0)' if k == 0 else f'alpha_{k}(0)'}| = {abs(gap):.6g} >= p0 = {f.p0:g}; "
                                f"raise p0 above {abs(gap):.6g} (any p0 > {abs(gap):.6g} will do) or move x0", None)
            xi = gap / f.p0
            alpha = -a.c[k] * float(np.log((1 + xi) / (1 - xi)))
