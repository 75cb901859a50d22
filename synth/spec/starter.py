"""``synth init``: a commented starter spec that validates and simulates as written.

A newcomer edits this file rather than writing one from the README. The plant is the paper's
(Section IV) generalised to n states and N agents: x_k' = x_{k+1} + theta phi_k (k < n),
x_n' = g(x) u + theta phi_n, with phi_1 = sin(x1) and phi_k = x_k, one unknown parameter, and
control gains g of both signs (the control directions are unknown to the controller).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from synth.atomic import replace_file
from synth.errors import OutputError, SpecError
from synth.spec.model import MAX_AGENTS, MAX_ORDER, loads_spec
from synth.spec.yamlio import MAX_BYTES
from synth.starter_limits import RING_MIN_AGENTS, STARTER_MAX_ORDER, TOPOLOGIES

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,31}$")



def _edges(agents: int, topology: str) -> list[tuple[int, int]]:
    """(from, to) pairs, 1-based; agent 1 hears the leader in every topology."""
    if topology == "chain":
        return [(i - 1, i) for i in range(2, agents + 1)]
    if topology == "star":
        return [(1, i) for i in range(2, agents + 1)]
    # ring: the chain closed back onto agent 1 (a cycle needs three agents to differ from a chain)
    return [(i - 1, i) for i in range(2, agents + 1)] + ([(agents, 1)] if agents >= RING_MIN_AGENTS else [])


def _written_graph(agents: int, topology: str) -> tuple[str | None, str]:
    """(the graph written, why it is not the one asked for or ""): one agent has none, and a
    ring of fewer than RING_MIN_AGENTS agents is written as the chain it equals."""
    if agents == 1:
        return None, ""
    if topology == "ring" and agents < RING_MIN_AGENTS:
        return "chain", f"a ring needs at least {RING_MIN_AGENTS} agents"
    return topology, ""


def starter_summary(agents: int, order: int, topology: str) -> str:
    """What ``synth init`` writes, in a few words: agents, order and the graph actually written."""
    graph, why = _written_graph(agents, topology)
    words = "1 agent" if agents == 1 else f"{agents} agents"
    return f"{words}, order {order}, " + ("no graph" if graph is None else graph + (f": {why}" if why else ""))


def _leader_derivatives(n: int, omega: float = 1.0) -> list[float]:
    """sin(omega t) and its derivatives at t = 0: 0, omega, 0, -omega**3, ..."""
    return [(0.0, 1.0, 0.0, -1.0)[m % 4] * omega**m for m in range(n)]


@dataclass(frozen=True)
class _Tuning:
    """The starter's order-dependent numbers (see the comments of the spec it writes)."""
    pinf: float = 0.4          # final width of both funnels
    rho_p0: float = 2.0
    beta2_p0: float = 2.4
    iota: float = 0.5          # funnel decay rate
    lam: float = 1.0           # zbar's filter rate
    c: tuple[float, ...] = (1.0,)
    gamma: float = 0.5
    filter_c: float = 4.0
    horizon: float = 10.0
    offset: float = 0.1        # agent i starts offset (1 + i mod 3) off the leader in x1
    omega: float = 1.0         # leader sin(omega t)


def _tuning(n: int) -> _Tuning:
    """Orders 1..4 keep the first starter's numbers; from order 5 on the loop is made gentler.

    At order 5 the first numbers stall the solver (20000 steps by t = 0.33 s, |u| 5e8). Wider,
    slower funnels, half the gain c_k, a fifth of the offset, gamma 0.2 and the leader sin(0.5 t)
    run order 5 over 10 s in about 1000 steps; order 6 over 5 s in about 8000 (past t = 8 s
    order 6 stalls again, so its horizon is 5 s). Measured for N = 2, 3, 5 on every topology.
    """
    if n <= 4:
        return _Tuning()
    return _Tuning(pinf=1.0, rho_p0=3.0, beta2_p0=3.4, iota=0.3, c=(0.5,), gamma=0.2, offset=0.05,
                   omega=0.5, horizon=10.0 if n == 5 else 5.0)


def _num(v: float) -> str:
    return f"{v:g}"


def _width(v: float) -> str:
    """A funnel width, with a decimal point (2.0, 0.4)."""
    return f"{v:.1f}" if v == int(v) else f"{v:g}"


