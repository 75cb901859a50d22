"""The JSON Schema of ``simulation.network`` (see :mod:`synth.spec.network` for its meaning).

Its keys come from the tables of :mod:`synth.network.model`, which the validator checks
against, so that the two cannot disagree on which keys exist.
"""

from __future__ import annotations

from typing import Any

from synth.spec.network import CLOCK_KEYS, DELAY_KEYS, DISTRIBUTIONS, EDGE_KEYS, KEYS, LOSS_KEYS, MAX_DELAY
from synth.spec.trigger import RULES, TRIGGER_KEYS

_SECONDS = {"type": "number", "minimum": 0, "maximum": MAX_DELAY}
_PROB = {"type": "number", "minimum": 0, "maximum": 1}


def _object(props: dict[str, Any], keys: frozenset[str], description: str) -> dict[str, Any]:
    if set(props) != set(keys):
        raise AssertionError(f"network schema disagrees with synth.network.model: {sorted(set(props) ^ set(keys))}")
    return {"type": "object", "properties": props, "additionalProperties": False, "description": description}


def network_schema() -> dict[str, Any]:
    delay = {"oneOf": [{**_SECONDS, "description": "a fixed delay in seconds"}, _object({
        "fixed": {**_SECONDS, "description": "the fixed part, s (default 0)"},
        "random": {**_SECONDS, "description": "uniform: the width of the random part; exponential: its mean (s)"},
        "distribution": {"enum": list(DISTRIBUTIONS), "description": "of the random part (default uniform)"},
    }, DELAY_KEYS, "a fixed delay plus a random part")],
             "description": f"each packet's delay, s: a number (fixed) or a mapping (fixed plus random), 0 to "
                            f"{MAX_DELAY:g} (default 0)"}
    loss = {"oneOf": [{**_PROB, "exclusiveMaximum": 1, "description": "drop probability per packet"}, _object({
        "model": {"enum": ["bernoulli", "gilbert-elliott"], "description": "independent, or two-state bursts"},
        "p": {**_PROB, "description": "bernoulli: drop probability per packet"},
        "p_gb": {**_PROB, "description": "gilbert-elliott: good -> bad per packet (default 0)"},
        "p_bg": {**_PROB, "description": "gilbert-elliott: bad -> good per packet (default 1)"},
        "loss_good": {**_PROB, "description": "gilbert-elliott: drop probability when good (default 0)"},
        "loss_bad": {**_PROB, "description": "gilbert-elliott: drop probability when bad (default 1)"},
    }, LOSS_KEYS, "a loss model")],
            "description": "drop probability per packet, 0 <= p < 1 (independent), or a loss model mapping "
                           "(default 0)"}
    nonneg = {"type": "number", "minimum": 0}
    trigger = _object({
        "rule": {"enum": list(RULES), "description": "fixed: e > threshold; relative: e > sigma |zbar| + floor; "
                 "dynamic: Girard's internal variable eta"},
        "threshold": {**nonneg, "description": "fixed: the largest error held"},
        "sigma": {**nonneg, "description": "relative, dynamic: error allowed per unit of |zbar|"},
        "floor": {**nonneg, "description": "relative, dynamic: error always allowed (0 needs a dwell)"},
        "beta": {"type": "number", "exclusiveMinimum": 0, "description": "dynamic: eta' = -beta eta + ... (default 1)"},
        "theta": {"type": "number", "exclusiveMinimum": 0, "description": "dynamic: send when eta + theta g < 0 "
                  "(default 1)"},
        "eta0": {**nonneg, "description": "dynamic: eta(0) (default 0)"},
        "dwell": {**_SECONDS, "description": "s: no packet within this time of the last one (default 0)"},
    }, TRIGGER_KEYS, "send only when the held value has drifted (event-triggered); default: every period")
    edge_props = {
        "period": {"type": "number", "exclusiveMinimum": 0,
                   "description": "s between packets: a whole multiple of the sender's sample period"},
        "delay": delay, "loss": loss,
        "reorder": {"type": "boolean", "description": "packets may overtake each other (default false)"},
        "trigger": trigger,
    }
    edge = _object(edge_props, EDGE_KEYS, "what one edge delivers")
    clock = _object({
        "sample_period": {"type": "number", "exclusiveMinimum": 0, "description": "this agent's period, s"},
        "offset": {**_SECONDS, "description": "this agent samples at offset + k sample_period (s)"},
        "trigger": trigger,
    }, CLOCK_KEYS, "an agent's clock, and the trigger of its out-edges")
    return _object({
        **edge_props,
        "seed": {"type": "integer", "minimum": 0, "description": "seed of every random draw (default 0)"},
        "agents": {"type": "object", "additionalProperties": clock, "description": "per-agent clocks"},
        "edges": {"type": "object", "propertyNames": {"pattern": "^[A-Za-z_][A-Za-z0-9_]*->[A-Za-z_][A-Za-z0-9_]*$"},
                  "additionalProperties": edge, "description": "per-edge overrides, FROM->TO"},
    }, KEYS, "the communication model of sampled runs: what each edge j -> i delivers")
