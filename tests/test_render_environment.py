"""One Jinja2 environment per process: a render builds none of its own (building one cost
about 17x a render, a third of `synth compare`'s CPU), and the shared one still renders every
package exactly as a fresh one does."""

from __future__ import annotations

from pathlib import Path

import jinja2

import synth
from synth import emit

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


def test_a_render_builds_no_environment_of_its_own(monkeypatch):
    law = synth.derive(PAPER)
    first = emit.render(law)
    built = []
    real = jinja2.Environment.__init__

    def counting(self, *args, **kwargs):
        built.append(1)
        real(self, *args, **kwargs)

    monkeypatch.setattr(jinja2.Environment, "__init__", counting)
    again = emit.render(law, precision="float")
    emit.render(law)
    assert built == []
    monkeypatch.undo()
    # The shared environment's cache changes nothing in what is rendered.
    emit.package._environment.cache_clear()
    emit.package._RENDERED.clear()                  # a render of its own, not the one kept below
    assert emit.render(law).files == first.files
    assert again.files != first.files


def test_a_law_is_rendered_once_per_precision_in_a_process(monkeypatch):
    """synth compare renders a law's package up to four times (simulation, .text, PIL's host
    library and image): the plain package is kept by law and precision; another law, a node or
    a proof harness is rendered afresh."""
    law = synth.derive(PAPER)
    first = emit.render(law)
    calls = []
    real = emit.package._render
    monkeypatch.setattr(emit.package, "_render", lambda *a: calls.append(a[1:]) or real(*a))
    assert emit.render(law) is first
    assert emit.render(law, "double") is first
    flt = emit.render(law, "float")
    assert emit.render(law, "float") is flt and flt is not first
    assert emit.render(law, node="dds") is not emit.render(law, node="dds")
    other = synth.derive(PAPER)
    assert emit.render(other) is not first and emit.render(other).files == first.files
    assert calls == [("float", None, None, None, None, None), ("double", None, "dds", None, None, None),
                     ("double", None, "dds", None, None, None), ("double", None, None, None, None, None)]
