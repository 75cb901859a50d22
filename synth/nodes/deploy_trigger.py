"""``deploy-test`` of a spec whose network is an event trigger and nothing else (no delay, loss,
send period or own clock; synth.compose refuses the rest): what the nodes are told, and the
host's run they are compared with.

Each node runs its agent's generated ``<P>_<agent>_trigger`` per out-edge before the filter
states of sample k go out (on those states, at t = k Ts, with the zbar of its last step), as the
host's networked loop asks the same C (synth.network.channel.Channel.offer); the plant process
relays to each agent the states its in-neighbours last SENT. The host's run is that networked
loop, whose applied u is recorded here (its u cannot be recomputed from the states: the law read
the values held, not the current ones), with the plants advanced over each period by the very
step the plant process runs (the sampled loop's, :func:`plant_step_function`): the loop's own
substep takes dt = t_k - t_(k-1), which differs from Ts in the last bit and, amplified by the
law over a few thousand samples, by 1e-10 in u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from synth.network.model import NetworkModel
from synth.simulate.networked import integrate_networked
from synth.simulate.records import Run
from synth.simulate.sampled import plant_step_function


@dataclass(frozen=True)
class EdgePackets:
    """One triggered edge: the packets its sender's node sent against the host's."""
    edge: str               # "agent3->agent1"
    sent: int               # the node's
    host_sent: int          # the host's networked run's
    asked: int              # samples at which the node's trigger decided
    host_asked: int

    @property
    def agree(self) -> bool:
        return self.sent == self.host_sent and self.asked == self.host_asked


def triggered_network(design) -> NetworkModel | None:
    """The spec's network when it has a trigger (what composes is synth.compose's), else None."""
    net = design.simulation.network if design.simulation is not None else None
    return net if net is not None and net.triggered else None


def out_edges(law) -> list[list[int]]:
    """Each agent's out-neighbours in index order: the order of its reply's send flags."""
    return [[i for i, a in enumerate(law.agents) if j in a.neighbors] for j in range(len(law.agents))]


def edge_values(net: NetworkModel, law) -> list[list[list[float]]]:
    """Per agent, per out-edge (in :func:`out_edges` order), the 8 values of its trigger: rule,
    threshold, sigma, floor, beta, theta, dwell, eta0 (an edge without a trigger sends at every
    sample, rule 0). The DDS nodes take them as ``--trigger``, the PIL harness as constants."""
    by_edge = {(e.sender, e.receiver): e.trigger for e in net.edges if e.sender is not None}
    out = []
    for j, receivers in enumerate(out_edges(law)):
        vals: list[list[float]] = []
        for i in receivers:
            t = by_edge.get((j, i))
            vals.append([0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0] if t is None else
                        [float(t.code), t.threshold, t.sigma, t.floor, t.beta, t.theta, t.dwell, t.eta0])
        out.append(vals)
    return out


def trigger_args(net: NetworkModel, law) -> list[list[str]]:
    """Per agent, its node's ``--trigger`` option (8 values per out-edge, hex floats), [] for
    an agent with no out-edge."""
    return [["--trigger", ",".join(float(v).hex() for e in edges for v in e)] if edges else []
            for edges in edge_values(net, law)]


class _Recording:
    """The C backend with every applied step's u and u command kept per agent (the networked
    loop steps each agent once per sample, in sample order)."""

    def __init__(self, be, N: int) -> None:
        self._be = be
        self.u: list[list[float]] = [[] for _ in range(N)]
        self.u_command: list[list[float]] = [[] for _ in range(N)]

    def step_agent(self, i: int, *args):
        res = self._be.step_agent(i, *args)
        self.u[i].append(float(res[1]))
        self.u_command[i].append(float(res[-1]))
        return res

    def __getattr__(self, name: str):
        return getattr(self._be, name)


def host_run(law, cl, be, names: tuple[str, ...], K: int, Ts: float, grid: np.ndarray, net: NetworkModel,
             summarize_rows) -> tuple[Run, np.ndarray, np.ndarray, dict[str, tuple[int, int]]]:
    """The host's networked run of K samples: the run, the applied u and the law's command per
    sample (K x N, NaN past a failure), and per edge label (sent, asked)."""
    rec = _Recording(be, len(names))
    G, reps, xi = plant_step_function(cl, Ts)

    def one_period(x: np.ndarray, t0: float, u: np.ndarray, dt: float) -> np.ndarray:
        # one clock and no delay: every interval between the loop's instants is one period
        assert abs(dt - Ts) <= 1e-9 * Ts, (dt, Ts)      # what synth.compose lets through
        z = np.concatenate([x, [t0], u])
        for _ in range(reps):
            z = np.asarray(G(z)).ravel()
        return z[:len(xi)]

    run, stats = integrate_networked(law, cl, rec, names, K * Ts, Ts, grid, net, summarize_rows=summarize_rows,
                                     plant_step=one_period)

    def table(rows: list[list[float]]) -> np.ndarray:
        a = np.full((K, len(rows)), np.nan)
        for i, r in enumerate(rows):
            a[:len(r), i] = r[:K]
        return a

    edges = {e["edge"]: (int(e["sent"]), int(e.get("periodic", e["sent"]))) for e in stats["edges"]}
    return run, table(rec.u), table(rec.u_command), edges


def parse_sent(text: str) -> dict[str, tuple[int, int]]:
    """A node's "sent <receiver> <packets> <asked>" lines: receiver -> (packets, asked)."""
    return {f[1]: (int(f[2]), int(f[3])) for f in (line.split() for line in text.splitlines())
            if len(f) == 4 and f[0] == "sent"}


def packets(names: tuple[str, ...], law, node_texts: dict[str, str],
            host: dict[str, tuple[int, int]]) -> tuple[EdgePackets, ...]:
    """Per edge j -> i of the graph, the node's packets against the host's."""
    out = []
    for j, receivers in enumerate(out_edges(law)):
        sent = parse_sent(node_texts[names[j]])
        for i in receivers:
            label = f"{names[j]}->{names[i]}"
            s, a = sent.get(names[i], (-1, -1))
            hs, ha = host.get(label, (-1, -1))
            out.append(EdgePackets(edge=label, sent=s, host_sent=hs, asked=a, host_asked=ha))
    return tuple(out)
