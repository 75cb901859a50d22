"""Every small network compiles strictly, whatever its digraph and the order its agents are listed in.

Issue 7, item 1: agents p and q, edge p -> q, p pinned, at n = 3 stopped gcc -O2 with
``'y_nbr' may be used uninitialized`` (the network evaluation passed its neighbour buffer,
unwritten, to the first agent, which hears no one). The same topology with the agents
listed the other way round compiled. So each digraph here is generated with every ordering
of its agents, rendered, and every C file compiled with the Makefile's warnings at -O2
(the maybe-uninitialized analysis needs the optimiser), then linked into one shared
object (the agents' static helpers must not clash).

Kept fast: n = 3 (where the defect showed) with one small control law shared by all agents;
every 2-agent digraph (8 labelled graphs: all orderings of every shape), a 3-agent chain
and a hypothesis-drawn 3-agent digraph, each with all 6 orderings (21 networks).
"""

from __future__ import annotations

import itertools
import subprocess
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
from c_harness import WARNINGS, cc
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

import synth
from synth.emit import render

pytestmark = pytest.mark.skipif(cc() is None, reason="no C compiler")

AGENT = "{{name: {name}, d: 1, phi: {{1: [sin(x1)], k: ['x[k]']}}, c: 1, gamma: 0.5, filter_c: 4}}"


def spec_text(names: list[str], edges: set[tuple[str, str]], pinned: set[str]) -> str:
    """A plant spec whose agents are listed in the order of ``names``."""
    lines = ["name: net", "order: 3", "leader: sin(t)", "performance:",
             "  rho:   {p0: 2.0, pinf: 0.03}", "  beta2: {p0: 2.4, pinf: 0.03}", "  iota: 1", "  lambda: 2",
             "agents:"]
    lines += [f"  - {AGENT.format(name=n)}" for n in names]
    lines += ["graph:", "  edges:" + ("" if edges else " []")]
    lines += [f"    - {{from: {a}, to: b, weight: 1}}".replace("to: b", f"to: {b}") for a, b in sorted(edges)]
    lines += ["  leader: {" + ", ".join(f"{n}: 1" for n in sorted(pinned)) + "}"]
    return "\n".join(lines) + "\n"


def reaches_all(names, edges, pinned) -> bool:
    """Assumption 1 (the spec refuses anything else): the leader reaches every agent."""
    seen, todo = set(pinned), deque(pinned)
    while todo:
        u = todo.popleft()
        for a, b in edges:
            if a == u and b not in seen:
                seen.add(b)
                todo.append(b)
    return seen == set(names)


def compile_strictly(folder: Path) -> None:
    """Every C file at -O2 with the Makefile's warnings, then all linked into one shared object."""
    sources = sorted(p.name for p in folder.glob("*.c"))
    cmd = [cc(), *WARNINGS, "-Wdouble-promotion", "-O2", "-fPIC", "-c", *sources]
    r = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    assert r.returncode == 0, f"{folder.name}: {' '.join(cmd)}\n{r.stderr[-3000:]}"
    objects = [s.replace(".c", ".o") for s in sources]
    r = subprocess.run([cc(), "-shared", "-o", "libnet.so", *objects, "-lm"], cwd=folder,
                       capture_output=True, text=True)
    assert r.returncode == 0, f"{folder.name}: link failed\n{r.stderr[-3000:]}"


def check_orderings(tmp: Path, orders, edges, pinned) -> None:
    """Render the network once per listing order of its agents; compile all of them."""
    folders = []
    for k, order in enumerate(orders):
        folder = tmp / ("_".join(order) + f"_{k}")
        folder.mkdir(parents=True)
        (folder / "net.yaml").write_text(spec_text(list(order), edges, pinned))
        for name, text in render(synth.derive(folder / "net.yaml")).files.items():
            (folder / name).write_text(text)
        folders.append(folder)
    with ThreadPoolExecutor(max_workers=2) as pool:
        list(pool.map(compile_strictly, folders))


TWO = ["p", "q"]
TWO_AGENT_GRAPHS = [(set(e), set(b)) for e in itertools.chain.from_iterable(
    itertools.combinations([("p", "q"), ("q", "p")], r) for r in range(3))
    for b in (["p"], ["q"], ["p", "q"]) if reaches_all(TWO, e, b)]


def test_the_issue_7_network_compiles(tmp_path):
    """p -> q, p pinned, p listed first: the case of the issue, alone for a clear failure."""
    folder = tmp_path / "issue7"
    folder.mkdir()
    (folder / "net.yaml").write_text(spec_text(["p", "q"], {("p", "q")}, {"p"}))
    for name, text in render(synth.derive(folder / "net.yaml")).files.items():
        (folder / name).write_text(text)
    compile_strictly(folder)


@pytest.mark.slow
def test_every_two_agent_digraph_in_every_order_compiles(tmp_path):
    """The 8 labelled digraphs, listed p, q: relabelling covers every shape in both orders
    (p -> q listed p, q is q -> p listed q, p)."""
    assert len(TWO_AGENT_GRAPHS) == 8
    for k, (edges, pinned) in enumerate(TWO_AGENT_GRAPHS):
        check_orderings(tmp_path / f"g{k}", [TWO], edges, pinned)


THREE = ["a", "b", "c"]
PAIRS = [(u, v) for u in THREE for v in THREE if u != v]


@st.composite
def three_agent_digraphs(draw):
    edges = draw(st.sets(st.sampled_from(PAIRS)))
    pinned = draw(st.sets(st.sampled_from(THREE), min_size=1))
    if not reaches_all(THREE, edges, pinned):
        # a spanning tree from the first pinned agent keeps the draw valid without rejection
        root = sorted(pinned)[0]
        edges = edges | {(root, v) for v in THREE if v != root}
    return edges, pinned


@settings(max_examples=1, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(three_agent_digraphs())
@example(({("a", "b"), ("b", "c")}, {"a"}))           # a chain: only the first-listed hears no one
@pytest.mark.slow
def test_random_three_agent_digraphs_in_every_order_compile(tmp_path_factory, graph):
    edges, pinned = graph
    check_orderings(tmp_path_factory.mktemp("net3"), itertools.permutations(THREE), edges, pinned)
