"""Safe YAML loading that remembers where each value came from.

PyYAML's SafeLoader already refuses Python tags. On top of it this loader refuses
aliases (so alias bombs cannot expand), caps the file size, and returns
:class:`Node`-annotated mappings so that errors can name the YAML line.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import yaml

from synth.errors import SpecError
from synth.safe_read import read_capped

MAX_BYTES = 1_000_000


class LineDict(dict):
    """A dict that also records the 1-based YAML line of each key."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.lines: dict[Any, int] = {}
        self.line: int | None = None


class LineList(list):
    """A list that records the 1-based YAML line of each item."""

    def __init__(self, *args: Any) -> None:
        super().__init__(*args)
        self.lines: list[int] = []
        self.line: int | None = None


class _Loader(yaml.SafeLoader):
    def compose_node(self, parent, index):  # noqa: ANN001 - PyYAML's signature
        if self.check_event(yaml.AliasEvent):
            event = self.peek_event()
            raise SpecError("YAML aliases (*name) are not allowed in a spec; write the value out",
                            line=event.start_mark.line + 1)
        return super().compose_node(parent, index)

    def construct_object(self, node, deep=False):  # noqa: ANN001 - PyYAML's signature
        try:
            return super().construct_object(node, deep=deep)
        except SpecError:
            raise
        except (ValueError, TypeError, OverflowError):
            # PyYAML's scalar constructors raise these for values such as a
            # 5000-digit integer or the date 2001-13-45.
            text = node.value if isinstance(node.value, str) else ""
            shown = text if len(text) <= 40 else text[:40] + "..."
            raise SpecError(f"cannot read {shown!r} as a YAML {node.tag.rsplit(':', 1)[-1]}; write a plain "
                            "number, string, list or mapping (quote the value to make it a string)",
                            line=node.start_mark.line + 1) from None


def _construct_mapping(loader: _Loader, node: yaml.MappingNode) -> LineDict:
    out = LineDict()
    out.line = node.start_mark.line + 1
    for key_node, value_node in node.value:
        key = loader.construct_object(key_node, deep=True)
        try:
            hash(key)
        except TypeError:
            raise SpecError("mapping keys must be plain scalars", line=key_node.start_mark.line + 1) from None
        if key in out:
            raise SpecError(f"duplicate key {key!r}", line=key_node.start_mark.line + 1)
        out[key] = loader.construct_object(value_node, deep=True)
        out.lines[key] = key_node.start_mark.line + 1
    return out


def _construct_sequence(loader: _Loader, node: yaml.SequenceNode) -> LineList:
    out = LineList(loader.construct_object(child, deep=True) for child in node.value)
    out.lines = [child.start_mark.line + 1 for child in node.value]
    out.line = node.start_mark.line + 1
    return out


# YAML 1.1 reads 1e6 (no dot, no exponent sign) as a string; engineers write it as a number.
_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)

# YAML 1.1 (PyYAML) silently reads 1:20 as the base-60 integer 80 and 010 as the octal 8,
# where YAML 1.2 and every reader of the file see something else. Such plain scalars get a
# tag of their own, resolved before PyYAML's int and float resolvers, whose constructor
# refuses them with the line and the fix.
_AMBIGUOUS_TAG = "tag:synth,2024:yaml11-number"
_AMBIGUOUS = re.compile(r"^(?:[-+]?[1-9][0-9_]*(?::[0-5]?[0-9])+"                 # base-60 int: 1:20
                        r"|[-+]?[0-9][0-9_]*(?::[0-5]?[0-9])+\.[0-9_]*"          # base-60 float: 1:20.5
                        r"|[-+]?0[0-9_]+)$")                                   # octal: 010 (PyYAML's patterns)
for _first in "-+0123456789":
    _Loader.yaml_implicit_resolvers.setdefault(_first, []).insert(0, (_AMBIGUOUS_TAG, _AMBIGUOUS))


def _construct_ambiguous(loader: _Loader, node: yaml.ScalarNode) -> Any:
    text = node.value
    kind = "a base-60 number" if ":" in text else "an octal number"
    value = yaml.SafeLoader.construct_yaml_int(loader, node) if "." not in text \
        else yaml.SafeLoader.construct_yaml_float(loader, node)
    raise SpecError(f"{text!r} is {kind} in YAML 1.1 (it reads as {value!r}) but not in YAML 1.2; write the "
                    f"number you mean in plain decimal, or quote it ('{text}') if it is text",
                    line=node.start_mark.line + 1)


_Loader.add_constructor(_AMBIGUOUS_TAG, _construct_ambiguous)
_Loader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _construct_sequence)


def load_yaml(path: str | Path, what: str = "the spec file") -> tuple[Any, bytes]:
    """Load one YAML document; return it with the raw bytes (for the spec digest).

    ``what`` names the file in messages ("the campaign config")."""
    p = Path(path)
    # Never more than the limit is read, and a pipe or device is refused before open() can block.
    raw = read_capped(p, MAX_BYTES, what=what, hint="a spec or config is a YAML file of a few kilobytes")
    return loads_yaml(raw, str(p)), raw


