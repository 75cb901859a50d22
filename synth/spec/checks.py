"""The located checks every part of the spec parser shares.

:class:`Ctx` carries the spec's file name so each check raises a :class:`SpecError` that names
the file, the field and the YAML line; the rest are the identifier, order and strict-feedback
checks used both when a spec is read and when it is fixed at an order.
"""

from __future__ import annotations

import difflib
import keyword
import math
import re
from collections.abc import Sequence, Set
from typing import Any

from synth.errors import SpecError
from synth.spec import expr as ex
from synth.spec import names
from synth.spec.fields import SECTIONS
from synth.spec.records import MAX_MAGNITUDE, MAX_ORDER
from synth.spec.yamlio import LineDict
from synth.words import plural

C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,31}$")
C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern
float for goto if inline int long register restrict return short signed sizeof static struct switch
typedef union unsigned void volatile while _Bool _Complex _Imaginary""".split())
X_NAME = re.compile(r"^x([1-9][0-9]?)$")



# ----------------------------------------------------------------------------- helpers

def did_you_mean(key: Any, known: Sequence[str]) -> str:
    """"did you mean 'K'? " for the known key closest to a mistyped ``key`` (difflib), or "":
    every validator (spec, law mapping, campaign file) words its suggestion so."""
    close = difflib.get_close_matches(str(key), list(known), n=1)
    return f"did you mean '{close[0]}'? " if close else ""


class Ctx:
    """Carries the file name so every check can raise a located SpecError."""

    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, field: str, message: str, line: int | None = None) -> SpecError:
        return SpecError(message, path=self.path, field=field, line=line)

    def mapping(self, value: Any, field: str, line: int | None = None) -> LineDict:
        if not isinstance(value, dict):
            raise self.error(field, f"expected a mapping, got {kind(value)}", line)
        return value if isinstance(value, LineDict) else LineDict(value)

    def keys(self, m: LineDict, field: str, required: Set[str], optional: Set[str]) -> None:
        for key in m:
            if key not in required | optional:
                known = sorted(required | optional)
                guess = did_you_mean(key, known)
                raise self.error(f"{field}.{key}" if field else str(key),
                                 f"unknown key; {guess}expected one of: {', '.join(known)}", m.lines.get(key))
        for key in sorted(required):
            if key not in m:
                # A key of one section only, found deeper inside this mapping, is out of place there.
                unique = sum(key in r | o for r, o in SECTIONS.values()) == 1
                where = _nested_key(m, key, field) if unique else None
                if where is None:
                    raise self.error(f"{field}.{key}" if field else key, "is missing; this key is required", m.line)
                level = f"the other keys of '{field}'" if field else "the top-level keys"
                raise self.error(f"{field}.{key}" if field else key,
                                 f"is missing here, but this line has a '{key}' key inside '{where[0]}': is it "
                                 f"indented too far? Line it up with {level}", where[1] or m.line)

    def number(self, value: Any, field: str, line: int | None, *, positive: bool = False,
               integer: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(field, f"expected a number, got {kind(value)}", line)
        if integer and (not isinstance(value, int)):
            raise self.error(field, f"expected an integer, got {value!r}", line)
        try:
            finite = math.isfinite(value) and abs(float(value)) <= MAX_MAGNITUDE
        except OverflowError:           # an integer beyond double precision
            finite = False
        if not finite:
            raise self.error(field, f"must be a finite number of magnitude at most {MAX_MAGNITUDE:g}", line)
        if positive and value <= 0:
            raise self.error(field, f"must be positive, got {value!r}", line)
        return value

    def vector(self, value: Any, field: str, line: int | None, *, length: int | None = None,
               hint: str = "") -> tuple[float, ...]:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list):
            raise self.error(field, f"expected a list of numbers, got {kind(value)}", line)
        lines = getattr(value, "lines", [])
        out = tuple(float(self.number(v, f"{field}[{i}]", lines[i] if i < len(lines) else line))
                    for i, v in enumerate(value))
        if length is not None and len(out) != length:
            raise self.error(field, f"has {plural(len(out), 'entry')}; it needs {length}"
                             + (f" ({hint})" if hint else ""), line)
        return out


# The filter input nu_i. "proof": -(c_i/rho) M_i O_i, the form eqs. (9) and (12) use and the
# only one that grows without bound at the funnel's edge (Theorem 1 needs it); "printed":
# -(c_i/rho) O_i / M_i, eq. (7) literally, which tends to 0 at the edge (docs/paper-corrections.md).
FILTER_LAWS = ("proof", "printed")


def filter_law_of(top: LineDict, ctx: Ctx) -> str:
    filter_law = top.get("filter_law", "proof")
    if not isinstance(filter_law, str) or filter_law not in FILTER_LAWS:
        raise ctx.error("filter_law", f"expected 'proof' (the form Theorem 1 covers, the default) or 'printed' "
                        f"(eq. (7) as printed), got {filter_law!r}", top.lines.get("filter_law"))
    return filter_law


def _nested_key(m: Any, key: str, field: str, depth: int = 0) -> tuple[str, int | None] | None:
    """Where ``key`` sits deeper inside ``m`` (the field path and its YAML line), if anywhere: a
    required key indented one level too far reads as missing."""
    if depth > 20:
        return None
    items = list(m.items()) if isinstance(m, dict) else list(enumerate(m)) if isinstance(m, list) else []
    for k, v in items:
        here = f"{field}[{k}]" if isinstance(m, list) else (f"{field}.{k}" if field else str(k))
        if isinstance(v, dict) and key in v:
            return here, getattr(v, "lines", {}).get(key)
        found = _nested_key(v, key, here, depth + 1)
        if found:
            return found
    return None


def choose_agent(names: Sequence[str], choice: Any, field: str, path: str | None = None) -> int:
    """The 1-based number of the agent ``choice`` names: an agent's name, or its 1-based index (an
    int or a string of digits; agent names are C identifiers, so the two cannot be confused)."""
    if isinstance(choice, str) and choice.strip() in names:
        return list(names).index(choice.strip()) + 1
    text = choice.strip() if isinstance(choice, str) else choice
    if isinstance(text, str) and text.isdigit():
        text = int(text)
    if isinstance(text, int) and not isinstance(text, bool) and 1 <= text <= len(names):
        return text
    shown = ", ".join(names[:8]) + (", ..." if len(names) > 8 else "")
    raise SpecError(f"no agent {str(choice)[:40]!r}; give an agent's name ({shown}) or its number 1..{len(names)}",
                    path=path, field=field)


def kind(value: Any) -> str:
    for typ, word in ((bool, "a boolean"), (dict, "a mapping"), (list, "a list"), (str, "a string"),
                      (int, "an integer"), (float, "a number")):
        if isinstance(value, typ):
            return word
    return "nothing" if value is None else type(value).__name__


def check_c_identifier(name: Any, field: str, ctx: Ctx, line: int | None) -> str:
    """Refuse any name that could not be pasted into C as an identifier."""
    if not isinstance(name, str) or not C_IDENT.match(name) or name in C_KEYWORDS \
            or keyword.iskeyword(name) or name.startswith("__") or re.match(r"^_[A-Z]", name):
        shown = repr(name) if not isinstance(name, str) or len(name) <= 40 else repr(name[:40] + "...")
        raise ctx.error(field, f"{shown} is not a valid C identifier; use letters, digits and "
                               "underscores (at most 32, not starting with a digit, not a C or Python keyword, "
                               "not starting with __ or _ and a capital), e.g. paper_4agents", line)
    return name


def refuse_collision(name: str, field: str, ctx: Ctx, line: int | None, *, plant: bool) -> None:
    why = names.collision(name, plant=plant)
    if why:
        kind = "plant" if plant else "agent"
        # the first of two spellings that is itself free ("plant" -> "agent_plant", not "plant_agent")
        hint = next(c for c in (f"{name}_{kind}", f"{kind}_{name}", f"my_{name}_{kind}")
                    if names.collision(c, plant=plant) is None)
        raise ctx.error(field, f"{why}; choose another name, e.g. {hint}", line)


# ----------------------------------------------------------------------------- loading


def check_order(order: int, ctx: Ctx, field: str, line: int | None) -> None:
    if order < 1:
        raise ctx.error(field, f"the order n = {order} must be at least 1", line)
    if order > MAX_ORDER:
        raise ctx.error(field, f"the order n = {order} is above the supported maximum {MAX_ORDER}", line)


def check_strict_feedback(items: tuple, k: int, field: str, line: int | None, ctx: Ctx,
                           generic: bool = False) -> None:
    for item in items:
        tree = item.tree if isinstance(item, ex.ParsedExpr) else item
        for sym in ex.free_symbols(tree):
            mt = X_NAME.match(sym)
            if mt and int(mt.group(1)) > k:
                if generic:
                    last = int(mt.group(1)) - 1
                    steps = f"phi_{k}" if last == k else f"phi_{k} to phi_{last}"
                    raise ctx.error(field, f"the generic entry serves step {k} and uses {sym}, but a strict-feedback "
                                    f"plant lets phi_{k} depend on {states_upto(k)} only; list {steps} "
                                    f"explicitly or drop {sym}", line)
                raise ctx.error(field, f"phi_{k} uses {sym}, but a strict-feedback plant lets phi_{k} depend "
                                f"on {states_upto(k)} only; move that term to a later step", line)


def states_upto(k: int) -> str:
    """'x1' or 'x1..xk' (never 'x1..x1'): the first k states, for messages."""
    return "x1" if k == 1 else f"x1..x{k}"


def agent_limit(m: Any, field: str, ctx: Ctx) -> float | None:
    """``agents[i].u_max``: the agent's own actuator limit (None when the key is absent: the
    spec's global ``u_max`` applies). A positive number; an empty value is refused, since it
    would read as "no limit" beside a global one."""
    if "u_max" not in m:
        return None
    line = m.lines.get("u_max")
    if m["u_max"] is None:
        raise ctx.error(f"{field}.u_max", "is empty; give this agent's actuator limit as a positive number, "
                        "or drop the key to use the spec's global u_max", line)
    return float(ctx.number(m["u_max"], f"{field}.u_max", line, positive=True))


def global_limit(top: Any, ctx: Ctx) -> float | None:
    """The top-level ``u_max``: every agent's actuator limit unless it has its own (None, or
    ``u_max: null``: no limit)."""
    if top.get("u_max") is None:
        return None
    return float(ctx.number(top["u_max"], "u_max", top.lines.get("u_max"), positive=True))
