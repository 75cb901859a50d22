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
    assert emit.render(law).files == first.files
    assert again.files != first.files
