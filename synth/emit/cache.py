"""A cache of generated packages, keyed by the bytes synth would write.

The simulator and ``synth eval --backend c`` both need the generated C of a design, built
and importable. The folder name carries a hash of the rendered files (:func:`synth.emit.render`),
so any change to the spec, the derivation or the templates gives a new folder: a stale
package is never reused.

The cache runs code (the wrapper and its library), so it is trusted only as far as it is
private. The rule:

* The root is ``$SYNTH_CACHE``, else ``$XDG_CACHE_HOME/synth``, else ``~/.cache/synth``.
  Every level synth creates is made 0700; the root and each package folder must be owned by
  the user and writable by no one else (a root in a writable-by-others parent must sit in a
  sticky folder such as /tmp), or synth refuses to use it.
* Before a cached package is used, every file is compared with the bytes synth renders for
  it now (which covers the manifest and its digests); a mismatch is rewritten. Foreign files
  are refused, as in any output folder. The wrapper is imported from the verified bytes,
  never from a ``__pycache__``.
* The built library is used only when its sha256 matches the record synth wrote when it
  built it (:data:`synth.emit.BUILD_RECORD`); otherwise it is rebuilt.
* At most ``$SYNTH_CACHE_KEEP`` packages (default 32) are kept; the least recently used
  others are removed when a new one is written.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import re
import stat
from pathlib import Path
from types import ModuleType

from synth.atomic import locked_target, remove_tree
from synth.emit.backends.python.loader import load_wrapper
from synth.emit.build import make
from synth.emit.package import BUILD_RECORD, is_own_package, render, write_package
from synth.errors import OutputError
from synth.law.backstepping import DerivedLaw

KEEP = 32
ENTRY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*-n[0-9]+-(?:double|float)-[0-9a-f]{16}")


def cache_root() -> Path:
    env = os.environ.get("SYNTH_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "synth"


def _untrusted(path: Path, st: os.stat_result) -> str | None:
    """Why ``path`` (with ``st``) cannot hold code synth runs, or None."""
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        return f"is owned by another user (uid {st.st_uid})"
    if st.st_mode & 0o022:
        return f"is writable by {'group and others' if st.st_mode & 0o002 else 'its group'} (mode {st.st_mode & 0o777:o})"  # noqa: E501
    return None


def _refuse(path: Path, why: str) -> OutputError:
    return OutputError(f"the package cache {path} {why}; synth runs code from it, so it must be yours "
                       "and writable only by you: remove it, or set SYNTH_CACHE to a folder of your own")


def _make_private(path: Path) -> None:
    """Create ``path`` and its missing parents with mode 0700."""
    missing = []
    p = path
    while not os.path.lexists(p):
        missing.append(p)
        p = p.parent
    for p in reversed(missing):
        try:
            os.mkdir(p, 0o700)
        except FileExistsError:
            continue
        os.chmod(p, 0o700)      # the umask may have taken bits off; never adds any


def trusted_root() -> Path:
    """The cache root, created 0700 if missing and checked (see the module docstring)."""
    root = cache_root()
    try:
        _make_private(root)
        st = os.stat(root)
        parent = os.stat(root.resolve().parent)
    except OSError as exc:
        raise OutputError(f"cannot create the package cache {root}: {exc.strerror}; set SYNTH_CACHE "
                          "to a folder of your own") from None
    why = _untrusted(root, st)
    if why is None and parent.st_mode & 0o022 and not parent.st_mode & stat.S_ISVTX:
        why = "sits in a folder that others can write to (and that is not sticky)"
    if why:
        raise _refuse(root, why)
    return root


def private_folder(path: Path) -> Path:
    """``path`` created 0700, and refused unless it is a real folder of this user that no one else
    can write (code is loaded from it, as from the package cache)."""
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = os.lstat(path)
    except OSError as exc:
        raise OutputError(f"cannot create {path}: {exc.strerror}; set SYNTH_CACHE to a folder of your own") from None
    mine = not hasattr(os, "geteuid") or st.st_uid == os.geteuid()
    if not stat.S_ISDIR(st.st_mode) or not mine or st.st_mode & 0o022:
        raise OutputError(f"{path} is not a private folder of yours (a link, another owner or writable by "
                          "others); synth loads code from it: remove it, or set SYNTH_CACHE to a folder of your own")
    return path


def _entry_ok(folder: Path, package) -> bool:
    """True when every rendered file is in ``folder`` with exactly synth's bytes."""
    for name, text in package.files.items():
        path = folder / name
        try:
            if path.is_symlink() or not path.is_file() or path.read_bytes() != text.encode("utf-8"):
                return False
        except OSError:
            return False
    return True


