"""generated/ holds the committed output of the example specs.

Each folder's manifest.json names its spec (in specs/), its order and its precision, so the
list of golden folders is the folders themselves. Each is regenerated into a temporary
folder; a stale one fails with a unified diff. ``pytest --update-golden`` rewrites it.
"""

from __future__ import annotations

import difflib
import json
import shutil
from pathlib import Path

import pytest

from synth.emit import generate

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = sorted(p.parent for p in (ROOT / "generated").glob("*/manifest.json"))


def _tracked_files(folder: Path) -> set[str]:
    return {p.name for p in folder.iterdir() if p.is_file()}


def _source(folder: Path) -> tuple[Path, int, str]:
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    return ROOT / "specs" / manifest["spec"], int(manifest["order"]), manifest["precision"]


def test_every_example_spec_has_a_golden_folder():
    specs = {p.name for p in (ROOT / "specs").glob("*.yaml")}
    assert specs == {_source(g)[0].name for g in GOLDEN}, "run `pytest --update-golden` or `make generate`"


@pytest.mark.parametrize("golden", GOLDEN, ids=[g.name for g in GOLDEN])
def test_golden_output_is_current(tmp_path, golden, update_golden):
    spec, order, precision = _source(golden)
    if update_golden:
        # generated/ is the repository's own output: rewritten whole, so that a file a new
        # synth version adds (and the old manifest does not list) is not refused as foreign.
        fresh = generate(spec, order=order, out=tmp_path / "new" / golden.name, precision=precision)
        shutil.rmtree(golden)
        shutil.copytree(fresh.out_dir, golden)
    fresh = generate(spec, order=order, out=tmp_path / golden.name, precision=precision,
                     compile_check=False)
    problems = []
    missing = set(fresh.files) - _tracked_files(golden)
    extra = _tracked_files(golden) - set(fresh.files)
    if missing or extra:
        problems.append(f"files differ: missing {sorted(missing)}, not generated {sorted(extra)}")
    for name in sorted(set(fresh.files) - missing):
        new = (fresh.out_dir / name).read_text(encoding="utf-8").splitlines(keepends=True)
        old = (golden / name).read_text(encoding="utf-8").splitlines(keepends=True)
        if new != old:
            diff = "".join(difflib.unified_diff(old, new, f"{golden.name}/{name} (committed)",
                                                f"{golden.name}/{name} (regenerated)", n=2))
            problems.append(diff[:6000])
    assert not problems, (f"generated/{golden.name} is stale; run `pytest --update-golden` "
                          "(or `make generate`) to refresh it:\n" + "\n".join(problems))
