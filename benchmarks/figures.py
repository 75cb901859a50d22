"""What the figures add to a short run: `synth simulate` with figures against the same run with
--no-figures (the anchor, measured in the same run), wall and CPU time.

    .venv/bin/python benchmarks/figures.py [--horizon 1] [--case all] [--repeats 3]

The runs alternate (with, without, with, ...) so that a change of the machine's load falls on
both; the table gives each one's best of the repeats and the ratio with/without. The figures
are drawn in worker processes while the next case integrates (synth.simulate.figure_pool), so
their CPU time is spent but most of their wall time is hidden when a core is free: on a shared,
loaded machine the wall ratio rises toward the CPU ratio. Target (issue 25): wall ratio <= 1.3
for specs/paper.yaml --horizon 1.

A second table gives each figure's CPU time as one figure worker spends it: one process that
holds a run's numbers starts as a worker does (matplotlib's import and its warm-up,
synth.simulate.figure_pool.prepare), then draws every case's figures in the pool's order.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from short_runs import ROOT, SYNTH, load_line, run_timed  # noqa: E402

# One figure worker's work, timed in a fresh process (the run's numbers first, untimed).
_PER_FIGURE = """
import gc, sys, time
from synth.simulate import figure_pool, simulate
from synth.simulate.figure_marks import marks_of
from synth.spec.model import load_spec
from synth.spec.paper import is_paper
spec, case, horizon = sys.argv[1], sys.argv[2], float(sys.argv[3])
result = simulate(spec, case=case, horizon=horizon, quiet=True, out=None)
design = load_spec(spec).at_order(None)
marks, paper = marks_of(design), is_paper(design.name)
gc.freeze()             # what the run does before it forks its workers
t0 = time.process_time()
figure_pool.prepare()
print(f"| matplotlib's import and warm-up | {time.process_time() - t0:.3f} |")
total = time.process_time() - t0
for c in result.cases:
    for kind in figure_pool.KINDS:
        t = time.process_time()
        figure_pool.draw_png(kind, c, result.agents, paper, marks, c.trajectory["x"].shape[2])
        dt = time.process_time() - t
        total += dt
        print(f"| {c.case}_{kind}.png | {dt:.3f} |")
print(f"| all, import included | {total:.3f} |")
"""


def per_figure(spec: str, case: str, horizon: float) -> str:
    """The rows of the per-figure table (figure, CPU s), from one fresh process."""
    done = subprocess.run([sys.executable, "-c", _PER_FIGURE, spec, case, repr(horizon)], cwd=ROOT,
                          capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"the per-figure probe failed: {done.stderr.strip()[-500:]}")
    return done.stdout.strip()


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
    print("\n| one figure worker's work, in order | CPU s |\n|---|---|")
    print(per_figure(a.spec, a.case, a.horizon))


if __name__ == "__main__":
    main()
