"""A network on one clock as a lag table, for the compiled sampled loop.

When every agent samples on the run's own period with no offset, what edge j -> i delivers at
sample k is the sender's filter state of some earlier sample m(k) <= k: the newest packet that
has arrived by k Ts, or sample 0's value (the initial filter states) before the first. The
packets depend on the seed and the model only, never on the states, so m(k) is drawn here
before the run, with the same channels (and the same draws, in the same order) as the event
loop of :mod:`synth.simulate.networked`; the compiled loop then reads yhat_j(m(k)) from a history of
the last few samples. The two paths agree (tests/test_network.py).
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from synth.errors import SpecError
from synth.network.channel import Channel, generators
from synth.network.model import NetworkModel

# The table is E x K int32, drawn packet by packet in Python (about 10 us an entry, measured):
# a 23-agent complete graph at Ts = 1e-5 s over 20 s asked for 3.8 GiB, or an hour of drawing.
MAX_LAG_CELLS = 20_000_000          # 76 MiB, a few minutes of drawing


def check_lag_table(n_edges: int, K: int) -> None:
    """Refuse, before anything is allocated, a lag table beyond :data:`MAX_LAG_CELLS`."""
    cells = n_edges * K
    if cells > MAX_LAG_CELLS:
        raise SpecError(f"the network's lag table would hold {n_edges} edges x {K} samples = {cells:.3g} entries "
                        f"({cells * 4 / 2 ** 20:.0f} MiB, about {cells * 1e-5 / 60:.0f} min of drawing packets), "
                        f"beyond the cap of {MAX_LAG_CELLS:.3g}; shorten the horizon to at most "
                        f"{MAX_LAG_CELLS // max(n_edges, 1)} samples, lengthen --sample-period, or give the "
                        "network fewer edges", field="--horizon")


def one_clock(model: NetworkModel, Ts: float) -> bool:
    """True when every agent samples at k Ts (no own period, no offset)."""
    return all((c.sample_period is None or c.sample_period == Ts) and c.offset == 0.0 for c in model.clocks)


def edge_order(model: NetworkModel, in_neighbors: list[tuple[int, ...]], y0_input: list[bool]):
    """The model's edges in the compiled loop's order: each agent's in-neighbours in y_nbr
    order, then the leader edges of the pinned agents under ``leader: input``."""
    by_key = {(e.sender, e.receiver): (k, e) for k, e in enumerate(model.edges)}
    order = [by_key[(j, i)] for i, nb in enumerate(in_neighbors) for j in nb]
    order += [by_key[(None, i)] for i, yi in enumerate(y0_input) if yi and (None, i) in by_key]
    return order


def lag_table(model: NetworkModel, Ts: float, K: int, in_neighbors: list[tuple[int, ...]],
              y0_input: list[bool], names: tuple[str, ...]) -> tuple[np.ndarray, dict]:
    """(lags, statistics): lags[e, k] = k - m(k) for every edge e of :func:`edge_order` and
    sample k < K, and the seed and per-edge statistics for summary.json."""
    order = edge_order(model, in_neighbors, y0_input)
    check_lag_table(len(order), K)
    rngs = generators(model)
    lags = np.zeros((len(order), K), dtype=np.int32)
    stats = {}
    dummy = np.zeros(0)
    for row, (k_model, e) in enumerate(order):
        ch = Channel(e, model.send_every(e, Ts), rngs[k_model], dummy)
        lag = lags[row]
        for k in range(K):
            t = k * Ts
            ch.send(t, k, dummy)
            ch.deliver(t)
            ch.read(t)
            lag[k] = k - max(ch.held_seq, 0)
        stats[k_model] = asdict(ch.stats(names))
    # summary.json lists the edges in the model's order, as the event loop does
    by_receiver = sorted(stats, key=lambda k: (model.edges[k].receiver, k))
    return lags, {"seed": model.seed, "edges": [stats[k] for k in by_receiver]}
