"""The registry of tracking-law families: every module of this package that defines ``FAMILY``.

Adding a family is one module here (``tuning_functions.py`` is the smallest example): it
names its error transform and input channel (:mod:`synth.law.strategies`) and states its
steps, its controller states and its certificate. Nothing else is edited: the spec's
``law:`` key, the derivation, the C, ``synth eval`` and the report read the family from here.
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import cache

from synth.families.base import Family

DEFAULT = "paper"

__all__ = ["DEFAULT", "Family", "families", "get", "names", "of"]


@cache
def families() -> dict[str, Family]:
    """Every family by name, the default first and then alphabetically."""
    found: dict[str, Family] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name == "base" or info.name.startswith("_"):
            continue
        family = getattr(importlib.import_module(f"{__name__}.{info.name}"), "FAMILY", None)
        if isinstance(family, Family):
            if family.name in found:
                raise ValueError(f"two law families are named {family.name!r}")
            found[family.name] = family
    return {DEFAULT: found[DEFAULT], **{k: v for k, v in sorted(found.items()) if k != DEFAULT}}


def names() -> tuple[str, ...]:
    return tuple(families())


def get(name: str) -> Family:
    """The family called ``name`` (KeyError when there is none)."""
    return families()[name]


@cache
def of(name: str, saturation: str = "") -> Family:
    """The family called ``name`` under the saturation strategy ``saturation`` ("": none), as a
    design names them (``Design.law``, ``Design.law_saturation``): what every stage reads."""
    from synth.families.saturation import saturated
    return saturated(get(name), saturation)
