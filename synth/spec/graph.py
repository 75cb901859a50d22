"""The ``graph:`` section: edges, pinning gains and Assumption 1 (a spanning tree from the leader)."""

from __future__ import annotations

from collections import deque
from typing import Any

from synth.spec.checks import Ctx
from synth.spec.fields import SECTIONS
from synth.spec.yamlio import LineList


def parse_graph(value: Any, index: dict[str, int], ctx: Ctx, line: int | None):
    g = ctx.mapping(value, "graph", line)
    ctx.keys(g, "graph", *SECTIONS["graph"])
    N = len(index)
    inn: list[dict[int, float]] = [dict() for _ in range(N)]
    edges = g.get("edges") or []
    if not isinstance(edges, list):
        raise ctx.error("graph.edges", "expected a list of {from: A, to: B, weight: w}", g.lines.get("edges"))
    for e_i, e in enumerate(edges):
        eline = edges.lines[e_i] if isinstance(edges, LineList) else None
        f = f"graph.edges[{e_i}]"
        em = ctx.mapping(e, f, eline)
        ctx.keys(em, f, *SECTIONS["edge"])
        src, dst = (_agent_ref(em[k], index, f"{f}.{k}", eline, ctx) for k in ("from", "to"))
        w = float(ctx.number(em.get("weight", 1.0), f"{f}.weight", eline, positive=True))
        if src == dst:
            raise ctx.error(f, "an agent cannot hear itself; remove the self-loop", eline)
        if src in inn[dst]:
            raise ctx.error(f, "duplicate edge; list each edge once", eline)
        inn[dst][src] = w
    lead = ctx.mapping(g["leader"], "graph.leader", g.lines.get("leader"))
    b = [0.0] * N
    for nm, w in lead.items():
        j = _agent_ref(nm, index, f"graph.leader.{nm}", lead.lines.get(nm), ctx)
        b[j] = float(ctx.number(w, f"graph.leader.{nm}", lead.lines.get(nm), positive=True))
    if not any(b):
        raise ctx.error("graph.leader", "no agent hears the leader; pin at least one agent", g.lines.get("leader"))

    # Assumption 1: a directed spanning tree rooted at the leader.
    reached = [b[i] > 0 for i in range(N)]
    out: list[list[int]] = [[] for _ in range(N)]
    for dst in range(N):
        for src in inn[dst]:
            out[src].append(dst)
    queue = deque(i for i in range(N) if reached[i])
    while queue:
        u = queue.popleft()
        for v in out[u]:
            if not reached[v]:
                reached[v] = True
                queue.append(v)
    names = list(index)
    lost = [names[i] for i in range(N) if not reached[i]]
    if lost:
        who = f"agent {lost[0]} has" if len(lost) == 1 else f"agents {', '.join(lost)} have"
        raise ctx.error("graph", f"{who} no directed path from the leader (Assumption 1); add edges "
                        "that reach them or pin them in graph.leader", line)
    neighbors = tuple(tuple(sorted(inn[i].items())) for i in range(N))
    return neighbors, tuple(b)


def _agent_ref(name: Any, index: dict[str, int], field: str, line: int | None, ctx: Ctx) -> int:
    if not isinstance(name, str) or name not in index:
        raise ctx.error(field, f"{name!r} is not an agent name; known agents: {', '.join(index)}", line)
    return index[name]

