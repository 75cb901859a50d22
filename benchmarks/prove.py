"""Benchmark of ``synth --proof eva`` / ``make prove`` (issue 27): prints a Markdown table.

For each spec and precision it generates the package with ``--proof eva`` into a temporary
folder and runs Frama-C's Eva on every agent's harness (the Makefile's rule for that agent's
``build/prove/<agent>_eva.alarms``), one agent at a time, and prints per agent the analysis' CPU
time (user + system of the frama-c process and its children), its wall time and the number of
alarms. The default rows are the paper and every law family of specs/compare/, then
specs/bench_chain.yaml at n = 2..4 over the default box of docs/reliability.md.

Run:  .venv/bin/python benchmarks/prove.py [--specs S ...] [--orders 2 3 4] [--precisions double float]
      [--agents K]
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.emit import generate  # noqa: E402

COMPARE = sorted(str(p.relative_to(ROOT)) for p in (ROOT / "specs" / "compare").glob("*.yaml"))
# bench_chain's proof box, appended to its spec (the default box: docs/reliability.md).
CHAIN_PROOF = ""


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def prove_rows(spec: Path, order: int | None, precision: str, folder: Path, agents: int | None) -> list[tuple]:
    """(agent, CPU s, wall s, alarms) of every agent of ``spec`` (the first ``agents`` only)."""
    result = generate(spec, order=order, out=folder, precision=precision, proof="eva")
    harnesses = sorted(f for f in result.files if f.endswith("_eva.c"))[:agents]
    rows = []
    for h in harnesses:
        target = f"build/prove/{h[:-2]}.alarms"
        cpu0, t0 = _children_cpu(), time.perf_counter()
        subprocess.run(["make", "-s", target], cwd=folder, check=True, capture_output=True)
        wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
        line = (folder / target).read_text().strip()
        name, _, verdict = line.partition(": ")
        rows.append((name, cpu, wall, verdict.split()[0] if verdict.endswith(" alarms") else verdict))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--specs", nargs="*", default=COMPARE, help="specs with a fixed order (default: specs/compare/)")
    ap.add_argument("--orders", nargs="*", type=int, default=[2, 3, 4], help="bench_chain orders (none: skip)")
    ap.add_argument("--precisions", nargs="*", default=["double", "float"], choices=("double", "float"))
    ap.add_argument("--agents", type=int, default=None, help="analyse only the first K agents of each spec")
    args = ap.parse_args()
    if shutil.which("frama-c") is None:
        print("frama-c is not installed (Debian: frama-c-base)", file=sys.stderr)
        return 1
    print("| spec | precision | agent | CPU s | wall s | alarms |")
    print("|---|---|---|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        chain = Path(tmp) / "bench_chain.yaml"
        chain.write_text((ROOT / "specs" / "bench_chain.yaml").read_text() + CHAIN_PROOF)
        jobs = [(ROOT / s, None, Path(s).stem) for s in args.specs]
        jobs += [(chain, n, f"bench_chain n = {n}") for n in args.orders]
        for k, (spec, order, label) in enumerate(jobs):
            for precision in args.precisions:
                folder = Path(tmp) / f"p{k}-{precision}"
                for name, cpu, wall, alarms in prove_rows(spec, order, precision, folder, args.agents):
                    print(f"| {label} | {precision} | {name} | {cpu:.1f} | {wall:.1f} | {alarms} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
