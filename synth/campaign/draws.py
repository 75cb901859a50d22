"""The random draws of a campaign: design points, and per sample theta, g, initial conditions, noise.

Sample ``j`` of design point ``p`` draws from ``numpy.random.SeedSequence([seed, p, j])`` only, so
its parameters do not depend on where, when or in which order it runs (local pool, Dask,
resumed), and raising ``samples`` keeps the samples already drawn.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np
import yaml

from synth.campaign.config import DESIGN_PARAMETERS, CampaignConfig, Range
from synth.campaign.trigger_sweep import apply_trigger, replay_trigger, trigger_values
from synth.network.model import parse_network, with_overrides
from synth.spec import expr as ex
from synth.spec import probe
from synth.spec.model import Case, Design, Simulation, initial_z, loads_spec, zbar_from_z

MAX_REJECTIONS = 200


def plain(value: Any) -> Any:
    """The YAML data as plain dicts and lists (the line-annotated ones do not dump)."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value


def design_points(cfg: CampaignConfig) -> list[dict[str, Any]]:
    """Every sweep point (name -> value), in a fixed order; [{}] without a sweep."""
    sw = cfg.sweep
    if not sw.parameters:
        return [{}]
    names = [k for k, _ in sw.parameters]
    if sw.mode == "grid":
        grids = [v for _, v in sw.parameters if not isinstance(v, Range)]
        return [dict(zip(names, combo)) for combo in itertools.product(*grids)]
    # The points of a random design come from their own stream of the master seed.
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, 2**31 - 1]))
    points = []
    for _ in range(sw.points):
        pt: dict[str, Any] = {}
        for name, vals in sw.parameters:
            pt[name] = float(rng.uniform(vals.low, vals.high)) if isinstance(vals, Range) \
                else vals[int(rng.integers(len(vals)))]
        points.append(pt)
    return points


def design_key(point: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
    """The part of a point that needs its own derivation and build (all but the sample period)."""
    return tuple((k, point[k]) for k in DESIGN_PARAMETERS if k in point)


def apply_design(raw: dict, point: dict[str, Any]) -> dict:
    """A copy of the spec's data with the point's design parameters written in."""
    data = copy.deepcopy(raw)
    for name, value in design_key(point):
        if name in ("rho.pinf", "beta2.pinf"):
            data["performance"][name.split(".")[0]]["pinf"] = value
        elif name == "lambda":
            data["performance"]["lambda"] = value
        elif name == "u_max":
            # The swept limit is every agent's: an agent's own agents[i].u_max would override it.
            data["u_max"] = value
            for a in data["agents"]:
                a.pop("u_max", None)
        elif name == "nussbaum":
            data[name] = value
        elif name == "law":
            # The family with its defaults, or the spec's own parameters when it names that family.
            cur = data.get("law", "paper")
            if not (cur == value or (isinstance(cur, dict) and cur.get("family") == value)):
                data["law"] = value
        else:                                   # c, gamma, filter_c: every agent
            for a in data["agents"]:
                a[name] = value
    return data


def dump_spec(data: dict) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=1000)


@dataclass(frozen=True)
class Draw:
    """One sample's parameters: everything needed to run it again."""
    point: int
    index: int                      # j within the point
    seed: int
    case: str
    theta: tuple[tuple[float, ...], ...]
    x0: tuple[tuple[float, ...], ...]
    yhat0: tuple[tuple[float, ...], ...]
    g: tuple[str, ...]
    sample_period: float | None
    noise_sigma: float
    noise_seed: int
    # a network on every edge: {"delay", "loss", "period" (each a number or None), "seed"}
    network: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"case": self.case, "theta": [list(v) for v in self.theta],
                             "x0": [list(v) for v in self.x0],
                             "yhat0": [list(v) for v in self.yhat0], "g": list(self.g),
                             "sample_period": self.sample_period, "noise_sigma": self.noise_sigma,
                             "noise_seed": self.noise_seed}
        if self.network is not None:            # absent otherwise: the rows of other studies are unchanged
            d["network"] = dict(self.network)
        return d


def _g_sign(design: Design, case: Case, i: int) -> float:
    """The sign of agent i's g in this case, at its initial state (the spec keeps it fixed)."""
    assert design.simulation is not None
    x0 = design.simulation.agents[i].x0
    env: dict[str, Any] = {f"x{k + 1}": ca.DM(v) for k, v in enumerate(x0)}
    env["t"] = ca.DM(0.0)
    v = float(ex.to_casadi(case.g[i], env))
    return 1.0 if v >= 0 else -1.0


