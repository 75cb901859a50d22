"""The project stands alone: nothing points outside the repository, and the paper's
corrections live in docs/paper-corrections.md, whose references to tests resolve."""

from __future__ import annotations

import ast
import math
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "paper-corrections.md"
# Built from pieces so that this file does not match itself.
OUTSIDE = re.compile("(" + r"\.\./" + "shared" + "|" + r"\b" + "shared" + "/" + "|" + "NOTES" + r"\.md" + ")")
SCANNED = ("README.md", "Makefile", "pyproject.toml", "synth", "templates", "tests", "generated", "specs",
           "benchmarks", "docs")


def outside_references(root: Path) -> list[str]:
    hits = []
    for top in SCANNED:
        base = root / top
        for path in ([base] if base.is_file() else sorted(base.rglob("*"))):
            if not path.is_file() or "__pycache__" in path.parts or "build" in path.parts:
                continue
            try:
                text = path.read_text(encoding="utf-8")
            except (UnicodeDecodeError, OSError):
                continue
            for no, line in enumerate(text.splitlines(), 1):
                if OUTSIDE.search(line):
                    hits.append(f"{path.relative_to(root)}:{no}: {line.strip()}")
    return hits


def test_nothing_points_outside_the_repository():
    assert outside_references(ROOT) == []


def test_the_scan_can_fail(tmp_path):
    (tmp_path / "README.md").write_text("see ." + "./" + "shared" + "/" + "NOTES" + ".md\n", encoding="utf-8")
    (tmp_path / "synth").mkdir()
    (tmp_path / "synth" / "x.py").write_text("# as in " + "shared" + "/paper.tex\n", encoding="utf-8")
    assert len(outside_references(tmp_path)) == 2


def test_the_corrections_page_covers_each_correction():
    text = DOC.read_text(encoding="utf-8")
    for needle in ("(T1.2)", "(T1.3)", "mu e_1", "n = 1", "eq. (7)", "O/M", "M O", "Theorem 1",
                   "Fig. 2", "0.41582", "stiff", "Lyapunov identity", "eq. (36)", "eq. (12)"):
        assert needle in text, needle


def _test_functions(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return {node.name for node in tree.body if isinstance(node, ast.FunctionDef)}


def test_the_corrections_page_cites_tests_that_exist():
    text = DOC.read_text(encoding="utf-8")
    cited = re.findall(r"tests/(test_\w+\.py)(?:::(\w+))?", text)
    assert len(cited) >= 8
    for file, func in cited:
        path = ROOT / "tests" / file
        assert path.is_file(), file
        if func:
            assert func in _test_functions(path), f"{file}::{func}"


def test_the_corrections_page_says_which_filter_form_the_code_uses():
    """The page says the default filter is the proof's M O and that eq. (7)'s printed O/M is
    the opt-in ``filter_law: printed``; the derivation must agree with both."""
    import casadi as ca

    import synth
    spec = ROOT / "specs" / "paper.yaml"
    for form, text in (("proof", None), ("printed", spec.read_text(encoding="utf-8") + "filter_law: printed\n")):
        plant = spec if text is None else synth.loads_spec(text, "paper.yaml")
        law = synth.derive(plant)
        assert law.design.filter_law == form
        design, a = law.design, law.agents[2]        # agent 3: pinned, no neighbours
        nu, zbar, zf = (float(v) for v in a.filter(0.0, [0.5, 0.2], ca.DM.zeros(0, 1)))
        assert abs(zf) > 0.05                        # where O/M and M O differ
        rho = design.rho.value(0.0, design.iota)
        O, M = math.log((1 + zf) / (1 - zf)), 1 / (1 - zf ** 2)
        c = design.agents[2].filter_c
        want, other = (M * O, O / M) if form == "proof" else (O / M, M * O)
        assert nu == pytest.approx(-(c / rho) * want, rel=1e-12)
        assert nu != pytest.approx(-(c / rho) * other, rel=1e-6)
    doc = DOC.read_text(encoding="utf-8")
    assert "the proof's `M O` by default" in doc and "`filter_law: printed`" in doc


def test_report_points_to_the_corrections_page():
    from synth.analysis.report import CORRECTIONS_DOC
    assert "docs/paper-corrections.md" in CORRECTIONS_DOC and DOC.is_file()
