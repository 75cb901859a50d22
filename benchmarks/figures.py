"""What the figures add to a short run: `synth simulate` with figures against the same run with
--no-figures (the anchor, measured in the same run), wall and CPU time.

    .venv/bin/python benchmarks/figures.py [--horizon 1] [--case all] [--repeats 3]

The runs alternate (with, without, with, ...) so that a change of the machine's load falls on
both; the table gives each one's best of the repeats and the ratio with/without. The figures
are drawn in worker processes while the next case integrates (synth.simulate.figure_pool), so
their CPU time is spent but most of their wall time is hidden when a core is free: on a shared,
loaded machine the wall ratio rises toward the CPU ratio. Target (issue 25): wall ratio <= 1.3
for specs/paper.yaml --horizon 1.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from short_runs import ROOT, SYNTH, load_line, run_timed  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "paper.yaml"))
    ap.add_argument("--horizon", type=float, default=1.0)
    ap.add_argument("--case", default="all")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    out = Path(tempfile.mkdtemp(prefix="synth-bench-figures-"))
    base = [str(SYNTH), "simulate", "--plant", a.spec, "--case", a.case, "--horizon", str(a.horizon), "--quiet"]
    runs: dict[str, list[tuple[float, float]]] = {"--no-figures (anchor)": [], "with figures": []}
    print(load_line() + " (before)")
    for i in range(max(1, a.repeats)):
        for label, extra in (("--no-figures (anchor)", ["--no-figures"]), ("with figures", [])):
            wall, cpu, _ = run_timed([*base, *extra, "--out", str(out / f"r{i}{len(extra)}")])
            runs[label].append((wall, cpu))
    print(load_line() + " (after)")
    print(f"\n| {Path(a.spec).name} --horizon {a.horizon:g} --case {a.case} | wall s (best of {a.repeats}) "
          "| CPU s | wall / anchor | CPU / anchor |")
    print("|---|---|---|---|---|")
    w0 = min(w for w, _ in runs["--no-figures (anchor)"])
    c0 = min(c for _, c in runs["--no-figures (anchor)"])
    for label, rs in runs.items():
        w, c = min(w for w, _ in rs), min(c for _, c in rs)
        print(f"| {label} | {w:.2f} | {c:.2f} | {w / w0:.2f}x | {c / c0:.2f}x |")
    pngs = sorted(p.name for p in (out / "r00").glob("*.png"))
    print(f"\nfigures per run: {len(pngs)} ({', '.join(pngs)})")


if __name__ == "__main__":
    main()
