"""The keys of every mapping in a spec, required and optional, by section.

The validator (:mod:`synth.spec.model`) checks each mapping against this table and the JSON
Schema (:mod:`synth.spec.schema`) is built from it, so the two cannot disagree on which keys
exist. It sits below both so that neither imports the other.
"""

from __future__ import annotations

SECTIONS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    # section: (required keys, optional keys)
    "top": (frozenset({"name", "agents", "graph", "leader", "performance"}),
            frozenset({"order", "nussbaum", "u_max", "simulation", "description", "filter_law", "law",
                       "proof"})),
    "performance": (frozenset({"rho", "beta2", "iota", "lambda"}), frozenset()),
    "funnel": (frozenset({"p0", "pinf"}), frozenset()),
    "agent": (frozenset({"name", "d", "phi", "c", "gamma", "filter_c"}), frozenset({"gain", "u_max"})),
    "graph": (frozenset({"leader"}), frozenset({"edges"})),
    "edge": (frozenset({"from", "to"}), frozenset({"weight"})),
    "simulation": (frozenset({"agents", "cases"}), frozenset({"horizon", "reference", "network"})),
    # synth --proof eva: the interval of every input of step() (synth.spec.proof)
    "proof": (frozenset(), frozenset({"t", "dt", "x", "yhat", "y_nbr", "theta_hat", "chi", "w", "y0",
                                      "zeta"})),
    "agent_sim": (frozenset({"theta", "x0"}), frozenset({"yhat0", "theta_hat0", "chi0"})),
}
