"""A run imports only what it needs (issue 25): `synth --help` no CasADi, NumPy, SymPy or
matplotlib; `synth simulate --no-figures` no matplotlib and no SymPy (SymPy came through
synth.analysis.bounds, matplotlib through the console script's early imports).

Each run is a fresh interpreter that goes through the console script (synth_launcher.main,
whose up-front imports are part of what is checked) and prints, last, which of the heavy
modules ``sys.modules`` holds. A test of imports, not of time.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("casadi", "numpy", "sympy", "matplotlib", "scipy.integrate", "scipy.linalg", "scipy.sparse")

_PROBE = """
import json, sys
sys.argv = ["synth", *json.loads(sys.argv[1])]
import synth_launcher
try:
    status = synth_launcher.main()
except SystemExit as exc:          # argparse's --help
    status = exc.code
print("MODULES " + json.dumps({"status": status, "loaded": [m for m in HEAVY if m in sys.modules]}))
""".replace("HEAVY", repr(HEAVY))


def loaded_after(argv: list[str], cwd: Path) -> tuple[int, list[str]]:
    """The exit status of `synth ARGV` and the heavy modules it imported."""
    done = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(argv)], cwd=cwd, capture_output=True,
                          text=True, timeout=300)
    last = [ln for ln in done.stdout.splitlines() if ln.startswith("MODULES ")]
    assert last, done.stdout + done.stderr
    record = json.loads(last[-1][len("MODULES "):])
    return record["status"], record["loaded"]


@pytest.mark.parametrize("argv", [["--help"], ["simulate", "--help"], ["--version"]])
def test_help_imports_no_heavy_module(argv, tmp_path):
    status, loaded = loaded_after(argv, tmp_path)
    assert status == 0
    assert loaded == []


def test_simulate_without_figures_imports_no_matplotlib_and_no_sympy(tmp_path):
    status, loaded = loaded_after(["simulate", "--plant", str(ROOT / "specs" / "paper.yaml"), "--case", "case1",
                                   "--horizon", "0.01", "--no-figures", "--quiet", "--out", str(tmp_path / "r")],
                                  tmp_path)
    assert status == 0
    assert (tmp_path / "r" / "summary.json").is_file()
    assert "matplotlib" not in loaded and "sympy" not in loaded
    assert "casadi" in loaded          # the probe sees what the run imported
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    if summary["cases"]["case1"]["solver"]["method"] == "CVODE":      # the default, with SUNDIALS
        assert not [m for m in loaded if m.startswith("scipy")]        # Radau's imports, not paid


def test_the_package_names_still_resolve_on_first_use():
    done = subprocess.run([sys.executable, "-c", "import sys, synth; before = 'casadi' in sys.modules; "
                           "print(before, synth.load_spec.__name__, synth.DerivedLaw.__name__, synth.derive.__name__)"],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert done.stdout.split() == ["False", "load_spec", "DerivedLaw", "derive"], done.stderr
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        import synth
        synth.nothing  # noqa: B018
