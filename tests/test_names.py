"""Issue 7 item 3: names that collide with the generated files, make or Python are refused,
and the generated Makefile cannot destroy itself through make's built-in rules."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from synth.cli import main
from synth.errors import SpecError
from synth.spec.model import load_spec

ROOT = Path(__file__).resolve().parents[1]
PAPER = (ROOT / "specs" / "paper.yaml").read_text()

# Hostile plant names: make's makefile names, the package's own files and targets, Python
# modules that 'import NAME' would load instead of the wrapper, and later C keywords.
BAD_PLANT = ["Makefile", "makefile", "GNUmakefile", "MAKEFILE", "manifest", "Manifest", "build", "all",
             "clean", "shared", "test", "tests", "sys", "os", "ctypes", "numpy", "json", "math",
             "subprocess", "typing", "synth", "casadi", "site", "sitecustomize", "conftest", "bool", "typeof", "alignas"]  # noqa: E501
BAD_AGENT = ["Makefile", "makefile", "GNUmakefile", "manifest", "build"]


def _spec(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "spec.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("name", BAD_PLANT)
def test_colliding_plant_name_is_refused_with_field_and_line(tmp_path, name):
    p = _spec(tmp_path, PAPER.replace("name: paper", f"name: {name}", 1))
    line = next(i for i, s in enumerate(PAPER.splitlines(), 1) if s.startswith("name:"))
    with pytest.raises(SpecError) as info:
        load_spec(p)
    err = info.value
    assert err.field == "name" and err.line == line, str(err)
    assert f"{p}:{line}" in str(err) and "choose another name" in str(err)


@pytest.mark.parametrize("name", BAD_AGENT)
def test_colliding_agent_name_is_refused(tmp_path, name):
    p = _spec(tmp_path, re.sub(r"\bagent2\b", name, PAPER))
    with pytest.raises(SpecError, match=r"agents\[1\]\.name.*choose another name"):
        load_spec(p)


@pytest.mark.parametrize("name", ["paper", "str", "Makefile_plant", "osc", "mathx", "my_test", "build2"])
def test_near_misses_are_accepted(tmp_path, name):
    assert load_spec(_spec(tmp_path, PAPER.replace("name: paper", f"name: {name}", 1))).name == name


def test_cli_refuses_makefile_plant_with_exit_2_and_writes_nothing(tmp_path, capsys):
    p = _spec(tmp_path, PAPER.replace("name: paper", "name: Makefile", 1))
    out = tmp_path / "pkg"
    rc = main(["--plant", str(p), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and "field 'name'" in err, err
    assert not out.exists() and sorted(x.name for x in tmp_path.iterdir()) == ["spec.yaml"]


@pytest.mark.skipif(shutil.which("make") is None or shutil.which("cc") is None, reason="needs make and cc")
def test_generated_makefile_survives_a_makefile_c_beside_it(tmp_path):
    # Before the fix, make's built-in '%: %.c' rule compiled Makefile.c over the Makefile on
    # every run (even 'make clean'), because make first tries to remake its makefiles.
    pkg = tmp_path / "pkg"
    shutil.copytree(ROOT / "generated" / "paper", pkg, ignore=shutil.ignore_patterns("build", "__pycache__"))
    (pkg / "Makefile.c").write_text("int main(void) { return 0; }\n")
    before = (pkg / "Makefile").read_bytes()
    proc = subprocess.run(["make", "clean"], cwd=pkg, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert (pkg / "Makefile").read_bytes() == before
