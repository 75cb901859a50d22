"""Cortex-M4 objects, content-addressed in synth's private cache (as ccache does).

Cross-compiling a law's files was most of what a PIL run or a ``synth compare`` firmware probe
cost (about 0.13 s of CPU per agent file at -Os), for objects that are the same file every time:
gcc's output is a function of its input. So each object is kept under the sha256 of everything
that input is:

* the compiler: ``arm-none-eabi-gcc --version``, the driver's resolved path, size and mtime, and
  the mtimes of its system header folders (a reinstalled or upgraded toolchain, or newlib, is a
  new key);
* the flags, in order;
* the source's name (the object's symbol table names it) and bytes, and the name and bytes of
  every header it includes with ``#include "..."`` from its folder, followed transitively.

The trust rules are the package cache's (synth/emit/cache.py): the objects sit in
``<cache root>/cortex-m4``, made 0700, which must be a folder owned by the user and writable by no
one else, or synth refuses it. An object is used only when its sha256 is the one recorded when it
was compiled; a missing, stale or tampered one is compiled again (and rewritten). The bytes
verified are the bytes copied into the build folder, so what is linked is what was checked.
Linking is not cached: it is about 15 ms, and the image then depends on nothing the key leaves out
(newlib, libgcc). At most :data:`KEEP` objects are kept; the least recently used go first.
"""

from __future__ import annotations

import functools
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

from synth.emit.private import private_folder, trusted_root
from synth.errors import GenerationError

KEEP = 256
FOLDER = "cortex-m4"
_KEY = re.compile(r"[0-9a-f]{64}\.o")
_INCLUDE = re.compile(rb'^[ \t]*#[ \t]*include[ \t]*"([^"\n]+)"', re.M)
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


@functools.cache
def compiler_identity(cc: str) -> str:
    """What names the compiler in a key: its ``--version``, its driver's path, size and mtime, and
    the mtime of every folder of its system headers (:func:`_system_headers`)."""
    real = os.path.realpath(shutil.which(cc) or cc)
    st = os.stat(real)
    r = subprocess.run([cc, "--version"], capture_output=True, text=True)
    return f"{r.stdout.strip()}\n{real} {st.st_size} {st.st_mtime_ns}\n{_system_headers(cc)}"


def _system_headers(cc: str) -> str:
    """The folders of ``cc``'s ``#include <...>`` search, each with its mtime, recursively.

    newlib's headers are a package of their own (Debian's libnewlib-arm-none-eabi): upgraded
    alone, they change what an object is without touching the compiler's driver. A package
    manager replaces a file by renaming a new one over it, which changes its folder's mtime, so
    the folders' mtimes name the headers' state (168 folders, 10 ms, once per process)."""
    r = subprocess.run([cc, "-xc", "-E", "-v", os.devnull], capture_output=True, text=True)
    lines = r.stderr.splitlines()
    try:
        first = lines.index("#include <...> search starts here:") + 1
        dirs = lines[first:lines.index("End of search list.", first)]
    except ValueError:
        return "no search list"
    out = []
    for top in (os.path.realpath(d.strip()) for d in dirs):
        for root, _, _ in os.walk(top):
            try:
                out.append(f"{root} {os.stat(root).st_mtime_ns}")
            except OSError:
                continue
    return "\n".join(out)


def _local_headers(folder: Path, source: str) -> list[str]:
    """The headers ``source`` includes from ``folder`` with ``#include "..."``, transitively, sorted."""
    seen: set[str] = set()
    todo = [source]
    while todo:
        try:
            text = (folder / todo.pop()).read_bytes()
        except OSError:
            continue                    # not in the folder: the compiler finds it (or fails) itself
        for m in _INCLUDE.finditer(text):
            name = m.group(1).decode("utf-8", "replace")
            if name not in seen and "/" not in name and (folder / name).is_file():
                seen.add(name)
                todo.append(name)
    return sorted(seen)


def object_key(cc: str, flags: Sequence[str], folder: Path, source: str) -> str:
    """The sha256 (hex) that names the object of ``folder/source`` compiled by ``cc`` with ``flags``."""
    h = hashlib.sha256()
    h.update(compiler_identity(cc).encode() + b"\0")
    h.update("\0".join(flags).encode() + b"\0\0")
    for name in [source, *_local_headers(folder, source)]:
        h.update(name.encode() + b"\0" + (folder / name).read_bytes() + b"\0")
    return h.hexdigest()


def object_folder() -> Path:
    """``<cache root>/cortex-m4``, created 0700 if missing, checked as the cache root is."""
    return private_folder(trusted_root() / FOLDER)


def _read(path: Path) -> bytes | None:
    try:
        fd = os.open(path, os.O_RDONLY | _NOFOLLOW)
    except OSError:
        return None
    with os.fdopen(fd, "rb") as fh:
        return fh.read()


def _cached(store: Path, key: str) -> bytes | None:
    """The object stored under ``key`` if its bytes are the ones recorded, else None."""
    data, record = _read(store / f"{key}.o"), _read(store / f"{key}.sha256")
    if data is None or record is None or record.decode("ascii", "replace").strip() != hashlib.sha256(data).hexdigest():
        return None
    try:
        os.utime(store / f"{key}.o", follow_symlinks=False)     # least recently used goes first
    except FileNotFoundError:       # pruned by another process since it was read: the bytes are good
        pass
    return data


def _write(path: Path, data: bytes) -> None:
    """``data`` into ``path`` atomically (a private temporary file in the same folder, renamed)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _store(store: Path, key: str, data: bytes) -> None:
    # The object first, then its record: a reader between the two finds a mismatch and recompiles.
    _write(store / f"{key}.o", data)
    _write(store / f"{key}.sha256", (hashlib.sha256(data).hexdigest() + "\n").encode("ascii"))


def prune(store: Path, keep: int = KEEP) -> list[Path]:
    """Remove all but the ``keep`` most recently used objects (and their records); returns them."""
    entries = []
    for e in os.scandir(store):
        if _KEY.fullmatch(e.name) and e.is_file(follow_symlinks=False):
            entries.append((e.stat(follow_symlinks=False).st_mtime_ns, Path(e.path)))
    entries.sort(reverse=True)
    removed = []
    for _, p in entries[keep:]:
        p.unlink(missing_ok=True)
        p.with_suffix(".sha256").unlink(missing_ok=True)
        removed.append(p)
    return removed


def compile_objects(cc: str, flags: Sequence[str], folder: Path, sources: Sequence[str]) -> dict[str, Path]:
    """The objects of ``sources`` (file names in ``folder``) as ``folder/<stem>.o``: the cached
    ones verified and copied in, the others compiled by one ``cc -c`` call and then stored.

    Raises
    ------
    GenerationError
        The compiler failed (its first error line).
    """
    store = object_folder()
    keys = {s: object_key(cc, flags, folder, s) for s in sources}
    out = {s: folder / f"{Path(s).stem}.o" for s in sources}
    missing = []
    for s in sources:
        data = _cached(store, keys[s])
        if data is None:
            missing.append(s)
        else:
            out[s].write_bytes(data)
    if missing:
        r = subprocess.run([cc, *flags, "-c", *missing], cwd=folder, capture_output=True, text=True)
        if r.returncode != 0:
            first = next((ln for ln in r.stderr.splitlines() if "error" in ln), r.stderr.strip()[:300])
            raise GenerationError(f"cross-compiling {', '.join(missing)} failed: {first}")
        for s in missing:
            _store(store, keys[s], out[s].read_bytes())
        prune(store)
    return out
