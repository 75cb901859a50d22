"""The network between the agents of a sampled run: delay, loss, send periods and clocks.

:mod:`.model` parses and validates a ``network:`` mapping, :mod:`.channel` draws each edge's
packets from a seed, :mod:`.loop` runs the agents on their own clocks, and :mod:`.schema`
is the mapping's part of ``synth schema``.
"""

from __future__ import annotations

from synth.network.model import NetworkModel, parse_network, with_overrides

__all__ = ["NetworkModel", "parse_network", "with_overrides"]
