"""``synth pil`` of a spec whose network is an event trigger and nothing else (synth.compose
refuses the rest): what the harness is told, and the host's run it is compared with.

The target runs, per out-edge, its sender's generated ``<P>_<agent>_trigger()`` before the
agents step (on the filter states of the sample, at t, with the zbar of the sender's last step),
keeps each edge's trigger state and so the filter states last sent, and steps every agent with
its in-neighbours' values last sent: what each DDS node and the plant process do in
``deploy-test`` (synth.nodes.deploy_trigger). The host's side of the PIL run is then the
synchronous sampled loop (the network lives on the target), and its reference is the host's
networked run that deploy-test compares with: same trigger C, same one-period plant step.
"""

from __future__ import annotations

import time
from dataclasses import asdict, replace

import numpy as np

from synth.analysis.bounds import guaranteed_bounds
from synth.network.model import NetworkModel
from synth.nodes.deploy_trigger import EdgePackets, host_run, out_edges
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.options import sample_count
from synth.simulate.signals import summarize, trajectory_signals


def untriggered(net: NetworkModel) -> NetworkModel:
    """The network with its triggers taken off: the synchronous one the host loop then runs
    (the target holds the values sent)."""
    return replace(net, edges=tuple(replace(e, trigger=None) for e in net.edges))


def host_reference(design, law, be, case: str, Ts: float, T: float, net: NetworkModel
                   ) -> tuple[dict[str, np.ndarray], dict[str, tuple[int, int]], float]:
    """The host's networked run of ``case`` over the PIL run's samples, as a PIL log (t, x, yhat,
    theta_hat, chi, u per sample, the states at the sample's start), its packets per edge label
    (sent, asked) and its wall time."""
    cl = build_closed_loop(law, case)
    names = tuple(a.name for a in design.agents)
    K = sample_count(Ts, T)
    grid = np.linspace(0.0, K * Ts, K + 1)       # every sample kept: each is compared
    bounds = guaranteed_bounds(design)
    wall = time.perf_counter()
    run, u_tab, _cmd, edges = host_run(law, cl, be, names, K, Ts, grid, net, lambda t, y: (
        summarize(names, trajectory_signals(design, law, cl, bounds, t, y, be), t)))
    wall = time.perf_counter() - wall
    ix = cl.layout.index_arrays()
    m = min(K, len(run.t))
    y = run.y[:m]
    log = {"t": run.t[:m], "x": y[:, ix["x"]], "yhat": y[:, ix["yhat"]],
           "theta_hat": np.where(ix["theta_hat"] >= 0, y[:, ix["theta_hat"]], 0.0), "chi": y[:, ix["chi"]],
           "u": u_tab[:m]}
    return log, edges, wall


def edge_packets(law, target: np.ndarray | None, host: dict[str, tuple[int, int]]) -> list[dict]:
    """Per edge j -> i (the harness's order), the target's packets and samples asked against the
    host's; ``target`` is the last reply's (n_edges x 2), None when no sample was answered."""
    names = [a.name for a in law.agents]
    out, e = [], 0
    for j, receivers in enumerate(out_edges(law)):
        for i in receivers:
            label = f"{names[j]}->{names[i]}"
            s, a = (int(target[e, 0]), int(target[e, 1])) if target is not None else (0, 0)
            hs, ha = host.get(label, (-1, -1))
            p = EdgePackets(edge=label, sent=s, host_sent=hs, asked=a, host_asked=ha)
            out.append({**asdict(p), "agree": p.agree})
            e += 1
    return out
