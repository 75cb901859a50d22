"""The campaign.yaml schema: its sweepable parameters, its mappings' keys and each key's meaning.

:mod:`synth.campaign.config` validates against this table and docs/ prints its reference from
it (docs/gen_reference.py), so the two cannot disagree on which keys exist.
"""

from __future__ import annotations

DESIGN_PARAMETERS = ("c", "gamma", "filter_c", "rho.pinf", "beta2.pinf", "lambda", "u_max", "nussbaum", "law")
# Swept as lists of strings only (a Nussbaum function of chi; a tracking-law family's name).
TEXT_PARAMETERS = ("nussbaum", "law")
# The trigger's numbers, written over every triggered edge of the spec's network (synth.spec.trigger);
# like the other network parameters they travel in the draw and need no new build.
TRIGGER_PARAMETERS = ("network.trigger.sigma", "network.trigger.dwell", "network.trigger.floor",
                      "network.trigger.threshold")
NETWORK_PARAMETERS = ("network.delay", "network.loss", "network.period") + TRIGGER_PARAMETERS
SWEEP_PARAMETERS = DESIGN_PARAMETERS + ("sample_period",) + NETWORK_PARAMETERS
MAX_SAMPLES = 1_000_000

# Every mapping of campaign.yaml: (required keys, optional keys), and each key's meaning. The
# validator below checks each mapping against this table and docs/ prints its reference from
# it (docs/gen_reference.py), so the two cannot disagree on which keys exist.
SECTIONS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "": (frozenset({"samples", "seed", "horizon"}), frozenset({"backend", "cases", "draws", "sweep", "max_steps"})),
    "draws": (frozenset(), frozenset({"theta", "g", "initial", "noise", "sample_period", "network"})),
    "draws.theta": (frozenset({"dist", "spread"}), frozenset()),
    "draws.g": (frozenset({"family"}), frozenset({"low", "high", "both_signs", "amplitude", "omega"})),
    "draws.initial": (frozenset({"fraction"}), frozenset()),
    "draws.noise": (frozenset({"sigma"}), frozenset()),
    "draws.network": (frozenset(), frozenset({"delay", "loss"})),
    "sweep": (frozenset({"parameters"}), frozenset({"mode", "points"})),
}
DESCRIPTIONS: dict[str, str] = {
    "samples": "random draws per design point (1..1000000; --samples overrides it)",
    "seed": "the master seed: sample k's draws depend on (seed, k) only",
    "horizon": "simulated seconds per sample",
    "backend": "c (the generated C, built once per design; default) or casadi",
    "cases": "the spec's cases whose g a sample starts from (default: all)",
    "max_steps": "solver steps per sample; past it the sample fails with \"step limit\"",
    "draws": "what is drawn per sample; every entry is optional",
    "draws.theta": "the true parameters: uniform: theta (1 + U(-s, s)); normal: theta (1 + s N(0, 1))",
    "draws.theta.dist": "none, uniform or normal",
    "draws.theta.spread": "s, the relative spread (0..10)",
    "draws.g": "the control gain g of a sample",
    "draws.g.family": "none; scale: g = a g_spec(x, t), a ~ U(low, high); "
                      "smooth: g = sign (a + b sin(w t + p)), b = amplitude a, w ~ U(0, omega)",
    "draws.g.low": "lower end of a's range (> 0; default 1)",
    "draws.g.high": "upper end of a's range (>= low; default low)",
    "draws.g.both_signs": "scale: a random sign too (default false)",
    "draws.g.amplitude": "smooth: b = amplitude a, 0 <= amplitude < 1 keeps the sign (default 0.2)",
    "draws.g.omega": "smooth: w ~ U(0, omega), rad/s (default 1)",
    "draws.initial": "draw yhat(0) and x(0) inside a fraction of each initial funnel",
    "draws.initial.fraction": "that fraction (0..0.99)",
    "draws.noise": "Gaussian noise on the sampled x (needs a sample period)",
    "draws.noise.sigma": "its standard deviation",
    "draws.sample_period": "Ts of the firmware, s; absent: continuous-time controllers",
    "draws.network": "every edge's delay and loss drawn per sample on the spec's simulation.network "
                     "(or an ideal one); needs a sample period",
    "draws.network.delay": "s: a number, or {low, high} drawn uniformly",
    "draws.network.loss": "drop probability below 1: a number, or {low, high} drawn uniformly",
    "sweep": "design points; every point gets `samples` draws",
    "sweep.mode": "grid (every combination; default) or random (`points` draws in [low, high])",
    "sweep.points": "random only: the number of design points",
    "sweep.parameters": "name: a list of values (grid), or {low, high} (random; not nussbaum or law); "
                        "names: " + ", ".join(SWEEP_PARAMETERS),
}
MAX_POINTS = 10_000
MAX_HORIZON = 1e4
