"""What ``synth tune`` may change: the table of tunable design parameters.

Every parameter is tuned as a *factor* on the spec's own values (factor 1 is the spec as written),
so that one number moves a whole set of gains and keeps the user's ratios between agents and
steps: ``c`` multiplies every c_{i,k}, ``gamma`` every entry of every Gamma_i, ``filter_c`` every
agent's filter gain. A law's own parameters are tuned as ``law.NAME``: every positive parameter a family
lists (``law.omega_n`` of command-filtered), and any positive number the spec's ``law:`` mapping
gives (a saturation strategy's gain such as ``c_lambda``), so a new family or strategy parameter is
tunable without an edit here (:data:`FIXED_LAW_KEYS` are never tuned). The performance funnels
(rho, beta_2, lambda, iota) are never in the table: they are the user's requirement.

Adding a parameter of another kind is one entry of :data:`TUNABLES`: its name, what it is, its
default factor range, whether a spec has it and how a factor is written into the spec's data.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from synth import families
from synth.families.saturation import C_LAMBDA, C_LAMBDA_DEFAULT

# The default search range of every factor: a decade either side of the spec's value, log-uniform.
DEFAULT_LOW = 0.1
DEFAULT_HIGH = 10.0
SIGNIFICANT = 6         # digits a tuned value is rounded to before it is simulated (tuned.yaml holds it)


def rounded(v: float) -> float:
    """``v`` to :data:`SIGNIFICANT` digits: the value simulated is the one tuned.yaml holds."""
    return float(f"{v:.{SIGNIFICANT}g}")


def _scaled(value: Any, factor: float) -> Any:
    """A number, a list of numbers or a matrix, every entry times ``factor`` (rounded)."""
    if isinstance(value, list):
        return [_scaled(v, factor) for v in value]
    return rounded(float(value) * factor)


@dataclass(frozen=True)
class Tunable:
    """One tunable parameter.

    Attributes
    ----------
    name : str
        Its key under ``parameters:`` in TUNE.yaml and in tune.json.
    what : str
        One line for the docs and tune.md.
    present : callable
        ``present(data) -> bool``: the spec's data (plain dicts) has this parameter.
    apply : callable
        ``apply(data, factor)``: write the factor into the data in place.
    low, high : float
        The default factor range.
    """
    name: str
    what: str
    present: Callable[[dict], bool]
    apply: Callable[[dict, float], None]
    low: float = DEFAULT_LOW
    high: float = DEFAULT_HIGH


def _agent_field(key: str) -> tuple[Callable[[dict], bool], Callable[[dict, float], None]]:
    def present(data: dict) -> bool:
        return bool(data.get("agents")) and all(isinstance(a, dict) and key in a for a in data["agents"])

    def apply(data: dict, factor: float) -> None:
        for a in data["agents"]:
            a[key] = _scaled(a[key], factor)
    return present, apply


def _family_of(data: dict) -> families.Family:
    law = data.get("law", families.DEFAULT)
    name = law.get("family") if isinstance(law, dict) else law
    return families.get(str(name))


# Keys of a ``law:`` mapping that are not gains: the family, a known sign, the step funnels (a
# requirement, like the performance funnels) and the saturation strategy's name.
FIXED_LAW_KEYS = frozenset({"family", "direction", "funnels", "saturation"})
LAW_KEY = re.compile(r"law\.([A-Za-z_][A-Za-z0-9_]*)")


def _written(data: dict, key: str) -> bool:
    """The spec's ``law:`` mapping gives ``key`` as a positive number."""
    law = data.get("law")
    v = law.get(key) if isinstance(law, dict) else None
    return key not in FIXED_LAW_KEYS and isinstance(v, int | float) and not isinstance(v, bool) and v > 0


def _strategy_params(data: dict) -> dict[str, float]:
    """The positive parameters the law's saturation strategy adds, with their defaults: the
    auxiliary system's pole c_lambda on the tuning-function laws (command-filtered has none)."""
    law = data.get("law")
    if not (isinstance(law, dict) and law.get("saturation") == "auxiliary"):
        return {}
    return {C_LAMBDA: C_LAMBDA_DEFAULT} if _family_of(data).recursion == "tuning-functions" else {}


def _law_param(key: str) -> tuple[Callable[[dict], bool], Callable[[dict, float], None]]:
    def present(data: dict) -> bool:
        fam = _family_of(data)
        return (key in fam.params and key in fam.positive) or key in _strategy_params(data) or _written(data, key)

    def apply(data: dict, factor: float) -> None:
        fam = _family_of(data)
        law = data.get("law", families.DEFAULT)
        m = dict(law) if isinstance(law, dict) else {"family": fam.name}
        default = {**fam.params, **_strategy_params(data)}
        m[key] = rounded(float(m[key] if key in m else default[key]) * factor)
        data["law"] = m
    return present, apply


TUNABLES: tuple[Tunable, ...] = (
    Tunable("c", "every agent's step gains c_{i,k}", *_agent_field("c")),
    Tunable("gamma", "every agent's adaptation gain Gamma_i (each entry)", *_agent_field("gamma")),
    Tunable("filter_c", "every agent's distributed-filter gain c_i", *_agent_field("filter_c")),
)


def law_tunables() -> tuple[Tunable, ...]:
    """``law.NAME`` for every positive parameter of every registered family."""
    seen: dict[str, Tunable] = {}
    for fam in families.families().values():
        for key in fam.params:
            if key in fam.positive and f"law.{key}" not in seen:
                seen[f"law.{key}"] = Tunable(f"law.{key}", f"the law's own parameter {key} (families that take it)",
                                             *_law_param(key))
    return tuple(seen.values())


def all_tunables() -> dict[str, Tunable]:
    """Every tunable parameter known without a spec by name, the table's first (``law.NAME`` of a
    parameter only a spec's ``law:`` mapping gives is found by :func:`tunable`)."""
    return {t.name: t for t in TUNABLES + law_tunables()}


def tunable(name: str) -> Tunable:
    """The parameter called ``name``: the table's, or ``law.NAME`` of any law parameter (KeyError:
    no such parameter)."""
    t = all_tunables().get(name)
    m = LAW_KEY.fullmatch(name)
    if t is None and m is not None and m.group(1) not in FIXED_LAW_KEYS:
        t = Tunable(name, f"the law's own parameter {m.group(1)}", *_law_param(m.group(1)))
    if t is None:
        raise KeyError(name)
    return t


def tunables_of(data: dict) -> tuple[Tunable, ...]:
    """The parameters this spec's data has (what ``synth tune`` tunes by default)."""
    found = [t for t in all_tunables().values() if t.present(data)]
    law = data.get("law")
    keys = set(law) | set(_strategy_params(data)) if isinstance(law, dict) else set()
    for key in sorted(keys):
        if key in FIXED_LAW_KEYS or not LAW_KEY.fullmatch(f"law.{key}"):
            continue
        t = tunable(f"law.{key}")
        if t.name not in {f.name for f in found} and t.present(data):
            found.append(t)
    return tuple(found)


def spec_value(data: dict, name: str) -> Any:
    """The spec's own value of a parameter, for tune.md (per agent for agent fields)."""
    if name.startswith("law."):
        fam = _family_of(data)
        law = data.get("law")
        key = name[4:]
        return (law.get(key) if isinstance(law, dict) and key in law else fam.params.get(key))
    return [a.get(name) for a in data.get("agents", [])]
