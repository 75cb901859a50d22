"""Campaign sweeps of ``network.trigger.sigma``, ``.dwell``, ``.floor`` and ``.threshold``.

A swept value is written over every edge the spec's ``simulation.network`` triggers (its own
``trigger:``, an agent's or an edge's: synth.spec.trigger), keeping each edge's rule and its other
numbers. The trigger's numbers are run-time parameters of the generated ``<P>_<agent>_trigger``
(synth.network.trigger), so a point needs no new derivation or build: the values travel in the
sample's draw (``network.trigger``) as delay and loss do. A point the spec's own validation would
refuse (a key the edge's rule does not take; a floor or threshold of 0 with no dwell, the Zeno
case) is refused up front, in one line, before anything runs.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from synth.campaign.config_schema import TRIGGER_PARAMETERS
from synth.errors import SpecError
from synth.spec.model import Design
from synth.spec.network import NetworkModel
from synth.spec.trigger import RULE_KEYS, Trigger

PREFIX = "network.trigger."


def trigger_values(point: dict[str, Any] | None) -> dict[str, float]:
    """The point's swept trigger numbers, by the trigger's own key names (sigma, dwell, ...)."""
    return {k[len(PREFIX):]: float(v) for k, v in (point or {}).items() if k in TRIGGER_PARAMETERS}


def _takes(rule: str, key: str) -> bool:
    return key == "dwell" or key in RULE_KEYS[rule]


def _with(t: Trigger, values: dict[str, float]) -> Trigger:
    kw: dict[str, Any] = dict(values)       # numbers only: never the rule
    return replace(t, **kw)


def apply_trigger(model: NetworkModel, values: dict[str, float]) -> NetworkModel:
    """Every triggered edge of ``model`` with ``values`` written over its trigger (checked up front
    by :func:`check_trigger_point`, so every key is one its rule takes)."""
    if not values:
        return model
    edges = tuple(replace(e, trigger=_with(e.trigger, values)) if e.trigger is not None else e
                  for e in model.edges)
    return replace(model, edges=edges)


def check_trigger_point(design: Design, point: dict[str, Any], path: str) -> None:
    """Refuse a point whose trigger numbers the spec's triggered edges cannot take."""
    values = trigger_values(point)
    if not values:
        return
    first = next(k for k in point if k in TRIGGER_PARAMETERS)
    fld = f"sweep.parameters.{first}"
    net = design.simulation.network if design.simulation is not None else None
    triggered = [e for e in (net.edges if net is not None else ()) if e.trigger is not None]
    if not triggered:
        raise SpecError(f"sweeps {first}, but the spec's simulation.network triggers no edge; give the spec "
                        "simulation.network.trigger (such as specs/paper_triggered.yaml) or drop this sweep",
                        path=path, field=fld)
    names = [a.name for a in design.agents]
    for e in triggered:
        t = e.trigger
        assert t is not None and e.sender is not None        # the leader's edges are never triggered
        edge = f"{names[e.sender]}->{names[e.receiver]}"
        for k in values:
            if not _takes(t.rule, k):
                raise SpecError(f"sweeps {PREFIX}{k}, but edge {edge} uses rule {t.rule}, which takes "
                                f"{', '.join(sorted(RULE_KEYS[t.rule]))} and dwell; sweep those",
                                path=path, field=f"sweep.parameters.{PREFIX}{k}")
        new = _with(t, values)
        level, name = (new.threshold, "threshold") if t.rule == "fixed" else (new.floor, "floor")
        if level == 0.0 and new.dwell == 0.0:
            shown = ", ".join(f"{PREFIX}{k} = {v:g}" for k, v in values.items())
            raise SpecError(f"the sweep point {shown} gives edge {edge} a {name} of 0 with no dwell, which sends "
                            f"at every sample once the agents agree (Zeno behaviour); sweep {name} > 0 or "
                            "dwell > 0", path=path, field=fld)


def replay_trigger(m: dict[str, Any], values: dict[str, float]) -> None:
    """Write ``values`` into every ``trigger:`` mapping of a spec's network mapping ``m`` (the
    network's, each agent's, each edge's), as far as its rule takes them."""
    found = [m.get("trigger")]
    for section in ("agents", "edges"):
        found += [v.get("trigger") for v in (m.get(section) or {}).values() if isinstance(v, dict)]
    for t in found:
        if isinstance(t, dict) and t.get("rule") in RULE_KEYS:
            t.update({k: v for k, v in values.items() if _takes(t["rule"], k)})
