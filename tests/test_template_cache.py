"""Jinja2's compiled templates in the private cache (synth.emit.package._PrivateBytecodeCache):
the same bytes as templates compiled in memory, the cache's trust rule, and no failure when the
cache cannot be used."""

from __future__ import annotations

import os
import stat

import pytest

import synth
from synth.emit import package


@pytest.fixture(scope="module")
def law():
    return synth.derive("specs/paper.yaml")


def _render_fresh(law):
    """A render with a new environment (the process's own is kept per process)."""
    package._environment.cache_clear()
    package._RENDERED.clear()
    try:
        return package.render(law).files
    finally:
        package._environment.cache_clear()
        package._RENDERED.clear()


def test_compiled_templates_are_kept_privately_and_give_the_same_bytes(law, tmp_path, monkeypatch):
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "c"))
    first = _render_fresh(law)
    folder = tmp_path / "c" / "templates"
    kept = sorted(folder.iterdir())
    assert kept and stat.S_IMODE(folder.stat().st_mode) == 0o700
    stamps = {p: p.stat().st_mtime_ns for p in kept}
    second = _render_fresh(law)                 # loaded from the cache, not compiled
    assert second == first
    assert {p: p.stat().st_mtime_ns for p in sorted(folder.iterdir())} == stamps


def test_a_damaged_compiled_template_is_compiled_again(law, tmp_path, monkeypatch):
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "c"))
    first = _render_fresh(law)
    for p in (tmp_path / "c" / "templates").iterdir():
        p.write_bytes(p.read_bytes()[:40])          # truncated past Jinja2's header and checksum
    assert _render_fresh(law) == first


def test_a_template_folder_others_can_write_is_not_used(law, tmp_path, monkeypatch):
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "c"))
    first = _render_fresh(law)
    folder = tmp_path / "c" / "templates"
    for p in folder.iterdir():
        p.unlink()
    os.chmod(folder, 0o777)
    assert _render_fresh(law) == first
    assert list(folder.iterdir()) == []             # nothing stored where others can write


def test_an_unusable_cache_root_leaves_rendering_to_memory(law, tmp_path, monkeypatch):
    root = tmp_path / "open"
    root.mkdir()
    os.chmod(root, 0o777)                           # the cache refuses a root others can write
    monkeypatch.setenv("SYNTH_CACHE", str(root))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    files = _render_fresh(law)
    assert files and not (root / "templates").exists()
