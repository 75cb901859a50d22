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
from pathlib import Path
from types import ModuleType

from synth.atomic import locked_target, remove_tree
from synth.emit.backends.python.loader import load_wrapper
from synth.emit.build import make
from synth.emit.package import BUILD_RECORD, is_own_package, render, write_package
from synth.emit.private import cache_root as cache_root  # re-exported: the cache's public names
from synth.emit.private import private_folder as private_folder
from synth.emit.private import refusal, trusted_root, untrusted_reason
from synth.law.backstepping import DerivedLaw

KEEP = 32
ENTRY = re.compile(r"[A-Za-z_][A-Za-z0-9_]*-n[0-9]+-(?:double|float)-[0-9a-f]{16}")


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
        why = untrusted_reason(folder, os.lstat(folder))
        if why:
            raise refusal(folder, why)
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
