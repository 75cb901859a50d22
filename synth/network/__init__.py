"""The network between the agents of a sampled run: delay, loss, send periods and clocks.

The ``network:`` mapping is parsed with the spec (:mod:`synth.spec.network`, re-exported by
:mod:`.model`); :mod:`.channel` draws each edge's packets from a seed; the sampled loops run
it (:mod:`synth.simulate.lags` on one clock, :mod:`synth.simulate.networked` on the agents'
own clocks).
"""

from __future__ import annotations

from synth.network.model import NetworkModel, parse_network, with_overrides

__all__ = ["NetworkModel", "parse_network", "with_overrides"]
