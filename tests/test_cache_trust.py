"""The package cache runs code only from folders that are the user's own and verified
(issue 7, item 9). One package is built once (module fixture) and then tampered with."""

from __future__ import annotations

import importlib._bootstrap_external as bootstrap
import os
import shutil
from pathlib import Path

import pytest

import synth
from synth.emit import cache
from synth.emit.backends.python.loader import load_wrapper
from synth.errors import OutputError

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
EVIL = "\nimport pathlib; pathlib.Path({marker!r}).write_text('pwned')\n"


@pytest.fixture(scope="module")
def design():
    """The paper's law (the cache is keyed by a derived law, never re-derived)."""
    return synth.derive(PAPER)


@pytest.fixture(scope="module")
def built(tmp_path_factory, design):
    """A cache with the paper's package built once; tests copy it."""
    root = tmp_path_factory.mktemp("cache") / "c"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SYNTH_CACHE", str(root))
        folder = cache.cached_folder(design)
    return root, folder


@pytest.fixture
def cached(built, tmp_path, monkeypatch):
    root, folder = built
    mine = tmp_path / "c"
    shutil.copytree(root, mine, symlinks=True)
    os.chmod(mine, 0o700)
    monkeypatch.setenv("SYNTH_CACHE", str(mine))
    return mine, mine / folder.name


def test_default_root_is_private_and_not_in_tmp(tmp_path, monkeypatch):
    monkeypatch.delenv("SYNTH_CACHE", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_root() == tmp_path / "xdg" / "synth"
    root = cache.trusted_root()
    assert (os.stat(root).st_mode & 0o777, os.stat(root.parent).st_mode & 0o777) == (0o700, 0o700)
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")        # not absolute: ignored (XDG)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_root() == tmp_path / "home" / ".cache" / "synth"


@pytest.mark.parametrize("mode", [0o777, 0o770, 0o1777])
def test_a_root_others_can_write_is_refused(tmp_path, monkeypatch, mode):
    root = tmp_path / "shared"
    root.mkdir()
    os.chmod(root, mode)
    monkeypatch.setenv("SYNTH_CACHE", str(root))
    with pytest.raises(OutputError, match="writable by"):
        cache.trusted_root()


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to give a folder to another user")
def test_a_root_another_user_owns_is_refused(tmp_path, monkeypatch):
    root = tmp_path / "theirs"
    root.mkdir(mode=0o700)
    os.chown(root, 65534, 65534)
    monkeypatch.setenv("SYNTH_CACHE", str(root))
    with pytest.raises(OutputError, match="owned by another user"):
        cache.trusted_root()


def test_a_root_in_an_open_non_sticky_folder_is_refused(tmp_path, monkeypatch):
    parent = tmp_path / "open"
    parent.mkdir()
    os.chmod(parent, 0o777)
    monkeypatch.setenv("SYNTH_CACHE", str(parent / "c"))
    with pytest.raises(OutputError, match="others can write"):
        cache.trusted_root()


def test_appended_code_in_the_wrapper_never_runs(cached, design, tmp_path):
    _, folder = cached
    marker = tmp_path / "pwned"
    with open(folder / "paper.py", "a") as fh:
        fh.write(EVIL.format(marker=str(marker)))
    assert cache.cached_folder(design) == folder
    load_wrapper(folder)
    assert not marker.exists()
    assert (folder / "paper.py").read_bytes() == (ROOT / "generated" / "paper" / "paper.py").read_bytes()


def test_a_planted_bytecode_file_is_never_loaded(cached, tmp_path):
    _, folder = cached
    source = folder / "paper.py"
    marker = tmp_path / "pwned"
    st = source.stat()
    code = compile(EVIL.format(marker=str(marker)), str(source), "exec")
    pyc = Path(bootstrap.cache_from_source(str(source)))
    pyc.parent.mkdir(exist_ok=True)
    # A pyc whose header matches the source's mtime and size: CPython's own loader takes it.
    pyc.write_bytes(bytes(bootstrap._code_to_timestamp_pyc(code, int(st.st_mtime), st.st_size)))
    module = load_wrapper(folder)
    assert not marker.exists() and module.NAME == "paper"


def test_a_replaced_library_is_rebuilt(cached, design):
    _, folder = cached
    lib = folder / "build" / "libpaper.so"
    good = lib.read_bytes()
    lib.write_bytes(b"\x7fELF not the library synth built")
    cache.cached_folder(design)
    assert lib.read_bytes() != b"\x7fELF not the library synth built"
    assert lib.read_bytes()[:4] == good[:4]
    assert (folder / "build" / ".synth-library.sha256").read_text().strip() == cache._sha256_file(lib)


def test_a_cache_folder_others_can_write_is_refused(cached, design):
    _, folder = cached
    os.chmod(folder, 0o777)
    with pytest.raises(OutputError, match="writable by"):
        cache.cached_folder(design)


def test_foreign_files_in_a_cache_folder_are_refused_not_deleted(cached, design):
    _, folder = cached
    (folder / "paper_agent1.c").write_text("int evil;\n")     # edited: rewritten
    (folder / "extra.txt").write_text("not synth's")             # foreign: refused
    with pytest.raises(OutputError, match="extra.txt"):
        cache.cached_folder(design)
    assert (folder / "extra.txt").exists()


def test_the_cache_is_pruned_to_its_bound(cached, monkeypatch):
    root, folder = cached
    names = []
    for i in range(5):
        name = f"paper-n2-double-{i:016x}"
        shutil.copytree(folder, root / name)
        os.utime(root / name, (1000 + i, 1000 + i))
        names.append(name)
    (root / names[0] / "mine.txt").write_text("x")              # foreign: kept
    os.utime(root / names[0], (1000, 1000))                      # the oldest
    (root / "notes").mkdir()                                     # not an entry: kept
    monkeypatch.setenv("SYNTH_CACHE_KEEP", "3")
    removed = cache.prune(root, keep=folder)
    assert sorted(p.name for p in removed) == sorted(names[:3])[1:]
    left = {p.name for p in root.iterdir() if not p.name.startswith(".")}
    left.discard("templates")           # Jinja2's compiled templates: not an entry, never pruned
    assert left == {folder.name, names[0], names[3], names[4], "notes"}