def draw_sample(design: Design, cfg: CampaignConfig, point: int, j: int, sample_period: float | None,
                network: dict[str, float] | None = None) -> Draw:
    """Sample j of design point ``point`` (deterministic in (seed, point, j)); ``network``: the
    point's swept network parameters (``network.delay`` ...)."""
    sim = design.simulation
    assert sim is not None
    ss = np.random.SeedSequence([cfg.seed, point, j])
    rng = np.random.default_rng(ss)
    cases = [c for c in sim.cases if cfg.cases is None or c.name in cfg.cases]
    case = cases[int(rng.integers(len(cases)))]
    d = cfg.draws
    thetas = []
    for a in sim.agents:
        th = np.asarray(a.theta, dtype=float)
        if d.theta.dist == "uniform":
            th = th * (1 + rng.uniform(-d.theta.spread, d.theta.spread, th.shape))
        elif d.theta.dist == "normal":
            th = th * (1 + d.theta.spread * rng.standard_normal(th.shape))
        thetas.append(tuple(float(v) for v in th))
    gs = []
    for i in range(design.N):
        src = case.g_source[i]
        g = d.g
        sign = -1.0 if g.both_signs and rng.random() < 0.5 else 1.0
        scale = float(rng.uniform(g.low, g.high))
        if g.family == "scale":
            gs.append(f"{sign * scale!r}*({src})")
        elif g.family == "smooth":
            s0 = sign * _g_sign(design, case, i)
            w = float(rng.uniform(0.0, g.omega))
            ph = float(rng.uniform(0.0, 2 * math.pi))
            gs.append(f"{s0 * scale!r}*(1 + {g.amplitude!r}*sin({w!r}*t + {ph!r}))")
        else:
            gs.append(src)
    x0 = [tuple(a.x0) for a in sim.agents]
    yhat0 = [tuple(a.yhat0) for a in sim.agents]
    if d.initial_fraction is not None:
        yhat0, x0 = _draw_initial(design, rng, d.initial_fraction)
    noise_seed = int(ss.generate_state(1, dtype=np.uint32)[0])
    net: dict[str, Any] | None = None
    if d.network is not None or network:
        # Drawn after everything else, so that a study without a network draws what it drew before.
        net = {"delay": None, "loss": None, "period": None}
        for key in ("delay", "loss"):
            rng_b = getattr(d.network, key, None) if d.network is not None else None
            if rng_b is not None:
                net[key] = float(rng.uniform(*rng_b)) if rng_b[1] > rng_b[0] else float(rng_b[0])
        net.update({key.split(".", 1)[1]: float(value) for key, value in (network or {}).items()
                    if not key.startswith("network.trigger.")})
        if trigger_values(network):             # absent otherwise: other network studies' rows are unchanged
            net["trigger"] = trigger_values(network)
        net["seed"] = int(ss.generate_state(3, dtype=np.uint32)[2])
    return Draw(point=point, index=j, seed=int(ss.generate_state(2, dtype=np.uint32)[1]), case=case.name,
                theta=tuple(thetas), x0=tuple(x0), yhat0=tuple(yhat0), g=tuple(gs),
                sample_period=sample_period, noise_sigma=d.noise_sigma, noise_seed=noise_seed, network=net)


def _draw_initial(design: Design, rng: np.random.Generator, f: float):
    """yhat(0) and x(0) with |zbar_i(0)| < f rho(0) and |eps_i(0)| < f beta_2(0) (Theorems 1-2).

    yhat's derivatives start on the leader's (so z^(m)(0) = 0 for m >= 1) and yhat(0) is
    drawn around y0(0), rejected until every agent's zbar is inside the fraction; x1(0) is
    drawn around yhat(0); x2..xn keep the spec's values."""
    assert design.simulation is not None
    n = design.n
    y0d = probe.leader_at_zero(design.y0, n, design.y0_source)
    rho0 = design.rho.p0
    box = f * rho0 / max(design.lam ** (n - 1), 1e-12)
    yhat0: list[tuple[float, ...]] = []
    for _ in range(MAX_REJECTIONS):
        dev = rng.uniform(-box, box, design.N)
        yhat0 = [tuple([y0d[0] + float(dev[i])] + [float(v) for v in y0d[1:]]) for i in range(design.N)]
        z = initial_z(design.agents, yhat0, y0d, n)
        if all(abs(zbar_from_z(zi, design.lam)) < f * rho0 for zi in z):
            break
        box *= 0.9
    else:       # pragma: no cover - the box shrinks geometrically
        yhat0 = [tuple(float(v) for v in y0d) for _ in range(design.N)]
    x0 = []
    for i, a in enumerate(design.simulation.agents):
        eps = float(rng.uniform(-f, f)) * design.beta2.p0
        x0.append(tuple([yhat0[i][0] + eps] + list(a.x0[1:])))
    return yhat0, x0


