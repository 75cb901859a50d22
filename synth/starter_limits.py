"""The choices of ``synth init`` that its parser shows in --help, apart from
:mod:`synth.spec.starter` so that the parser does not import the spec loader (and NumPy) for --help."""

from __future__ import annotations

__all__ = ["RING_MIN_AGENTS", "STARTER_MAX_ORDER", "TOPOLOGIES"]

TOPOLOGIES = ("chain", "star", "ring")
RING_MIN_AGENTS = 3        # a ring closes the chain back onto agent 1; with fewer agents it is the chain

# The highest order whose starter is measured to simulate and keep every funnel (N = 2, 3, 5, every
# topology, README). Orders 1..4 use the first numbers; at order 5 those stall the solver (20000 steps
# by t = 0.33 s, |u| 5e8), so orders 5 and 6 get gentler ones (_tuning). Past 6, write the spec from
# the order-6 starter and tune it.
STARTER_MAX_ORDER = 6
