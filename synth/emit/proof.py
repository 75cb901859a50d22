"""``synth --plant P --proof eva``: an analysis harness per agent and a ``make prove`` target.

With a proof kind the package also holds ``<P>_<agent>_eva.c`` (templates/c/eva.c.j2), whose
``main`` calls the agent's filter, control and step with every input drawn from the spec's
``proof:`` box (:mod:`synth.spec.proof`), and the Makefile gets ``make prove``: Frama-C's Eva
on each harness, one line per agent with its number of alarms, exit 1 on any alarm
(docs/reliability.md says what is proven and what is not). The agents' step() then checks
the controller state of every RK4 stage against the box before evaluating the law there
(templates/c/agent.c.j2), so that the analysis covers the stages too, and the kernels test
every factor of a product against a bound before it (synth/emit/backends/c/guards.py), so that
the analysis sees every product finite.
"""

from __future__ import annotations

from collections.abc import Callable

from synth.emit.backends.c.api import ApiModel
from synth.errors import SpecError
from synth.spec.proof_box import ProofBox

PROOF_KINDS = ("eva",)
# Debian's package of the analyser (frama-c -eva), named in refusals and docs.
DEBIAN_PACKAGE = "frama-c-base"


def check_proof_kind(kind: str | None) -> None:
    if kind is not None and kind not in PROOF_KINDS:
        raise SpecError(f"unknown proof kind {kind!r}; use one of {', '.join(PROOF_KINDS)}", field="--proof")


def proof_context(model: ApiModel, box: ProofBox, kind: str | None) -> dict:
    """The template context of the proof: ``proof`` (the kind or None) and ``box``, each
    interval as a pair of C literals of the package's precision."""
    lit = model.precision.literal
    return {"proof": kind, "box": {name: (lit(lo), lit(hi)) for name, lo, hi in box.bounds}}


def proof_files(model: ApiModel, render: Callable[[str, dict], str], ctx: dict) -> dict[str, str]:
    """The harness of every agent, by file name."""
    return {f"{a.ident}_eva.c": render("c/eva.c.j2", {**ctx, "a": a}) for a in model.agents}
