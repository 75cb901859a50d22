"""Reading a small JSON document from an untrusted file, with every resource bounded.

``json.loads`` on its own reads a file of any size (``/dev/zero`` never ends), recurses
once per nesting level (RecursionError at ~1000 levels) and turns a 400-digit integer
into an ``int`` that ``float()`` then refuses (OverflowError; ValueError beyond 4300
digits). Here the file is read at most ``max_bytes + 1`` bytes, the nesting depth is
measured before decoding, and numbers the decoder would mishandle (integers with too many
digits, floats beyond double range, the non-JSON constants NaN and Infinity) come back as
:class:`Refused` markers, so that the caller can name the key that holds them.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from synth.errors import SpecError
from synth.safe_read import read_capped

MAX_BYTES = 1 << 20           # 1 MiB: a point of a few hundred agents fits many times over
MAX_DEPTH = 16
MAX_INT_DIGITS = 20           # a longer integer literal is not a coordinate but an attack

# A JSON string (escapes included); its brackets are data, not nesting.
_STRING = re.compile(rb'"(?:[^"\\]|\\.)*"', re.DOTALL)


@dataclass(frozen=True)
class Refused:
    """A number the decoder read but the caller must refuse; ``why`` says what it was."""
    why: str


def _parse_int(text: str) -> int | Refused:
    digits = len(text.lstrip("-"))
    if digits > MAX_INT_DIGITS:
        return Refused(f"an integer of {digits} digits")
    return int(text)


def _parse_float(text: str) -> float | Refused:
    v = float(text)
    return v if math.isfinite(v) else Refused(f"{text[:24]} is beyond double range")


def _parse_constant(text: str) -> Refused:
    return Refused(f"{text} is not a JSON number")


def _depth(data: bytes) -> tuple[int, int]:
    """The deepest nesting of [ and { outside strings, and the byte offset where it occurs."""
    stripped = _STRING.sub(lambda m: b'"' + b" " * (len(m.group()) - 2) + b'"', data)
    b = np.frombuffer(stripped, dtype=np.uint8)
    step = np.isin(b, (ord("["), ord("{"))).astype(np.int64) - np.isin(b, (ord("]"), ord("}")))
    if not step.size:
        return 0, 0
    level = np.cumsum(step)
    at = int(np.argmax(level))
    return int(level[at]), at


def read_json(path: str | Path, *, where: str, max_bytes: int = MAX_BYTES,
              max_depth: int = MAX_DEPTH) -> Any:
    """The decoded document of ``path``; every limit broken is a :class:`SpecError`."""
    data = read_capped(path, max_bytes, name=where, hint="a point is a small JSON object")
    depth, at = _depth(data)
    if depth > max_depth:
        line = data.count(b"\n", 0, at) + 1
        raise SpecError(f"JSON nested {depth} levels deep (at most {max_depth}); a point nests "
                        f"at most 3 levels", path=where, line=line)
    try:
        text = data.decode("utf-8")
        return json.loads(text, parse_int=_parse_int, parse_float=_parse_float,
                          parse_constant=_parse_constant)
    except UnicodeDecodeError as exc:
        raise SpecError(f"not UTF-8 text: {exc.reason} at byte {exc.start}", path=where) from None
    except json.JSONDecodeError as exc:
        raise SpecError(f"not valid JSON: {exc.msg} (column {exc.colno})", path=where,
                        line=exc.lineno) from None
    except RecursionError:          # cannot happen below max_depth; kept as a last guard
        raise SpecError("JSON nested too deeply", path=where) from None
