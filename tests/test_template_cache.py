"""Jinja2's compiled templates in the private cache (synth.emit.package._PrivateBytecodeCache):
the same bytes as templates compiled in memory, the cache's trust rule, entries of other options
never used, and no failure when the cache cannot be used."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import jinja2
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


def _folder(root: Path) -> Path:
    (entry,) = (root / "templates").iterdir()       # templates/<options and versions>
    return entry


def _plant_other_options(folder: Path) -> None:
    """Entries for the same template names and sources, compiled with trim_blocks off, in ``folder``."""
    env = package._environment()
    other = jinja2.Environment(loader=env.loader, undefined=jinja2.StrictUndefined, trim_blocks=False,
                               lstrip_blocks=True, keep_trailing_newline=True, autoescape=False,
                               bytecode_cache=jinja2.FileSystemBytecodeCache(str(folder)))
    for p in folder.iterdir():
        p.unlink()
    for name in ("c/agent.c.j2", "c/header.h.j2"):
        other.get_template(name)


def test_compiled_templates_are_kept_privately_and_give_the_same_bytes(law, tmp_path, monkeypatch):
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "c"))
    first = _render_fresh(law)
    folder = _folder(tmp_path / "c")
    kept = sorted(folder.iterdir())
    assert kept and stat.S_IMODE(folder.stat().st_mode) == stat.S_IMODE(folder.parent.stat().st_mode) == 0o700
    stamps = {p: p.stat().st_mtime_ns for p in kept}
    second = _render_fresh(law)                 # loaded from the cache, not compiled
    assert second == first
    assert {p: p.stat().st_mtime_ns for p in sorted(folder.iterdir())} == stamps


def test_a_damaged_compiled_template_is_compiled_again(law, tmp_path, monkeypatch):
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "c"))
    first = _render_fresh(law)
    for p in _folder(tmp_path / "c").iterdir():
        p.write_bytes(p.read_bytes()[:40])          # truncated past Jinja2's header and checksum
    assert _render_fresh(law) == first


def test_entries_compiled_with_other_options_are_used_only_where_planted(law, tmp_path, monkeypatch):
    """The options name the folder: what another environment compiled is not found. Planted in
    synth's own folder it would be used (this shows the planted entries are live), so the next
    test's refusal of a folder others can write means something."""
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "c"))
    first = _render_fresh(law)
    folder = _folder(tmp_path / "c")
    _plant_other_options(folder)
    assert _render_fresh(law) != first


def test_a_template_folder_others_can_write_is_not_used(law, tmp_path, monkeypatch):
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "c"))
    first = _render_fresh(law)
    folder = _folder(tmp_path / "c")
    _plant_other_options(folder)
    planted = sorted(p.name for p in folder.iterdir())
    os.chmod(folder, 0o777)
    assert _render_fresh(law) == first                          # the planted entries were not loaded
    assert sorted(p.name for p in folder.iterdir()) == planted   # and nothing was stored there


def test_an_unusable_cache_root_leaves_rendering_to_memory(law, tmp_path, monkeypatch):
    root = tmp_path / "open"
    root.mkdir()
    os.chmod(root, 0o777)                           # the cache refuses a root others can write
    monkeypatch.setenv("SYNTH_CACHE", str(root))
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)
    files = _render_fresh(law)
    assert files and not (root / "templates").exists()


def test_no_home_folder_leaves_rendering_to_memory(law, monkeypatch):
    """A container's user without a home: Path.home() raises; a plain generate still renders."""
    monkeypatch.delenv("SYNTH_CACHE", raising=False)
    monkeypatch.delenv("XDG_CACHE_HOME", raising=False)

    def no_home():
        raise RuntimeError("Could not determine home directory.")

    monkeypatch.setattr(Path, "home", staticmethod(no_home))
    assert _render_fresh(law)
