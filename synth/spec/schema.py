"""A JSON Schema (draft 2020-12) of the plant spec, for editors' completion and checking.

The keys of every mapping, and which are required, come from :data:`synth.spec.fields.SECTIONS`,
the table the validator itself checks against; the limits (order, dimensions, magnitudes) are
the validator's constants. What JSON Schema cannot say (expressions are parsed by the whitelist
parser, the graph must reach every agent, p0 > pinf, ...) stays with ``synth`` itself: a spec the
schema accepts can still be refused, with a located message, but never the other way round.
"""

from __future__ import annotations

from typing import Any

from synth.spec.fields import SECTIONS
from synth.spec.model import MAX_AGENTS, MAX_DIM, MAX_MAGNITUDE, MAX_ORDER, MIN_FUNNEL, MIN_HORIZON
from synth.spec.network_schema import network_schema

_IDENT = "^[A-Za-z_][A-Za-z0-9_]{0,31}$"
_NUM = {"type": "number", "minimum": -MAX_MAGNITUDE, "maximum": MAX_MAGNITUDE}
_POS = {"type": "number", "exclusiveMinimum": 0, "maximum": MAX_MAGNITUDE}
_EXPR = {"type": ["string", "number"], "description": "an expression: numbers, + - * / **, sin cos exp ..."}
_VEC = {"oneOf": [_NUM, {"type": "array", "items": _NUM, "minItems": 1}]}
_POS_VEC = {"oneOf": [_POS, {"type": "array", "items": _POS, "minItems": 1}]}


def _section(name: str, props: dict[str, Any], description: str, **extra: Any) -> dict[str, Any]:
    required, optional = SECTIONS[name]
    # Every key the validator knows has a schema here, and no other: a key added to the table
    # without a schema (or the reverse) fails here, not in a user's editor.
    if set(props) != required | optional:
        raise AssertionError(f"schema section {name!r} disagrees with synth.spec.fields: "
                             f"{sorted(set(props) ^ (required | optional))}")
    return {"type": "object", "description": description, "properties": props,
            "required": sorted(required), "additionalProperties": False, **extra}