def starter_spec(name: str, agents: int = 3, order: int = 2, topology: str = "chain") -> str:
    """The text of a commented starter spec.

    Parameters
    ----------
    name : str
        Plant name, a C identifier; it prefixes every generated symbol.
    agents : int
        Number of agents N, 1 .. MAX_AGENTS.
    order : int
        System order n, 1 .. STARTER_MAX_ORDER (the spec language goes to MAX_ORDER, but
        higher-order starters do not simulate as written).
    topology : {"chain", "star", "ring"}
        Communication graph: agent 1 hears the leader; in a chain agent i hears agent i-1,
        in a star every agent hears agent 1, a ring is the chain with agent 1 hearing agent N.

    Returns
    -------
    str
        The YAML text, which :func:`synth.spec.model.loads_spec` accepts.
    """
    if not isinstance(name, str) or not _NAME.match(name):
        raise SpecError(f"{name!r} is not a C identifier; use letters, digits and underscores, e.g. my_plant",
                        field="NAME")
    if name.startswith("_"):        # a C identifier, but a spec's file name must start with a letter or digit
        raise SpecError(f"{name!r} would name the file {name}.yaml, and a spec's file name must start with a "
                        "letter or a digit; use a name such as my_plant", field="NAME")
    if not 1 <= agents <= MAX_AGENTS:
        raise SpecError(f"give between 1 and {MAX_AGENTS} agents, not {agents}", field="--agents")
    if not 1 <= order <= MAX_ORDER:
        raise SpecError(f"give an order between 1 and {MAX_ORDER}, not {order}", field="--order")
    if order > STARTER_MAX_ORDER:
        raise SpecError(f"synth init writes starters up to order {STARTER_MAX_ORDER}, the highest measured to "
                        f"simulate as written (at order {order} its loop is too stiff to integrate); start "
                        f"from `synth init NAME --order {STARTER_MAX_ORDER}`, raise `order:` and tune the "
                        "gains and funnels (specs up to order " f"{MAX_ORDER} are valid)", field="--order")
    if topology not in TOPOLOGIES:
        raise SpecError(f"unknown topology {topology!r}; use one of: {', '.join(TOPOLOGIES)}", field="--topology")
    text = _text(name, agents, order, topology)
    if len(text.encode("utf-8")) > MAX_BYTES:
        most = _most_agents(name, order, topology)
        raise SpecError(f"a starter of {agents} agents would be {len(text.encode('utf-8'))} bytes, over the "
                        f"{MAX_BYTES}-byte limit of a spec file; give at most {most} agents", field="--agents")
    # The validator has the last word (C keywords, names that collide with synth's own symbols).
    loads_spec(text, f"{name}.yaml").at_order(None)
    return text


def _most_agents(name: str, order: int, topology: str) -> int:
    """The most agents whose starter fits in a spec file (its size grows with N)."""
    lo, hi = 1, MAX_AGENTS          # _text(lo) fits, _text(hi) does not
    while hi - lo > 1:
        mid = (lo + hi) // 2
        lo, hi = (mid, hi) if len(_text(name, mid, order, topology).encode("utf-8")) <= MAX_BYTES else (lo, mid)
    return lo


