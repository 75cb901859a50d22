"""The communication model, by its old place: it is parsed with the spec, in
:mod:`synth.spec.network` (so that the spec package never imports this one)."""

from __future__ import annotations

from synth.spec.network import (
                                CLOCK_KEYS,
                                DELAY_KEYS,
                                DISTRIBUTIONS,
                                EDGE_KEYS,
                                KEYS,
                                LEADER,
                                LOSS_KEYS,
                                MAX_DELAY,
                                Clock,
                                Delay,
                                EdgeModel,
                                Loss,
                                NetworkModel,
                                load_network,
                                parse_network,
                                with_overrides,
)

__all__ = ["CLOCK_KEYS", "DELAY_KEYS", "DISTRIBUTIONS", "EDGE_KEYS", "KEYS", "LEADER", "LOSS_KEYS", "MAX_DELAY",
           "Clock", "Delay", "EdgeModel", "Loss", "NetworkModel", "load_network", "parse_network", "with_overrides"]
