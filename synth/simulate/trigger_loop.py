"""An event trigger in the compiled sampled loop: a network whose only departure from the
synchronous run is when it sends (no delay, loss, send period or own clock).

The loop's C (templates/sim/sampled_loop.c.j2) calls, at each sample k and before any agent
steps, each sender's generated ``<P>_<agent>_trigger()`` once per triggered out-edge, on the
filter states of the sample, at t = k Ts, with the zbar of the sender's last step (0 before the
first): what the DDS nodes (synth.nodes.deploy_trigger), the PIL harness (synth.pil.trigger)
and the networked event loop (synth.network.channel.Channel.offer) do. Each edge's trigger
state (the value last sent: what the receiver holds) lives in the tables here and persists
between the loop's blocks; the receiver's step reads it. The C counts each edge's packets and
the samples it was asked, keeps each packet's time and the oldest value the receiver used, and
:meth:`TriggerTables.network_stats` words them as the event loop's summary does.
"""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np

from synth.network.model import NetworkModel
from synth.network.trigger import structs
from synth.simulate.closed_loop import ClosedLoop
from synth.simulate.options import sample_count
from synth.simulate.records import Run
from synth.simulate.sampled import integrate_sampled
from synth.spec.trigger import Trigger


def compiled_trigger(net: NetworkModel, Ts: float) -> bool:
    """True when the network is an event trigger and nothing else: the compiled loop runs it."""
    return net.triggered and replace(net, edges=tuple(replace(e, trigger=None) for e in net.edges)).is_ideal(Ts)


class TriggerTables:
    """The triggered edges of a run of K samples: their parameters and states (the C's
    ``<P>_trigger_params`` / ``<P>_trigger_state``), each agent's last zbar, and per edge the
    packets, the samples asked, the packets' times and the oldest value used."""

    def __init__(self, cl: ClosedLoop, be, net: NetworkModel, K: int) -> None:
        L = cl.layout
        self.net, self.K = net, K
        trig: list[tuple[int, int, int, Trigger]] = [(k, e.sender, e.receiver, e.trigger)
                                                    for k, e in enumerate(net.edges)
                                                    if e.sender is not None and e.trigger is not None]
        self.edges = tuple((j, i) for _, j, i, _ in trig)
        self._row = {k: q for q, (k, *_) in enumerate(trig)}
        Params, State = structs(be.mod.real, L.n)
        E = len(trig)
        self.params = (Params * E)(*(Params(t.code, t.threshold, t.sigma, t.floor, t.beta, t.theta, t.dwell)
                                     for *_, t in trig))
        self.state = (State * E)()
        for q, (_, j, _, t) in enumerate(trig):     # the receivers hold the sender's initial filter states
            self.state[q].y_sent[:] = [float(v) for v in cl.x0[L.yhat(j)]]
            self.state[q].t_sent, self.state[q].eta = 0.0, t.eta0
        self.zlast = np.zeros(L.N)
        self.count = np.zeros(2 * E, dtype=np.int64)
        self.times = np.zeros(E * max(K, 1))
        self.max_age = np.zeros(E)

    def arguments(self) -> tuple:
        """The loop's trailing arguments (the arrays are updated in place)."""
        pd = ctypes.POINTER(ctypes.c_double)
        return (ctypes.cast(self.params, ctypes.c_void_p), ctypes.cast(self.state, ctypes.c_void_p),
                self.zlast.ctypes.data_as(pd), self.count.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)),
                self.times.ctypes.data_as(pd), self.max_age.ctypes.data_as(pd))

    def _triggered_edge(self, q: int, label: str, words: str) -> dict:
        sent, slots = int(self.count[2 * q]), int(self.count[2 * q + 1])
        # the initial states, which the receiver holds from the start, count as sent at 0 (Channel.trigger_stats)
        gaps = np.diff(np.concatenate([[0.0], self.times[q * self.K:q * self.K + sent]]))
        return {"edge": label, "sent": sent, "lost": 0, "late": 0, "stale": 0, "max_age": float(self.max_age[q]),
                "trigger": words, "periodic": slots, "fraction": sent / slots if slots else 0.0,
                "min_interval": float(gaps.min()) if gaps.size else None,
                "mean_interval": float(gaps.mean()) if gaps.size else None}

    def network_stats(self, names: tuple[str, ...], samples: int) -> dict:
        """The seed and per-edge statistics for summary.json, in the event loop's order and words;
        ``samples``: the samples whose packets went out (an edge without a trigger sends at each)."""
        out = []
        edges = self.net.edges
        for k in sorted(range(len(edges)), key=lambda k: (edges[k].receiver, k)):
            e = edges[k]
            label = f"{'leader' if e.sender is None else names[e.sender]}->{names[e.receiver]}"
            if k in self._row:
                assert e.trigger is not None
                out.append(self._triggered_edge(self._row[k], label, e.trigger.words()))
            else:
                out.append({"edge": label, "sent": samples, "lost": 0, "late": 0, "stale": 0, "max_age": 0.0})
        return {"seed": self.net.seed, "edges": out}


def integrate_triggered(design, law, cl: ClosedLoop, be, names: tuple[str, ...], T: float, Ts: float,
                        grid: np.ndarray, net: NetworkModel, *, quiet: bool, desc: str, progress,
                        summarize_rows) -> tuple[Run, dict]:
    """The compiled sampled loop of a triggered network (:func:`compiled_trigger`): the run and
    the network's statistics, as :func:`synth.simulate.networked.integrate_networked` gives them."""
    trig = TriggerTables(cl, be, net, sample_count(Ts, T))
    run = integrate_sampled(design, law, cl, be, names, T, Ts, grid, quiet=quiet, desc=desc, loop="compiled",
                            progress=progress, summarize_rows=summarize_rows, trig=trig)
    samples = run.stats.steps + (run.failure is not None)
    return run, trig.network_stats(names, samples)
