"""The root of synth's private cache, and the trust rule of every folder in it that holds code
(generated packages, compiled loops, compiled templates): see :mod:`synth.emit.cache`."""

from __future__ import annotations

import os
import stat
from pathlib import Path

from synth.errors import OutputError

__all__ = ["cache_root", "private_folder", "refusal", "trusted_root", "untrusted_reason"]


def cache_root() -> Path:
    env = os.environ.get("SYNTH_CACHE")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "synth"


def untrusted_reason(path: Path, st: os.stat_result) -> str | None:
    """Why ``path`` (with ``st``) cannot hold code synth runs, or None."""
    if not stat.S_ISDIR(st.st_mode):
        return "is not a folder"
    if hasattr(os, "geteuid") and st.st_uid != os.geteuid():
        return f"is owned by another user (uid {st.st_uid})"
    if st.st_mode & 0o022:
        return f"is writable by {'group and others' if st.st_mode & 0o002 else 'its group'} (mode {st.st_mode & 0o777:o})"  # noqa: E501
    return None


def refusal(path: Path, why: str) -> OutputError:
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
    why = untrusted_reason(root, st)
    if why is None and parent.st_mode & 0o022 and not parent.st_mode & stat.S_ISVTX:
        why = "sits in a folder that others can write to (and that is not sticky)"
    if why:
        raise refusal(root, why)
    return root


def private_folder(path: Path) -> Path:
    """``path`` created 0700, and refused unless it is a real folder of this user that no one else
    can write (code is loaded from it, as from the package cache)."""
    try:
        path.mkdir(mode=0o700, exist_ok=True)
        st = os.lstat(path)
    except OSError as exc:
        raise OutputError(f"cannot create {path}: {exc.strerror}; set SYNTH_CACHE to a folder of your own") from None
    why = untrusted_reason(path, st)        # lstat: a link "is not a folder"
    if why:
        raise OutputError(f"{path} {why}; synth loads code from it: remove it, or set SYNTH_CACHE to a "
                          "folder of your own")
    return path