# long: the starter spec is one commented YAML text, written out in order.
def _text(name: str, N: int, n: int, topology: str) -> str:
    """The starter's YAML for checked arguments."""
    graph, _why = _written_graph(N, topology)
    names = [f"agent{i}" for i in range(1, N + 1)]
    # Agent i starts offset (1 + i mod 3) off the leader in x1 and on its derivatives in x2..xn, and
    # its filter starts on the agent: eps_i(0) = 0 and e_i(0) = 0, so the controller starts at
    # rest and the filter (a linear chain) carries the initial mismatch. Starting the filter on
    # the leader instead makes x2..xn jump at t = 0 and, from order 3 on, drives chi across a
    # sign change of the Nussbaum gain with |u| in the 1e4 .. 1e14 (measured, issue 12).
    tu = _tuning(n)
    lead = _leader_derivatives(n, tu.omega)
    start = lambda i: "[" + ", ".join(_num(v) for v in [tu.offset * (1 + i % 3)] + lead[1:]) + "]"
    leader = "sin(t)" if tu.omega == 1 else f"sin({_num(tu.omega)}*t)"
    gains = _num(tu.c[0]) if len(tu.c) == 1 else "[" + ", ".join(_num(v) for v in tu.c) + "]"
    col = lambda text, width=32: text.ljust(width)
    phi_k = '\n      k: ["x[k]"]                 # phi_k = x_k for every other step' if n > 1 else ""
    lines = [
        f"# {name}: a starter spec written by `synth init` ({starter_summary(N, n, topology)}).",
        "# Edit it; `synth --plant FILE` generates the C, `synth simulate --plant FILE` runs it.",
        "#",
        "# Each agent i is the plant (k = 1 .. n-1)",
        "#   x_k' = x_{k+1} + theta_i^T phi_k(x_1..x_k),   x_n' = g_i(x) u_i + theta_i^T phi_n(x)",
        "# with theta_i and g_i unknown to the controller (only the simulation below knows them),",
        "# and its output x_1 must follow the leader y0(t) inside the funnels of `performance`.",
        f"name: {name}",
        f"description: Starter network of {'1 agent' if N == 1 else f'{N} agents'} of order {n}"
        + ("" if graph is None else f" on a {graph} graph") + ".",
        f"order: {n}                        # n, the number of states of every agent",
        col(f"leader: {leader}") + "# y0(t), the reference every agent follows",
        "performance:",
        "  # Funnels (p0 - pinf) exp(-iota t) + pinf. rho bounds the filter's consensus error zbar,",
        "  # beta2 bounds x1 - yhat1; both must hold at t = 0: rho.p0 > |zbar_i(0)| and",
        "  # beta2.p0 > |x1(0) - yhat1(0)| (synth names the agent and the bound when they do not).",
        "  # The law divides by beta2 once per order, so the final widths pinf set how stiff the",
        "  # loop gets: with 0.4 orders 1..4 take a few thousand solver steps; the paper's 0.03 stalls",
        "  # the solver from order 3 on. Narrow them once your loop runs.",
    ] + ([
        "  # From order 5 on the starter is gentler: pinf 1, slower decay (iota 0.3), half the gain c_k,",
        "  # gamma 0.2, agents 0.05 (1 + i mod 3) off the leader sin(0.5 t); with orders 1..4's numbers",
        "  # order 5 stalls the solver by t = 0.33 s (|u| 5e8)."
        + (" Order 6 runs 5 s (it stalls by t = 8 s)." if n > 5 else ""),
    ] if n > 4 else []) + [
        f"  rho:   {{p0: {_width(tu.rho_p0)}, pinf: {_width(tu.pinf)}}}",
        f"  beta2: {{p0: {_width(tu.beta2_p0)}, pinf: {_width(tu.pinf)}}}",
        col(f"  iota: {_num(tu.iota)}") + "# decay rate of both funnels",
        col(f"  lambda: {_num(tu.lam)}") + "# zbar's filter rate; must exceed iota",
        "# Nussbaum gain N(chi), u = N(chi) ubar: it finds each agent's unknown control direction.",
        "# The agents of one sign must carry chi across a zero of N, where its slope makes the loop",
        "# stiff. This one has the zeros of the default exp(chi**2)*sin(pi*chi/2) but grows like",
        "# chi**2: at order 4 on a 5-agent ring the default takes 4.6x the solver steps, 8.5x the peak |u|.",
        "nussbaum: (1 + chi**2)*sin(pi*chi/2)",
        "# u_max: 100                    # optional actuator limit |u| <= u_max",
        "agents:",
    ]
    for nm in names:
        lines += [
            f"  - name: {nm}",
            "    d: 1                        # number of unknown parameters (entries of theta)",
            "    phi:                        # regressor phi_k, one expression per parameter",
            "      1: [sin(x1)]" + phi_k,
            col(f"    c: {gains}") + "# backstepping gain c_k: one number, or n of them",
            col(f"    gamma: {_num(tu.gamma)}") + "# adaptation gain Gamma (a number, a diagonal or a matrix)",
            col(f"    filter_c: {_num(tu.filter_c)}") + "# gain of the agent's reference filter chain",
        ]
    lines += ["graph:"]
    edges = _edges(N, topology)
    if edges:
        lines += ["  edges:                        # 'to' hears 'from' with weight a_ij"]
        lines += [f"    - {{from: {names[a - 1]}, to: {names[b - 1]}, weight: 1}}" for a, b in edges]
    lines += [f"  leader: {{{names[0]}: 1}}           # b_i: who hears the leader, with what weight"]
    lines += [
        "simulation:",
        col(f"  horizon: {_num(tu.horizon)}") + "# simulated seconds",
        "  agents:                       # true parameters and initial states",
        f"    # x0 = x1(0)..x{n}(0); yhat0 = the filter's start, here the agent's own x0",
    ]
    lines += [f"    {nm}: {{theta: [0.5], x0: {start(i)}, yhat0: {start(i)}}}" for i, nm in enumerate(names)]
    lines += [
        "  cases:                        # the control gain g_i(x) of each agent, per case",
        "    mixed:                      # control directions differ between agents",
    ]
    lines += [f"      {nm}: {'1 + 0.1*sin(x1)' if i % 2 == 0 else '-1 - 0.1*cos(x1)'}" for i, nm in enumerate(names)]
    return "\n".join(lines) + "\n"


def write_starter(name: str, folder: Path, *, agents: int = 3, order: int = 2, topology: str = "chain",
                  force: bool = False) -> Path:
    """Write ``NAME.yaml`` into ``folder``, atomically, refusing to replace a file unless ``force``.

    Parameters
    ----------
    name : str
        Plant name and file stem.
    folder : Path
        Where the file goes (the CLI passes the current folder).
    agents, order, topology
        As for :func:`starter_spec`.
    force : bool
        Replace an existing ``NAME.yaml``.

    Returns
    -------
    Path
        The file written.
    """
    text = starter_spec(name, agents=agents, order=order, topology=topology)
    path = folder / f"{name}.yaml"
    if path.is_dir():
        raise OutputError(f"{path} is a folder; --force replaces only a file: choose another NAME or move the "
                          "folder away")
    # lexists: a dangling symbolic link of that name is the user's too (exists() said no, and init
    # replaced the link without --force).
    if os.path.lexists(path) and not force:
        link = " (a symbolic link)" if path.is_symlink() else ""
        raise OutputError(f"{path} exists{link}; edit it, remove it, or pass --force to replace it")
    try:
        return replace_file(path, text)
    except OSError as exc:              # a full disk, an unwritable folder: nothing is left half-written
        raise OutputError(f"cannot write {path} ({exc.strerror or exc}); run synth init in a folder you "
                          "can write to") from None
