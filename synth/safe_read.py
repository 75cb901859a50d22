"""Reading a small file that anyone may have put there, with the read itself bounded.

Every file synth reads (a spec, a campaign config, a POINT.json, a sample-period result,
an output folder's manifest.json or summary.json) may be hostile. ``Path.read_bytes`` reads
all of ``/dev/zero`` (it never ends) or a 1 GiB sparse file before any size check, and
``open()`` on a named pipe blocks until a writer comes, which may be never. Here the path is
stat'ed and refused unless it is a regular file *before* it is opened, opened non-blocking
(so a pipe swapped in after the stat cannot block either) and checked again on the open
descriptor, and at most ``max_bytes + 1`` bytes are ever read.

JSON gets the same care: the C decoder recurses once per nesting level, so a document
nested 200000 deep raises RecursionError; :func:`loads_json` turns that, and any depth
past its limit, into a :class:`SpecError`.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path
from typing import Any

from synth.errors import SpecError

_CHUNK = 1 << 20

# What a stat mode is, for the refusal (a regular file is the only kind read).
_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a named pipe (FIFO)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str | None:
    """None for a regular file, else what the file is instead."""
    if stat.S_ISREG(mode):
        return None
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def read_capped(path: str | Path, max_bytes: int, *, what: str = "the file", field: str | None = None,
                hint: str = "", name: str | None = None) -> bytes:
    """The bytes of the regular file ``path``, of at most ``max_bytes``.

    Parameters
    ----------
    path : str or Path
        The file. Symbolic links are followed (a spec may be linked); what they reach must
        be a regular file.
    max_bytes : int
        The largest accepted size.
    what : str, optional
        The file as messages call it ("the spec file").
    field : str, optional
        The option or field that named the file, for the message (``--plant``).
    hint : str, optional
        What to pass instead, appended to a refusal ("pass the output of ...").
    name : str, optional
        The file's name in messages (default: ``path``).

    Returns
    -------
    bytes

    Raises
    ------
    SpecError
        When the file cannot be opened, is not a regular file (a folder, a pipe, a
        device, a socket) or holds more than ``max_bytes`` bytes. Nothing blocks: a pipe
        is refused before it is opened.
    """
    where = str(path) if name is None else name
    tail = f"; {hint}" if hint else ""

    def refuse(why: str, hinted: bool = True) -> SpecError:
        return SpecError(why + (tail if hinted else ""), path=where, field=field)

    try:
        kind = _kind(os.stat(path).st_mode)
        if kind is not None:
            raise refuse(f"{what} is {kind}, not a regular file")
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | getattr(os, "O_CLOEXEC", 0))
    except OSError as exc:
        raise refuse(f"cannot read {what}: {exc.strerror or exc}", hinted=False) from None
    try:
        st = os.fstat(fd)
        kind = _kind(st.st_mode)          # swapped between the stat and the open
        if kind is not None:
            raise refuse(f"{what} is {kind}, not a regular file")
        if st.st_size > max_bytes:
            raise refuse(f"{what} is larger than {max_bytes} bytes ({st.st_size} bytes)")
        data = _read_at_most(fd, max_bytes + 1)
    except OSError as exc:
        raise refuse(f"cannot read {what}: {exc.strerror or exc}", hinted=False) from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:             # it grew after the fstat
        raise refuse(f"{what} is larger than {max_bytes} bytes")
    return data


def _read_at_most(fd: int, limit: int) -> bytes:
    """Up to ``limit`` bytes of ``fd``, in blocks: never a buffer of the size the file claims."""
    data = bytearray()
    while len(data) < limit:
        block = os.read(fd, min(_CHUNK, limit - len(data)))
        if not block:
            break
        data += block
    return bytes(data)


def _depth(doc: Any) -> int:
    """The nesting depth of a decoded document (0 for a scalar), without recursion."""
    deepest, stack = 0, [(doc, 1)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, (dict, list)):
            deepest = max(deepest, level)
            stack.extend((child, level + 1) for child in (node.values() if isinstance(node, dict) else node))
    return deepest


def loads_json(data: bytes, *, max_depth: int, path: str | Path, field: str | None = None, hint: str = "",
               **hooks: Any) -> Any:
    """Decode the JSON ``data`` that nests at most ``max_depth`` arrays and objects.

    ``hooks`` go to :func:`json.loads` (``parse_int``, ``parse_float``, ``parse_constant``).
    Every failure (not UTF-8, not JSON, nested too deep) is a :class:`SpecError` naming
    ``path`` and ``field``.
    """
    tail = f"; {hint}" if hint else ""
    deep = SpecError(f"JSON nested deeper than {max_depth} levels{tail}", path=str(path), field=field)
    try:
        doc = json.loads(data.decode("utf-8"), **hooks)
    except UnicodeDecodeError as exc:
        raise SpecError(f"not UTF-8 text: {exc.reason} at byte {exc.start}{tail}", path=str(path),
                        field=field) from None
    except json.JSONDecodeError as exc:
        raise SpecError(f"not valid JSON: {exc.msg} (line {exc.lineno}, column {exc.colno}){tail}",
                        path=str(path), field=field) from None
    except ValueError as exc:             # an integer of more than 4300 digits
        raise SpecError(f"not valid JSON: {str(exc).splitlines()[0][:120]}{tail}", path=str(path),
                        field=field) from None
    except RecursionError:                # the C decoder's own limit, about 1000 levels
        raise deep from None
    if _depth(doc) > max_depth:
        raise deep
    return doc


def read_json(path: str | Path, *, max_bytes: int, max_depth: int, what: str = "the file",
              field: str | None = None, hint: str = "") -> Any:
    """:func:`read_capped` then :func:`loads_json`: a small JSON file, every resource bounded."""
    data = read_capped(path, max_bytes, what=what, field=field, hint=hint)
    return loads_json(data, max_depth=max_depth, path=path, field=field, hint=hint)
