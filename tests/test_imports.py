"""The package's import graph has no cycle, and no module reaches into another's private names.

Every ``import`` and ``from ... import`` of every module under synth/ is read with ``ast``,
function-level imports included (a cycle hidden inside a function is still a cycle).
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "synth"


def module_name(path: Path, root: Path = PACKAGE) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports_of(path: Path, root: Path = PACKAGE) -> set[tuple[str, str | None]]:
    """(module, imported name or None) for every import of ``path`` inside the package."""
    me = module_name(path, root)
    is_pkg = path.name == "__init__.py"
    base = me.split(".") if is_pkg else me.split(".")[:-1]
    out: set[tuple[str, str | None]] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out.update((a.name, None) for a in node.names if a.name.split(".")[0] == root.name)
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                mod = ".".join(base[: len(base) - node.level + 1] + ([mod] if mod else []))
            if mod.split(".")[0] == root.name:
                out.update((mod, a.name) for a in node.names)
    return out


def graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the package modules it imports (``from pkg import sub`` counts as ``pkg.sub``)."""
    files = {module_name(p, root): p for p in root.rglob("*.py")}
    edges: dict[str, set[str]] = {m: set() for m in files}
    for m, p in files.items():
        mine = {".".join(m.split(".")[:k]) for k in range(1, m.count(".") + 1)}
        for mod, name in imports_of(p, root):
            target = f"{mod}.{name}" if name and f"{mod}.{name}" in files else mod
            # Importing a.b.c first runs a/__init__ and a/b/__init__: those are edges too,
            # except the importer's own enclosing packages (already being imported).
            parts = target.split(".")
            for t in {".".join(parts[:k]) for k in range(1, len(parts) + 1)} - mine:
                if t in files and t != m:
                    edges[m].add(t)
    return edges


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """A cycle as a list of modules (first == last), or None. A package's own __init__
    importing its submodules is not a cycle unless a submodule imports back a module that
    imports it."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for t in sorted(edges[m]):
            # A submodule importing from its parent package's __init__ is the usual re-export
            # pattern only when the parent does not import it back; the DFS catches that.
            if state.get(t) == 1:
                return stack[stack.index(t):] + [t]
            if t not in state:
                found = visit(t)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return None


def test_the_package_has_no_import_cycle():
    cycle = find_cycle(graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_no_module_imports_a_private_name_of_another():
    bad = []
    for p in PACKAGE.rglob("*.py"):
        for mod, name in imports_of(p):
            if name and name.startswith("_") and not name.startswith("__") and mod != module_name(p):
                # ``from synth.x import _y``: reaching into x's private names.
                if f"{mod}.{name}" not in graph():  # a private *module* is fine
                    bad.append(f"{module_name(p)} imports {mod}.{name}")
    assert not bad, "\n".join(sorted(bad))


@pytest.mark.parametrize("files, cyclic", [
    ({"a.py": "from pkg import b\n", "b.py": "def f():\n    from pkg.a import x\n"}, True),
    ({"a.py": "from . import b\n", "b.py": "import os\n"}, False),
    ({"__init__.py": "from pkg.a import x\n", "a.py": "from pkg.b import y\n", "b.py": "z = 1\n"}, False),
    ({"a.py": "from .b import y\n", "b.py": "from .c import z\n", "c.py": "from .a import x\n"}, True),
])
def test_the_cycle_finder_finds_function_level_and_relative_cycles(tmp_path, files, cyclic):
    root = tmp_path / "pkg"
    root.mkdir()
    (root / "__init__.py").write_text("")
    for name, text in files.items():
        (root / name).write_text(text)
    assert (find_cycle(graph(root)) is not None) == cyclic
