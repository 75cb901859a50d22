"""The communication model of a sampled run: what each directed edge j -> i delivers.

A ``network:`` mapping in a spec's ``simulation:`` section (or the file of ``--network``):

    network:
      seed: 7                 # every random draw of the run comes from this seed (default 0)
      period: 8.0e-5          # s between two packets of a sender: a multiple of its sample period
      delay: 2.0e-4           # s; or {fixed: 2.0e-4, random: 1.0e-4, distribution: uniform}
      loss: 0.05              # drop probability per packet; or a Gilbert-Elliott burst model:
                              # {model: gilbert-elliott, p_gb: 0.01, p_bg: 0.3, loss_good: 0, loss_bad: 0.8}
      reorder: false          # true: packets may overtake each other (a stale one never wins)
      agents:                 # per-agent clocks: the agent samples at offset + k * sample_period
        agent2: {sample_period: 8.0e-5, offset: 1.0e-5}
      edges:                  # per-edge overrides of period, delay, loss, reorder
        agent3->agent1: {delay: 1.0e-3}
        leader->agent3: {delay: 5.0e-4}      # the reference of a pinned agent (`leader: input`)

Everything not given is ideal: no delay, no loss, a packet every sample of the sender, every
agent on the run's own ``--sample-period`` with no offset. A model that is ideal everywhere
is the synchronous sampled run itself (:meth:`NetworkModel.is_ideal`).

This module only parses and validates; :mod:`synth.network.channel` draws the packets and
:mod:`synth.simulate.networked` runs the agents on their own clocks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from synth.errors import SpecError
from synth.spec.checks import Ctx
from synth.spec.trigger import Trigger, parse_trigger
from synth.spec.yamlio import LineDict

KEYS = frozenset({"seed", "period", "delay", "loss", "reorder", "trigger", "agents", "edges"})
EDGE_KEYS = frozenset({"period", "delay", "loss", "reorder", "trigger"})
DELAY_KEYS = frozenset({"fixed", "random", "distribution"})
LOSS_KEYS = frozenset({"model", "p", "p_gb", "p_bg", "loss_good", "loss_bad"})
CLOCK_KEYS = frozenset({"sample_period", "offset", "trigger"})     # an agent's clock, and its out-edges' trigger
DISTRIBUTIONS = ("uniform", "exponential")
LEADER = "leader"
MAX_DELAY = 1e3                 # s: a bound that keeps the packet queues finite


@dataclass(frozen=True)
class Delay:
    """fixed + a random part: uniform on [0, random] or exponential with mean ``random``."""
    fixed: float = 0.0
    random: float = 0.0
    distribution: str = "uniform"

    @property
    def zero(self) -> bool:
        return self.fixed == 0.0 and self.random == 0.0


@dataclass(frozen=True)
class Loss:
    """Independent loss with probability ``p``, or a two-state Gilbert-Elliott chain: good ->
    bad with probability p_gb per packet, bad -> good with p_bg, and loss probabilities
    loss_good and loss_bad in the two states (the chain starts good)."""
    p: float = 0.0
    gilbert_elliott: bool = False
    p_gb: float = 0.0
    p_bg: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0

    @property
    def zero(self) -> bool:
        return (self.p == 0.0) if not self.gilbert_elliott else (self.loss_good == 0.0
                                                                 and (self.p_gb == 0.0 or self.loss_bad == 0.0))


@dataclass(frozen=True)
class EdgeModel:
    """What edge ``sender -> receiver`` delivers (sender ``None``: the leader)."""
    sender: int | None
    receiver: int
    period: float | None        # s between packets; None: every sample of the sender
    delay: Delay
    loss: Loss
    reorder: bool
    trigger: Trigger | None = None  # None: a packet at every period (synth.spec.trigger)

    @property
    def label(self) -> str:
        return f"{'leader' if self.sender is None else self.sender}->{self.receiver}"


@dataclass(frozen=True)
class Clock:
    sample_period: float | None     # None: the run's --sample-period
    offset: float = 0.0


@dataclass(frozen=True)
class NetworkModel:
    seed: int
    edges: tuple[EdgeModel, ...]                # every agent edge, then the leader edges
    clocks: tuple[Clock, ...]                   # per agent

    def sample_period(self, i: int, Ts: float) -> float:
        p = self.clocks[i].sample_period
        return Ts if p is None else p

    def send_every(self, e: EdgeModel, Ts: float) -> int:
        """Packets go out every this many samples of the sender."""
        if e.period is None:
            return 1
        own = Ts if e.sender is None else self.sample_period(e.sender, Ts)
        return max(1, int(round(e.period / own)))

    @property
    def triggered(self) -> bool:
        """Some edge sends on events (``trigger``), not at every period."""
        return any(e.trigger is not None for e in self.edges)

    def is_ideal(self, Ts: float) -> bool:
        """No delay, no loss, every packet every sample, one clock: the synchronous run."""
        return (all(e.delay.zero and e.loss.zero and self.send_every(e, Ts) == 1 and e.trigger is None
                    for e in self.edges)
                and all((c.sample_period is None or c.sample_period == Ts) and c.offset == 0.0 for c in self.clocks))

    def check_periods(self, Ts: float, names: tuple[str, ...], path: str, field: str,
                      t_end: float | None = None) -> None:
        """A send period must be a whole multiple of its sender's sample period, and an
        agent's offset shorter than its period (checked once Ts is known); with the run's end
        ``t_end``, every agent must sample within the run, and more than once."""
        ctx = Ctx(path)
        for i, c in enumerate(self.clocks):
            p = self.sample_period(i, Ts)
            if c.offset >= p:
                raise ctx.error(f"{field}.agents.{names[i]}.offset",
                                f"offset {c.offset:g} s is not shorter than the agent's sample period {p:g} s; "
                                "give an offset in [0, sample_period)")
            if t_end is not None and c.offset >= t_end:
                raise ctx.error(f"{field}.agents.{names[i]}.offset",
                                f"offset {c.offset:g} s is not before the run's end at {t_end:g} s: agent "
                                f"{names[i]} would never sample; give an offset below {t_end:g} s")
            if t_end is not None and c.sample_period is not None and p > t_end:
                raise ctx.error(f"{field}.agents.{names[i]}.sample_period",
                                f"the sample period {p:g} s is longer than the run ({t_end:g} s): agent {names[i]} "
                                f"would sample once at most; give at most {t_end:g} s, or a longer horizon")
        for e in self.edges:
            if e.period is None:
                continue
            own = Ts if e.sender is None else self.sample_period(e.sender, Ts)
            ratio = e.period / own
            if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio):
                who = "leader" if e.sender is None else names[e.sender]
                raise ctx.error(f"{field}.period", f"the period {e.period:g} s of edge {who}->{names[e.receiver]} "
                                f"is not a whole multiple of the sender's sample period {own:g} s; use "
                                f"{max(1, round(ratio)) * own:.6g} s")


def _delay(ctx: Ctx, v: Any, field: str, line: int | None) -> Delay:
    if isinstance(v, dict):
        m = ctx.mapping(v, field, line)
        ctx.keys(m, field, frozenset(), DELAY_KEYS)
        dist = m.get("distribution", "uniform")
        if dist not in DISTRIBUTIONS:
            raise ctx.error(f"{field}.distribution", f"unknown distribution {dist!r}; use one of "
                            f"{', '.join(DISTRIBUTIONS)}", m.lines.get("distribution"))
        fixed = _seconds(ctx, m.get("fixed", 0.0), f"{field}.fixed", m.lines.get("fixed"))
        rand = _seconds(ctx, m.get("random", 0.0), f"{field}.random", m.lines.get("random"))
        return Delay(fixed, rand, dist)
    return Delay(_seconds(ctx, v, field, line))


def _seconds(ctx: Ctx, v: Any, field: str, line: int | None) -> float:
    x = float(ctx.number(v, field, line))
    if x < 0 or x > MAX_DELAY:
        raise ctx.error(field, f"must be a time in seconds between 0 and {MAX_DELAY:g}, got {x!r}", line)
    return x


def _probability(ctx: Ctx, v: Any, field: str, line: int | None) -> float:
    x = float(ctx.number(v, field, line))
    if not 0.0 <= x <= 1.0:
        raise ctx.error(field, f"must be a probability in [0, 1], got {x!r}", line)
    return x


def _loss(ctx: Ctx, v: Any, field: str, line: int | None) -> Loss:
    if not isinstance(v, dict):
        p = _probability(ctx, v, field, line)
        if p == 1.0:
            raise ctx.error(field, "a loss of 1 drops every packet: the edge would never deliver; give a "
                            "probability below 1", line)
        return Loss(p=p)
    m = ctx.mapping(v, field, line)
    ctx.keys(m, field, frozenset(), LOSS_KEYS)
    model = m.get("model", "bernoulli")
    if model == "bernoulli":
        extra = sorted(set(m) - {"model", "p"})
        if extra:
            raise ctx.error(f"{field}.{extra[0]}", "belongs to model: gilbert-elliott; add it, or drop this key",
                            m.lines.get(extra[0]))
        return _loss(ctx, m.get("p", 0.0), f"{field}.p", m.lines.get("p"))
    if model != "gilbert-elliott":
        raise ctx.error(f"{field}.model", f"unknown loss model {model!r}; use bernoulli or gilbert-elliott",
                        m.lines.get("model"))
    if "p" in m:
        raise ctx.error(f"{field}.p", "the Gilbert-Elliott model takes p_gb, p_bg, loss_good and loss_bad, "
                        "not p", m.lines.get("p"))
    vals = {k: _probability(ctx, m.get(k, d), f"{field}.{k}", m.lines.get(k))
            for k, d in (("p_gb", 0.0), ("p_bg", 1.0), ("loss_good", 0.0), ("loss_bad", 1.0))}
    if vals["p_bg"] == 0.0 and vals["p_gb"] > 0.0 and vals["loss_bad"] == 1.0:
        raise ctx.error(f"{field}.p_bg", "with p_bg = 0 the chain never leaves the bad state, where every packet "
                        "is lost; give p_bg > 0", m.lines.get("p_bg"))
    # The chain starts in the good state: like `loss: 1`, a chain that loses every packet is refused.
    if vals["loss_good"] == 1.0 and (vals["loss_bad"] == 1.0 or vals["p_gb"] == 0.0):
        why = ("both states lose every packet" if vals["loss_bad"] == 1.0
               else "with p_gb = 0 the chain never leaves the good state, where every packet is lost")
        raise ctx.error(f"{field}.loss_good", f"{why}: the edge would never deliver; give loss_good below 1",
                        m.lines.get("loss_good"))
    return Loss(gilbert_elliott=True, **vals)


def _edge_params(ctx: Ctx, m: LineDict, field: str, base: EdgeModel) -> EdgeModel:
    out = base
    if "period" in m:
        out = replace(out, period=float(ctx.number(m["period"], f"{field}.period", m.lines.get("period"),
                                                   positive=True)))
    if "delay" in m:
        out = replace(out, delay=_delay(ctx, m["delay"], f"{field}.delay", m.lines.get("delay")))
    if "loss" in m:
        out = replace(out, loss=_loss(ctx, m["loss"], f"{field}.loss", m.lines.get("loss")))
    if "reorder" in m:
        if not isinstance(m["reorder"], bool):
            raise ctx.error(f"{field}.reorder", "expected true or false", m.lines.get("reorder"))
        out = replace(out, reorder=m["reorder"])
    if "trigger" in m:
        out = replace(out, trigger=parse_trigger(ctx, m["trigger"], f"{field}.trigger", m.lines.get("trigger")))
    return out


# long: one pass over the mapping, key by key, each checked where the user wrote it (defaults, edges, clocks).
def parse_network(raw: Any, *, path: str, field: str, line: int | None, names: tuple[str, ...],
                  in_neighbors: tuple[tuple[int, ...], ...], pinned: tuple[bool, ...],
                  leader_input: bool) -> NetworkModel:
    """Validate a ``network:`` mapping against the design's agents and graph.

    Parameters
    ----------
    raw : mapping
        The YAML mapping (a LineDict keeps its lines for the messages).
    path, field, line
        Where it came from: the spec or --network file, ``simulation.network`` or ``network``.
    names : tuple of str
        The agents' names, in order.
    in_neighbors : tuple of tuple of int
        Each agent's in-neighbours (0-based): the edges j -> i that exist.
    pinned : tuple of bool
        Which agents hear the leader.
    leader_input : bool
        ``leader: input``: the reference travels to the pinned agents, so leader edges exist.

    Returns
    -------
    NetworkModel
    """
    ctx = Ctx(path)
    m = ctx.mapping(raw, field, line)
    ctx.keys(m, field, frozenset(), KEYS)
    seed = 0
    if "seed" in m:
        s = m["seed"]
        if isinstance(s, bool) or not isinstance(s, int) or not 0 <= s < 2 ** 63:
            raise ctx.error(f"{field}.seed", "expected a whole number in [0, 2^63)", m.lines.get("seed"))
        seed = s
    default = _edge_params(ctx, m, field, EdgeModel(None, 0, None, Delay(), Loss(), False))
    index = {nm: i for i, nm in enumerate(names)}
    edges: dict[tuple[int | None, int], EdgeModel] = {}
    for i, nb in enumerate(in_neighbors):
        for j in nb:
            edges[(j, i)] = replace(default, sender=j, receiver=i)
    if leader_input:
        for i, p in enumerate(pinned):
            if p:
                edges[(None, i)] = replace(default, sender=None, receiver=i, trigger=None)
    clocks = [Clock(None, 0.0) for _ in names]
    if "agents" in m:
        am = ctx.mapping(m["agents"], f"{field}.agents", m.lines.get("agents"))
        for key, val in am.items():
            f = f"{field}.agents.{key}"
            if key not in index:
                raise ctx.error(f, f"{key!r} is not an agent name", am.lines.get(key))
            cm = ctx.mapping(val, f, am.lines.get(key))
            ctx.keys(cm, f, frozenset(), CLOCK_KEYS)
            sp = (float(ctx.number(cm["sample_period"], f"{f}.sample_period", cm.lines.get("sample_period"),
                                   positive=True)) if "sample_period" in cm else None)
            off = _seconds(ctx, cm.get("offset", 0.0), f"{f}.offset", cm.lines.get("offset"))
            clocks[index[key]] = Clock(sp, off)
            if "trigger" in cm:     # every out-edge of the agent, unless an edge says otherwise
                trig = parse_trigger(ctx, cm["trigger"], f"{f}.trigger", cm.lines.get("trigger"))
                for ek in [ek for ek in edges if ek[0] == index[key]]:
                    edges[ek] = replace(edges[ek], trigger=trig)
    if "edges" in m:
        em = ctx.mapping(m["edges"], f"{field}.edges", m.lines.get("edges"))
        given: dict[tuple[int | None, int], str] = {}
        for key, val in em.items():
            f = f"{field}.edges.{key}"
            ln = em.lines.get(key)
            parts = str(key).split("->")
            if len(parts) != 2:
                raise ctx.error(f, "an edge is written FROM->TO with agent names, such as agent3->agent1", ln)
            a, b = (p.strip() for p in parts)
            if b not in index:
                raise ctx.error(f, f"{b!r} is not an agent name", ln)
            if a == LEADER:
                if not leader_input:
                    raise ctx.error(f, "the leader's y0(t) is an expression computed on board, so nothing travels "
                                    "from the leader; leader edges need `leader: input`", ln)
                k: tuple[int | None, int] = (None, index[b])
                if not pinned[index[b]]:
                    raise ctx.error(f, f"agent {b} is not pinned to the leader (b = 0): no such edge", ln)
            else:
                if a not in index:
                    raise ctx.error(f, f"{a!r} is not an agent name (or 'leader')", ln)
                k = (index[a], index[b])
                if k not in edges:
                    raise ctx.error(f, f"{b} does not hear {a} in the graph: no such edge", ln)
            if k in given:      # "agent3->agent1" and "agent3 -> agent1": the last one won silently
                raise ctx.error(f, f"the edge {a}->{b} is given twice (also as {given[k]!r}); give it once", ln)
            given[k] = str(key)
            em_one = ctx.mapping(val, f, ln)
            ctx.keys(em_one, f, frozenset(), EDGE_KEYS)
            if a == LEADER and "trigger" in em_one:
                raise ctx.error(f"{f}.trigger", "the leader's reference goes out at every period; a trigger acts "
                                "on an agent's filter states only: drop it here", em_one.lines.get("trigger"))
            edges[k] = _edge_params(ctx, em_one, f, edges[k])
    ordered = sorted(edges.values(), key=lambda e: (e.sender is None, -1 if e.sender is None else e.sender,
                                                    e.receiver))
    return NetworkModel(seed=seed, edges=tuple(ordered), clocks=tuple(clocks))


def with_overrides(model: NetworkModel, *, delay: float | None = None, loss: float | None = None,
                   period: float | None = None) -> NetworkModel:
    """Every edge with its delay (a fixed delay), loss probability (independent losses) or send
    period replaced: what a campaign's draws and sweeps of ``network.delay``, ``network.loss`` and
    ``network.period`` set."""
    edges = []
    for e in model.edges:
        if delay is not None:
            if not (math.isfinite(delay) and 0 <= delay <= MAX_DELAY):
                raise ValueError(f"network.delay must be in [0, {MAX_DELAY:g}] s, not {delay!r}")
            e = replace(e, delay=Delay(fixed=float(delay)))
        if loss is not None:
            if not (math.isfinite(loss) and 0 <= loss < 1):
                raise ValueError(f"network.loss must be in [0, 1), not {loss!r}")
            e = replace(e, loss=Loss(p=float(loss)))
        if period is not None:
            e = replace(e, period=float(period))
        edges.append(e)
    return replace(model, edges=tuple(edges))


def load_network(source: Any, design: Any) -> NetworkModel:
    """A network model from a YAML file (``--network FILE``; the file holds the mapping itself,
    or ``network:`` at its top) or from a mapping, validated against ``design``."""
    from pathlib import Path

    from synth.spec.yamlio import load_yaml
    path, line = "network", None
    agents = design.agents
    try:
        if isinstance(source, (str, Path)):
            path = str(source)
            raw, _bytes = load_yaml(source, what="the network file")
            if isinstance(raw, dict) and set(raw) == {"network"}:
                line = raw.lines.get("network") if isinstance(raw, LineDict) else None
                raw = raw["network"]
        else:
            raw = source
        return parse_network(raw, path=path, field="network", line=line, names=tuple(a.name for a in agents),
                             in_neighbors=tuple(tuple(j for j, _w in a.neighbors) for a in agents),
                             pinned=tuple(a.b > 0 for a in agents), leader_input=bool(design.leader_input))
    except SpecError as exc:
        if not isinstance(source, (str, Path)) or exc.path != path:
            raise
        # Named as what it is: the file of --network, not a spec (its errors read like the spec's).
        raise SpecError(exc.reason, path=f"the network file {path}", field=exc.field, line=exc.line) from None