def loads_yaml(raw: bytes, name: str) -> Any:
    """Parse spec bytes with the safe, alias-free loader; every failure is a SpecError."""
    if len(raw) > MAX_BYTES:
        raise SpecError(f"spec is larger than {MAX_BYTES} bytes; a plant spec is a few kilobytes",
                        path=name)
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise SpecError(f"spec is not UTF-8 text (bad byte at offset {exc.start}); save it as UTF-8",
                        path=name) from None
    try:
        return yaml.load(text, Loader=_Loader)  # noqa: S506 - _Loader is a SafeLoader
    except SpecError as exc:
        raise SpecError(exc.reason, path=name, line=exc.line) from None
    except yaml.MarkedYAMLError as exc:
        line, reason = _yaml_problem(exc, text)
        raise SpecError(reason, path=name, line=line) from None
    except yaml.reader.ReaderError as exc:     # not a MarkedYAMLError: its text spans two lines
        raise SpecError(f"character #x{exc.character:04x} at offset {exc.position} is not allowed in YAML; "
                        "remove it", path=name) from None
    except yaml.YAMLError as exc:
        raise SpecError(f"malformed YAML: {str(exc).splitlines()[0]}", path=name) from None
    except RecursionError:
        raise SpecError("YAML nests too deeply; a spec needs only a few levels", path=name) from None


def _content_lines(lines: list[str]) -> list[int]:
    """The 0-based indices of the lines that hold YAML (not blank, not only a comment)."""
    return [k for k, src in enumerate(lines) if src.strip() and not src.lstrip().startswith("#")]


def _indent(src: str) -> int:
    return len(src) - len(src.lstrip(" "))


def _spaces(k: int) -> str:
    return "1 space" if k == 1 else f"{k} spaces"


def _misindented(lines: list[str], problem: int) -> tuple[int, int]:
    """(bad line, the neighbour it disagrees with), 0-based, for PyYAML's "expected <block end>".

    PyYAML marks the first line that does not fit the block it is in; when the block's first key
    is the one out of step (``   agent1:`` above ``    agent2:``), that is the line after the bad
    one. Of that line and the content line above it, the bad one is the line whose indentation
    is off the file's indentation step (the greatest common divisor of the other lines'
    indents); when neither or both are, PyYAML's line."""
    content = _content_lines(lines)
    above = max((k for k in content if k < problem), default=None)
    if above is None:
        return problem, problem
    step = 0
    for k in content:
        if k not in (above, problem):
            step = math.gcd(step, _indent(lines[k]))
    if step > 1:
        off_above, off_problem = _indent(lines[above]) % step != 0, _indent(lines[problem]) % step != 0
        if off_above and not off_problem:
            return above, problem
    return problem, above


def _yaml_problem(exc: yaml.MarkedYAMLError, text: str) -> tuple[int | None, str]:
    """(line, reason): PyYAML's parser message turned into what to change, on the line to change,
    with that line shown."""
    problem = str(exc.problem or exc.context or "")
    lines = text.splitlines()
    mark = exc.problem_mark or exc.context_mark
    k = mark.line if mark else None
    other = None
    if "could not find expected ':'" in problem and exc.context_mark is not None:
        k = exc.context_mark.line            # the key without its ':' (PyYAML marks the line after it)
    elif "expected <block end>" in problem and k is not None and 0 <= k < len(lines):
        k, other = _misindented(lines, k)
    shown = ""
    if k is not None and 0 <= k < len(lines):
        src = lines[k]
        shown = f"; line {k + 1} reads {(src if len(src) <= 60 else src[:60] + '...')!r}"
    line = k + 1 if k is not None else None
    if "expected <block end>" in problem:
        if other is not None and other != k and k is not None:
            return line, (f"malformed YAML: bad indentation, line {k + 1} is indented {_spaces(_indent(lines[k]))} "
                          f"where line {other + 1} is indented {_indent(lines[other])}; indent every key of a "
                          f"mapping by the same number of spaces{shown}")
        return line, ("malformed YAML: bad indentation, this line is indented less than the lines above it but not "
                      f"as far out as its parent; indent every key of a mapping by the same number of spaces{shown}")
    if "could not find expected ':'" in problem:
        return line, ("malformed YAML: a key without its ':', or a value that goes on to the next line; write "
                      f"'key: value' (quote a value that spans lines){shown}")
    if "mapping values are not allowed" in problem:
        return line, ("malformed YAML: bad indentation or an unquoted ':', this line is indented deeper than the key "
                      "above it, or a value contains ': '; line the key up with its siblings, or quote the "
                      f"value{shown}")
    if "\t" in problem or "'\\t'" in problem:       # PyYAML writes the tab escaped
        return line, f"malformed YAML: a tab in the indentation; YAML indents with spaces only{shown}"
    return line, f"malformed YAML: {problem}{shown}"
