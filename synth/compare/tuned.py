"""The tuned designs a comparison may be given (``synth compare --tune``, :mod:`synth.tune.compare`).

The tuning itself lives in synth.tune, which imports synth.compare's metrics: synth.compare only
takes its result, so that neither package imports the other in a circle.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

from synth.compare.specs import ComparedSpec
from synth.spec.model import Design


@dataclass(frozen=True)
class TunedLaws:
    """Each law's tuned design, compare.json's ``tune`` section, and each law's tuned.yaml text."""
    designs: Mapping[str, Design]
    section: dict
    texts: Mapping[str, str]


def with_tuned(compared: Sequence[ComparedSpec], tuned: TunedLaws) -> tuple[ComparedSpec, ...]:
    """The compared specs, each with its law's tuned design."""
    return tuple(replace(cs, design=tuned.designs[cs.law]) for cs in compared)