# long: one literal JSON Schema, section by section, read top to bottom like the spec it describes.
def spec_schema() -> dict[str, Any]:
    """The JSON Schema of a plant spec (YAML read as JSON).

    Returns
    -------
    dict
        A draft 2020-12 JSON Schema; ``json.dumps(spec_schema(), indent=2)`` is what
        ``synth schema`` prints.
    """
    funnel = _section("funnel", {
        "p0": {**_POS, "description": "value at t = 0; the initial error must lie inside"},
        "pinf": {**_POS, "minimum": MIN_FUNNEL, "description": "limit as t -> infinity (0 < pinf < p0)"},
    }, "an exponential funnel (p0 - pinf) exp(-iota t) + pinf")
    agent = _section("agent", {
        "name": {"type": "string", "pattern": _IDENT, "description": "C identifier of the agent"},
        "d": {"type": "integer", "minimum": 1, "maximum": MAX_DIM, "description": "number of unknown parameters"},
        "phi": {"type": "object", "description": "regressor phi_k per step k (1, 2, ...) or 'k' for any step",
                "minProperties": 1,
                "patternProperties": {"^([1-9][0-9]?|k)$": {"oneOf": [_EXPR, {"type": "array", "items": _EXPR}]}},
                "additionalProperties": False},
        "c": {**_POS_VEC, "description": "backstepping gains c_k: one for every step, or n"},
        "gamma": {"oneOf": [_POS_VEC, {"type": "array", "items": {"type": "array", "items": _NUM}}],
                  "description": "adaptation gain Gamma: a number, its diagonal, or a symmetric d x d matrix"},
        "filter_c": {**_POS, "description": "gain of the reference filter chain"},
        "gain": {**_EXPR, "description": "nominal control gain b_i(x1..xn, t) of the known-gain law families"},
        "u_max": {**_POS, "description": "this agent's actuator limit |u_i| <= u_max (overrides the global u_max)"},
    }, "one agent's plant and gains")
    edge = _section("edge", {
        "from": {"type": "string", "description": "the agent that is heard"},
        "to": {"type": "string", "description": "the agent that hears it"},
        "weight": {**_POS, "description": "a_ij (default 1)"},
    }, "a directed edge of the communication graph")
    graph = _section("graph", {
        "leader": {"type": "object", "minProperties": 1, "additionalProperties": _POS,
                   "description": "pinning gains b_i of the agents that hear the leader"},
        "edges": {"type": ["array", "null"], "items": edge,
                  "description": "the directed edges FROM -> TO (TO hears FROM); none: only the leader's"},
    }, "the communication graph; every agent needs a directed path from the leader")
    agent_sim = _section("agent_sim", {
        "theta": {**_VEC, "description": "the true parameters (d numbers)"},
        "x0": {**_VEC, "description": "x1(0) .. xn(0)"},
        "yhat0": {**_VEC, "description": "filter state at t = 0 (default zeros)"},
        "theta_hat0": {**_VEC, "description": "estimate at t = 0 (default zeros)"},
        "chi0": {**_NUM, "description": "Nussbaum argument at t = 0 (default 0)"},
    }, "one agent's true parameters and initial state")
    simulation = _section("simulation", {
        "horizon": {**_POS, "minimum": MIN_HORIZON, "description": "simulated time in seconds (default 20)"},
        "reference": {**_EXPR, "description": "with `leader: input`: the y0(t) the simulator feeds in"},
        "network": network_schema(),
        "agents": {"type": "object", "additionalProperties": agent_sim,
                   "description": "every agent's true parameters and initial state, by agent name"},
        "cases": {"type": "object", "minProperties": 1,
                  "description": "the simulated cases by name (a C identifier), each the true g_i(x, t) of every "
                                 "agent: an expression of x1..xn and t, nonzero",
                  "propertyNames": {"pattern": _IDENT},
                  "additionalProperties": {"type": "object", "additionalProperties": _EXPR,
                                           "description": "the control gain g_i(x) of every agent"}},
    }, "the closed-loop simulation")
    performance = _section("performance", {
        "rho": funnel, "beta2": funnel,
        "iota": {**_POS, "description": "decay rate of the funnels"},
        "lambda": {**_POS, "description": "rate of zbar's filter (lambda > iota)"},
    }, "the prescribed-performance funnels")
    interval = {"type": "array", "items": _NUM, "minItems": 2, "maxItems": 2,
                "description": "[lo, hi], lo < hi"}
    proof = _section("proof", {**{key: interval for key in SECTIONS["proof"][1] - {"zeta"}},
                               "zeta": {"type": "number", "exclusiveMinimum": 0, "maximum": 1,
                                        "description": "the proven funnel: |zeta| < zeta (default 1)"}},
                     "synth --proof eva: the interval of every input of step() (docs/reliability.md)")
    top = _section("top", {
        "name": {"type": "string", "pattern": _IDENT, "description": "plant name, prefix of every C symbol"},
        "description": {"type": "string", "description": "free text for the report and the headers"},
        "order": {"type": ["integer", "null"], "minimum": 1, "maximum": MAX_ORDER,
                  "description": "system order n (leave out to pass --order N)"},
        "leader": {**_EXPR, "description": "the leader's output y0(t), or `input` (fed at run time)"},
        "nussbaum": {**_EXPR, "description": "Nussbaum function N(chi), an expression of chi whose running "
                                              "integral swings unboundedly both ways (default "
                                              "exp(chi**2)*sin(pi*chi/2)); checked numerically"},
        "filter_law": {"enum": ["proof", "printed"],
                       "description": "the filter input: proof (M O, eqs. 9 and 12; default) or printed (eq. 7)"},
        "law": {"oneOf": [{"type": "string"},
                          {"type": "object", "required": ["family"],
                           "properties": {"family": {"type": "string", "description": "the family's name; its "
                                                     "parameters are in the table of law families below"},
                                          "saturation": {"enum": ["auxiliary", "smooth"],
                                                         "description": "make the law respect u_max "
                                                                        "(docs/saturation.md)"},
                                          "c_lambda": {**_POS, "description": "the auxiliary system's pole"}}}],
                "description": "the tracking-law family: a name (default paper), or {family: NAME, ...parameters}"},
        "u_max": {"oneOf": [_POS, {"type": "null"}], "description": "optional actuator limit |u| <= u_max"},
        "performance": performance,
        "agents": {"type": "array", "items": agent, "minItems": 1, "maxItems": MAX_AGENTS,
                   "description": f"the agents, 1 to {MAX_AGENTS}, in the network's order"},
        "graph": graph,
        "simulation": simulation,
        "proof": proof,
    }, "a synth plant spec")
    return {"$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": "synth plant spec", **top}
