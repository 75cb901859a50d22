"""What a short command imports and what that costs: `synth --help` and `synth simulate
--no-figures` against the bare interpreter (the anchor, measured in the same run).

    .venv/bin/python benchmarks/imports.py [--repeats 5] [--horizon 0.01]

Each command runs through the console script's own code (synth_launcher.main) in a fresh
interpreter; the table gives its best wall and CPU time of the repeats, the ratio of that wall
time to the bare interpreter's (`python -c pass`), and which of the heavy modules (CasADi,
NumPy, SymPy, matplotlib, scipy.integrate) it imported. Targets (issue 25): `synth --help`
under 0.3 s; `simulate --no-figures` imports neither matplotlib nor SymPy.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from short_runs import ROOT, load_line, run_timed  # noqa: E402

HEAVY = ("casadi", "numpy", "sympy", "matplotlib", "scipy.integrate")
PROBE = ("import json, sys\nsys.argv = ['synth', *json.loads(sys.argv[1])]\nimport synth_launcher\n"
         "try:\n    synth_launcher.main()\nexcept SystemExit:\n    pass\n"
         "print('MODULES ' + json.dumps([m for m in HEAVY if m in sys.modules]))\n").replace("HEAVY", repr(HEAVY))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--horizon", type=float, default=0.01, help="the simulate run's horizon (s)")
    a = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="synth-bench-imports-"))
    spec = str(ROOT / "specs" / "paper.yaml")
    rows = [("python -c pass (anchor)", [sys.executable, "-c", "pass"], None),
            ("synth --help", [sys.executable, "-c", PROBE, json.dumps(["--help"])], "help"),
            ("synth simulate --no-figures", [sys.executable, "-c", PROBE, json.dumps(
                ["simulate", "--plant", spec, "--case", "case1", "--horizon", str(a.horizon), "--no-figures",
                 "--quiet", "--out", str(out / "r")])], "sim")]
    print(load_line())
    print(f"\n| command | wall s (best of {a.repeats}) | CPU s | wall / anchor | heavy modules imported |")
    print("|---|---|---|---|---|")
    anchor = None
    for label, argv, probe in rows:
        runs = [run_timed(argv, cwd=out) for _ in range(max(1, a.repeats))]
        wall, cpu = min(r[0] for r in runs), min(r[1] for r in runs)
        anchor = wall if anchor is None else anchor
        mods = "-"
        if probe is not None:
            last = [ln for ln in runs[-1][2].stdout.splitlines() if ln.startswith("MODULES ")]
            mods = (", ".join(json.loads(last[-1][8:])) or "none") if last else "?"
        print(f"| {label} | {wall:.3f} | {cpu:.3f} | {wall / anchor:.1f}x | {mods} |")

if __name__ == "__main__":
    main()
