"""One directed edge's packets: seeded loss, delay and (optionally) reordering.

Each edge draws from its own generator, spawned from the model's seed and the edge's place in
:attr:`NetworkModel.edges`, so one seed gives the same pattern every time and a change on one
edge leaves the others' draws alone.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from synth.network.model import EdgeModel, NetworkModel
from synth.network.trigger import EdgeTrigger


@dataclass(frozen=True)
class EdgeStats:
    """What an edge did over a run."""
    edge: str               # "agent3->agent1", or "leader->agent3"
    sent: int
    lost: int
    late: int               # delivered only after the receiver had sampled once since it was sent
    stale: int              # overtaken: arrived after a newer packet and was dropped (reorder)
    max_age: float          # s: the oldest value the receiver used (its time - the value's send time)


def generators(model: NetworkModel) -> list[np.random.Generator]:
    seqs = np.random.SeedSequence(model.seed).spawn(len(model.edges))
    return [np.random.default_rng(s) for s in seqs]


class Channel:
    """Packets in flight on one edge and the value the receiver holds."""

    def __init__(self, edge: EdgeModel, every: int, rng: np.random.Generator, initial: np.ndarray) -> None:
        self.edge, self.every, self.rng = edge, every, rng
        self.queue: list[tuple[float, int, float, np.ndarray]] = []
        self.last_arrival = -math.inf
        self.bad = False                          # Gilbert-Elliott state
        self.held_seq, self.held_time, self.held = -1, 0.0, np.array(initial, dtype=float)
        self.last_read = -math.inf
        self.sent = self.lost = self.late = self.stale = 0
        self.max_age = 0.0
        self.pattern: list[bool] = []             # per packet sent: lost?
        self.trigger: EdgeTrigger | None = None   # send on events (synth.network.trigger)
        self.slots = 0                            # triggered: the periods at which it was asked
        self.times: list[float] = []              # triggered: the sender's clock at each packet

    def _lost(self) -> bool:
        loss = self.edge.loss
        if not loss.gilbert_elliott:
            return loss.p > 0.0 and bool(self.rng.random() < loss.p)
        p = loss.loss_bad if self.bad else loss.loss_good
        lost = p > 0.0 and bool(self.rng.random() < p)
        flip = loss.p_bg if self.bad else loss.p_gb
        if flip > 0.0 and self.rng.random() < flip:
            self.bad = not self.bad
        return lost

    def _delay(self) -> float:
        d = self.edge.delay
        if d.random == 0.0:
            return d.fixed
        extra = self.rng.uniform(0.0, d.random) if d.distribution == "uniform" else self.rng.exponential(d.random)
        return d.fixed + float(extra)

    def send(self, t: float, seq: int, value: np.ndarray) -> None:
        """The sender's sample ``seq`` at time t (only every ``every``-th sample goes out)."""
        if seq % self.every:
            return
        self.sent += 1
        lost = self._lost()
        self.pattern.append(lost)
        if lost:
            self.lost += 1
            return
        arrival = t + self._delay()
        if not self.edge.reorder:               # in send order: never before the previous one
            arrival = max(arrival, self.last_arrival)
            self.last_arrival = arrival
        heapq.heappush(self.queue, (arrival, seq, t, np.array(value, dtype=float)))

    def offer(self, t: float, seq: int, value: np.ndarray, local_t: float, dt: float, zbar: float) -> None:
        """The sender's sample ``seq`` at true time t (its own clock: local_t, period dt): periodic,
        :meth:`send`; triggered, at each due period the edge's trigger decides (on the sender's
        clock and its last step's zbar) and a packet carries the value it sent."""
        if self.trigger is None:
            self.send(t, seq, value)
            return
        if seq % self.every:
            return
        self.slots += 1
        if self.trigger(local_t, dt, value, zbar):
            self.times.append(local_t)
            self.send(t, seq, self.trigger.y_sent)

    def trigger_stats(self) -> dict:
        """A triggered edge's packets against the periodic ones and its inter-event times (the
        initial states, which the receiver holds from the start, count as sent at 0); {} when
        the edge is periodic, so that a periodic run's summary is as before."""
        if self.trigger is None:
            return {}
        gaps = np.diff([0.0, *self.times])
        return {"trigger": self.trigger.trigger.words(), "periodic": self.slots,
                "fraction": self.sent / self.slots if self.slots else 0.0,
                "min_interval": float(gaps.min()) if gaps.size else None,
                "mean_interval": float(gaps.mean()) if gaps.size else None}

    def deliver(self, t: float) -> None:
        """Every packet that has arrived by time t; a stale one never overwrites a newer one."""
        while self.queue and self.queue[0][0] <= t:
            _arr, seq, sent_at, value = heapq.heappop(self.queue)
            if sent_at <= self.last_read:
                self.late += 1
            if seq > self.held_seq:
                self.held_seq, self.held_time, self.held = seq, sent_at, value
            else:
                self.stale += 1

    def read(self, t: float) -> np.ndarray:
        """The value the receiver uses at its sample at t."""
        self.last_read = t
        self.max_age = max(self.max_age, t - self.held_time)
        return self.held

    def stats(self, names: tuple[str, ...]) -> EdgeStats:
        e = self.edge
        label = f"{'leader' if e.sender is None else names[e.sender]}->{names[e.receiver]}"
        return EdgeStats(edge=label, sent=self.sent, lost=self.lost, late=self.late, stale=self.stale,
                         max_age=self.max_age)
