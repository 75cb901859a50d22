"""No module of synth/ over 400 lines and no function over 60 without a stated reason.

Issue 8, section 4: a long function must say why it is long, in a ``# long: <reason>``
comment on the line just above its ``def`` (or above its decorators) or in its docstring.
A module has no such escape: split it into modules of one job instead.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted((ROOT / "synth").rglob("*.py")) + [ROOT / "synth_launcher.py"]
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
MARK = "# long:"


def module_lines(text: str) -> int:
    return len(text.splitlines())


def long_functions(text: str, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int, int]]:
    """(qualified name, line of the def, length) of every function longer than ``limit``
    lines (def to last line, nested functions included) that gives no ``# long:`` reason."""
    lines = text.splitlines()
    out: list[tuple[str, int, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            name = prefix
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                name = f"{prefix}{child.name}"
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = (child.end_lineno or child.lineno) - child.lineno + 1
                first = min([child.lineno] + [d.lineno for d in child.decorator_list])
                above = lines[first - 2] if first >= 2 else ""
                doc = ast.get_docstring(child, clean=False) or ""
                if length > limit and MARK not in above and MARK not in doc:
                    out.append((name, child.lineno, length))
            visit(child, f"{name}." if name != prefix else prefix)

    visit(ast.parse(text), "")
    return out


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_module_is_at_most_400_lines(path):
    n = module_lines(path.read_text(encoding="utf-8"))
    assert n <= MAX_MODULE_LINES, f"{path.relative_to(ROOT)} has {n} lines; split it into modules of one job"


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_no_function_over_60_lines_without_a_reason(path):
    bad = long_functions(path.read_text(encoding="utf-8"))
    assert not bad, "\n".join(f"{path.relative_to(ROOT)}:{line}: {name} is {length} lines; split it or "
                              f"give the reason in a '{MARK}' comment above its def" for name, line, length in bad)


def body(n: int) -> str:
    return "".join(f"    x{k} = {k}\n" for k in range(n))


@pytest.mark.parametrize("text, found", [
    ("def f():\n" + body(59), []),                                   # 60 lines: fine
    ("def f():\n" + body(60), [("f", 1, 61)]),                       # 61 lines: too long
    ("# long: one branch per opcode\ndef f():\n" + body(80), []),    # a reason above the def
    ("# long: the table\n@staticmethod\ndef f():\n" + body(80), []),  # above the decorators
    ('def f():\n    """Doc.\n\n    # long: generated table\n    """\n' + body(80), []),
    ("# long: not this one\n\ndef f():\n" + body(80), [("f", 3, 81)]),  # not directly above
    ("class C:\n    def m(self):\n" + "".join(f"        x{k} = {k}\n" for k in range(70)), [("C.m", 2, 71)]),
    ("def outer():\n    def inner():\n" + "".join(f"        x{k} = {k}\n" for k in range(70)),
     [("outer", 1, 72), ("outer.inner", 2, 71)]),
])
def test_the_length_check_finds_long_functions_and_honours_reasons(text, found):
    assert long_functions(text) == found


def test_the_module_check_counts_lines():
    assert module_lines("a = 1\n" * 401) == 401 > MAX_MODULE_LINES
