"""Stage 1, spec: the YAML plant spec, parsed and validated (``PlantSpec``), then fixed at an
order n (``Design``). Expressions go through the whitelist parser of :mod:`synth.spec.expr`."""

from synth.spec.model import Agent, Case, Design, PlantSpec, Simulation, as_design, load_spec, loads_spec

__all__ = ["Agent", "Case", "Design", "PlantSpec", "Simulation", "as_design", "load_spec", "loads_spec"]
