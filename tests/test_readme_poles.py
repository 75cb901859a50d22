"""The linearisation snippet of docs/integration.md runs as written and prints the poles it quotes."""

from __future__ import annotations

import contextlib
import io
import re
from pathlib import Path

import pytest

pytest.importorskip("control")

ROOT = Path(__file__).resolve().parents[1]
SECTION = "**Linearised poles.**"


def _section() -> str:
    text = (ROOT / "docs" / "integration.md").read_text(encoding="utf-8")
    start = text.index(SECTION)
    return text[start:text.index("\n**", start + len(SECTION))]


def _poles(lines: str) -> list[tuple[float, complex, float]]:
    """(t, fastest pole, largest real part) from the printed lines."""
    pattern = re.compile(r"t = +([\d.]+) s: fastest pole (\S+), largest real part (\S+) \(1/s\)")
    return [(float(t), complex(p.replace("+-", "-")), float(r)) for t, p, r in pattern.findall(lines)]


@pytest.mark.slow
def test_readme_snippet_prints_the_quoted_poles(monkeypatch) -> None:
    section = _section()
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None, "the poles section of docs/integration.md lost its snippet"
    quoted = _poles(section[code.end():])
    assert [t for t, _, _ in quoted] == [0, 1, 10, 17.3]
    monkeypatch.chdir(ROOT)                       # the snippet names specs/paper.yaml
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code.group(1), "docs/integration.md", "exec"), {"__name__": "readme"})
    printed = _poles(out.getvalue())
    assert [t for t, _, _ in printed] == [t for t, _, _ in quoted]
    for (t, p, r), (_, q, s) in zip(printed, quoted):
        assert abs(p - q) <= 0.01 * abs(q), (t, p, q)
        assert abs(r - s) <= 0.01 * abs(s) + 1e-3, (t, r, s)