def cached_folder(law: DerivedLaw, precision: str = "double", *, build: bool = True) -> Path:
    """The folder holding the generated package of ``law``: written if missing, verified
    byte for byte, and (with ``build``) its library built and checked."""
    design = law.design
    package = render(law, precision)
    h = hashlib.sha256()
    for name in sorted(package.files):
        h.update(name.encode() + b"\0" + package.files[name].encode() + b"\0")
    root = trusted_root()
    folder = root / f"{design.name}-n{design.n}-{precision}-{h.hexdigest()[:16]}"
    if os.path.lexists(folder):
        why = _untrusted(folder, os.lstat(folder))
        if why:
            raise _refuse(folder, why)
    fresh = not _entry_ok(folder, package)
    if fresh:
        # The wrapper's own `make` build follows; no separate compile check needed. Edited
        # files are rewritten (force); foreign files are refused, as in any output folder.
        write_package(package, folder, force=True, compile_check=False)
        os.chmod(folder, 0o700)
    os.utime(folder)            # least recently used goes first when pruning
    if build:
        verified_library(folder, design.name)
    if fresh:
        prune(root, keep=folder)
    return folder


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verified_library(folder: Path, prefix: str) -> Path:
    """``folder``'s built library, rebuilt unless its sha256 is the one synth recorded."""
    lib = folder / "build" / f"lib{prefix}.so"
    record = folder / BUILD_RECORD
    (folder / "build").mkdir(mode=0o700, exist_ok=True)
    # The wrapper's build() takes the same lock: one build at a time per folder.
    with open(folder / "build" / ".lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            good = (lib.is_file() and not lib.is_symlink() and record.is_file()
                    and record.read_text(encoding="ascii").strip() == _sha256_file(lib))
        except (OSError, UnicodeDecodeError):
            good = False
        if not good:
            for stale in (lib, record):
                stale.unlink(missing_ok=True)       # synth's own build products
            make(folder, "shared")
            record.write_text(_sha256_file(lib) + "\n", encoding="ascii")
    return lib


def _keep_count() -> int:
    try:
        return max(1, int(os.environ.get("SYNTH_CACHE_KEEP", KEEP)))
    except ValueError:
        return KEEP


def prune(root: Path, keep: Path | None = None) -> list[Path]:
    """Remove all but the ``$SYNTH_CACHE_KEEP`` most recently used packages; returns them.
    Only folders named like cache entries that hold synth's files alone are removed."""
    entries = []
    for e in root.iterdir():
        if ENTRY.fullmatch(e.name) and e.is_dir() and not e.is_symlink() and e != keep:
            entries.append((e.stat().st_mtime, e))
    entries.sort(reverse=True)
    removed = []
    for _, e in entries[max(0, _keep_count() - (keep is not None)):]:
        with locked_target(e, is_own_package):
            if e.is_dir() and is_own_package(e):
                remove_tree(e)
                removed.append(e)
                (root / f".{e.name}.synth-lock").unlink(missing_ok=True)
    return removed


def cached_wrapper(law: DerivedLaw, precision: str = "double") -> ModuleType:
    """The generated wrapper module of ``law``, with its library built."""
    module = load_wrapper(cached_folder(law, precision))
    module.build()
    return module
