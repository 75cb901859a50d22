"""generated/ holds the committed output for specs/paper.yaml (n = 2) and bench_chain (n = 3).

Regenerate both into a temporary folder and fail with a unified diff when generated/ is
stale. Refresh with `make generate` (the synth CLI with --force).
"""

from __future__ import annotations

import difflib
from pathlib import Path

import pytest

from synth.emit import package as emit

ROOT = Path(__file__).resolve().parents[1]


def _tracked_files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.is_file()}


@pytest.mark.parametrize("spec, order, golden", emit.GOLDEN, ids=[g[2] for g in emit.GOLDEN])
def test_golden_output_is_current(tmp_path, spec, order, golden):
    fresh = emit.generate(ROOT / spec, order=order, out=tmp_path / Path(golden).name, compile_check=False)
    committed = ROOT / golden
    assert committed.is_dir(), f"{golden} is missing; run `make generate`"
    problems = []
    missing = set(fresh.files) - _tracked_files(committed)
    extra = _tracked_files(committed) - set(fresh.files)
    if missing or extra:
        problems.append(f"files differ: missing {sorted(missing)}, not generated {sorted(extra)}")
    for name in sorted(set(fresh.files) - missing):
        new = (fresh.out_dir / name).read_text(encoding="utf-8").splitlines(keepends=True)
        old = (committed / name).read_text(encoding="utf-8").splitlines(keepends=True)
        if new != old:
            diff = "".join(difflib.unified_diff(old, new, f"{golden}/{name} (committed)",
                                                f"{golden}/{name} (regenerated)", n=2))
            problems.append(diff[:6000])
    assert not problems, f"{golden} is stale; run `make generate` to refresh it:\n" + "\n".join(problems)
