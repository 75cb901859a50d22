"""The files of a campaign folder: every path checked to stay inside it, no link ever followed.

A campaign folder (and the store in it) may come from anyone, so the report and a resume treat
it as input: every name written is one of synth's own (never built from stored text), a name
that is a symbolic link is refused, and a file is written through a new temporary file opened
with ``O_CREAT | O_EXCL | O_NOFOLLOW`` and renamed over its name (a rename replaces a link, it
does not follow it). Nothing is written outside the folder and nothing is half-written.
"""

from __future__ import annotations

import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path
from typing import IO

from synth.errors import OutputError

NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)


def check_folder(out: Path, *, create: bool) -> None:
    """``out`` is a real folder (made when ``create`` and missing), not a link, not a file."""
    try:
        st = os.lstat(out)
    except FileNotFoundError:
        if not create:
            raise OutputError(f"{out} holds no campaign (the folder is missing)") from None
        try:
            os.makedirs(out)
        except OSError as exc:
            raise OutputError(f"cannot create the campaign folder {out}: {exc.strerror}; choose another --out") \
                from None
        return
    except OSError as exc:
        raise OutputError(f"cannot read the campaign folder {out}: {exc.strerror}") from None
    if stat.S_ISLNK(st.st_mode):
        raise OutputError(f"{out} is a symbolic link; give the campaign folder itself")
    if not stat.S_ISDIR(st.st_mode):
        raise OutputError(f"{out} is a file, not a folder; choose another --out")


def member(out: Path, name: str, *, kind: str = "file") -> Path:
    """``out / name`` for one of synth's own names, refused when it is a link or of another kind.

    Parameters
    ----------
    out : Path
        The campaign folder.
    name : str
        A plain file name (no separator), chosen by synth.
    kind : str
        ``"file"`` or ``"folder"``: what the name must be when it exists.

    Returns
    -------
    Path
        The path, which is inside ``out``.
    """
    if not name or "/" in name or os.sep in name or name in (".", ".."):
        raise OutputError(f"refusing the name {name!r} in the campaign folder {out}")   # pragma: no cover
    path = out / name
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return path
    except OSError as exc:
        raise OutputError(f"cannot read {path}: {exc.strerror}") from None
    if stat.S_ISLNK(st.st_mode):
        raise OutputError(f"{path} is a symbolic link; a campaign folder holds no links (remove it)")
    want = stat.S_ISDIR if kind == "folder" else stat.S_ISREG
    if not want(st.st_mode):
        other = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise OutputError(f"{path} is {other}, not the campaign's {kind}; remove it or choose another folder")
    return path


def subfolder(out: Path, name: str) -> Path:
    """The folder ``out / name``, made when missing; never a link."""
    path = member(out, name, kind="folder")
    try:
        os.mkdir(path)
    except FileExistsError:
        member(out, name, kind="folder")     # made by someone else meanwhile: check it again
    except OSError as exc:
        raise OutputError(f"cannot create {path}: {exc.strerror}") from None
    return path


def write_file(folder: Path, name: str, fill: Callable[[IO[bytes]], object]) -> Path:
    """Write ``folder / name`` whole or not at all: ``fill`` writes a new temporary file, then a
    rename puts it in place (over a regular file of synth's; a link or a folder is refused)."""
    path = member(folder, name)
    tmp = folder / f".{name}.{secrets.token_hex(6)}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW, 0o666)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror}") from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fill(fh)
        member(folder, name)            # still not a link or a folder
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return path


def write_text(folder: Path, name: str, text: str) -> Path:
    """:func:`write_file` of a UTF-8 text."""
    data = text.encode("utf-8")
    return write_file(folder, name, lambda fh: fh.write(data))


def create_empty(path: Path) -> None:
    """Create ``path`` as a new empty file, refusing one that exists (a dangling link included)."""
    try:
        os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL | NOFOLLOW, 0o666))
    except FileExistsError:
        raise OutputError(f"{path} appeared while the campaign was being created; use another --out") from None
    except OSError as exc:
        raise OutputError(f"cannot create {path}: {exc.strerror}") from None