def sample_design(design: Design, draw: Draw) -> Design:
    """The design with the sample's theta, g and initial conditions as its only simulation case."""
    sim = design.simulation
    assert sim is not None
    n = design.n
    names = {f"x{k}" for k in range(1, n + 1)} | {"t"}
    trees = []
    for i, src in enumerate(draw.g):
        trees.append(ex.parse(src, allowed=lambda s: s in names, field=f"g of agent {design.agents[i].name}").tree)
    case = Case(name=draw.case, g=tuple(trees), g_source=draw.g)
    agents = tuple(replace(a, theta=draw.theta[i], x0=draw.x0[i], yhat0=draw.yhat0[i])
                   for i, a in enumerate(sim.agents))
    return replace(design, simulation=Simulation(horizon=sim.horizon, agents=agents, cases=(case,),
                                                 network=sample_network(design, draw)))


def sample_network(design: Design, draw: Draw):
    """The sample's network model: the spec's ``simulation.network`` (or an ideal one) with every
    edge's drawn or swept delay, loss and period, and the sample's own seed; None without one."""
    sim = design.simulation
    assert sim is not None
    if draw.network is None:
        return sim.network
    base = sim.network
    if base is None:
        base = parse_network({}, path=design.source, field="simulation.network", line=None,
                             names=tuple(a.name for a in design.agents),
                             in_neighbors=tuple(tuple(j for j, _w in a.neighbors) for a in design.agents),
                             pinned=tuple(a.b > 0 for a in design.agents), leader_input=design.leader_input)
    net = draw.network
    model = with_overrides(base, delay=net["delay"], loss=net["loss"], period=net["period"])
    return replace(apply_trigger(model, net.get("trigger") or {}), seed=int(net["seed"]))


def point_network(design: Design, period: float | None):
    """The network of a design point's samples as far as their clocks go: the spec's
    ``simulation.network`` (an ideal one when it has none) with every edge's swept
    ``network.period``; None when there is neither."""
    sim = design.simulation
    assert sim is not None
    if period is None:
        return sim.network
    base = sim.network
    if base is None:
        base = parse_network({}, path=design.source, field="simulation.network", line=None,
                             names=tuple(a.name for a in design.agents),
                             in_neighbors=tuple(tuple(j for j, _w in a.neighbors) for a in design.agents),
                             pinned=tuple(a.b > 0 for a in design.agents), leader_input=design.leader_input)
    return with_overrides(base, period=float(period))


def replay_spec(design_data: dict, design: Design, draw: Draw, horizon: float) -> str:
    """The YAML of a spec whose simulation section is this sample (for ``synth simulate``)."""
    data = copy.deepcopy(design_data)
    names = [a.name for a in design.agents]
    agents = {}
    assert design.simulation is not None
    for i, nm in enumerate(names):
        a = design.simulation.agents[i]
        agents[nm] = {"theta": list(draw.theta[i]), "x0": list(draw.x0[i]), "yhat0": list(draw.yhat0[i]),
                      "theta_hat0": list(a.theta_hat0), "chi0": a.chi0}
    old_network = (design_data.get("simulation") or {}).get("network")
    data["simulation"] = {"horizon": horizon, "agents": agents,
                          "cases": {draw.case: dict(zip(names, draw.g))},
                          **replay_network(old_network, draw.as_dict().get("network"))}
    return dump_spec(data)


def replay_network(old: Any, net: dict[str, Any] | None) -> dict[str, Any]:
    """The ``network:`` entry of a replayed sample's spec: the spec's own mapping with the
    sample's delay, loss, period and seed written over every edge, and its swept trigger numbers
    over every trigger (``{}``: none)."""
    if net is None:
        return {"network": old} if old is not None else {}
    m = copy.deepcopy(old) if isinstance(old, dict) else {}
    edges = m.get("edges")
    for key in ("delay", "loss", "period"):
        if net.get(key) is not None:
            m[key] = net[key]
            for e in (edges or {}).values():
                if isinstance(e, dict):
                    e.pop(key, None)
    if net.get("trigger"):
        replay_trigger(m, net["trigger"])
    m["seed"] = int(net["seed"])
    return {"network": m}


def design_from_data(data: dict, name: str, order: int | None) -> Design:
    """Validate a (modified) spec: a point outside the paper's conditions is a SpecError."""
    return loads_spec(dump_spec(data), name).at_order(order)
