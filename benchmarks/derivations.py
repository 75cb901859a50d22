"""How many times one `synth simulate` derives the law, and its wall time, at order n.

    .venv/bin/python benchmarks/derivations.py [--orders 2,4,8] [--horizon 0.01]

The spec is specs/bench_chain.yaml with a short simulation section added (initial filter
states on the leader's derivatives, so every funnel starts at zero error). Every derivation
builds the control kernel once, so the count is the number of kernel builds.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.cli import main  # noqa: E402


def _derive_module():
    for name in ("synth.law.backstepping", "synth.derive"):   # this layout, or the flat one before it
        try:
            return importlib.import_module(name)
        except ImportError:
            continue
    raise SystemExit("cannot find synth's derive module")


def spec_text(n: int, horizon: float) -> str:
    y0 = [0.0, 1.0, 0.0, -1.0] * ((n + 3) // 4)          # sin(t) and its derivatives at 0
    base = (ROOT / "specs" / "bench_chain.yaml").read_text()
    return base + (f"simulation:\n  horizon: {horizon}\n  agents:\n"
                   f"    chain: {{theta: [0.5, 0.5], x0: {[0.0] * n}, yhat0: {y0[:n]}}}\n"
                   f"  cases:\n    case1: {{chain: 1 + 0.1*sin(x1)}}\n")


def run(n: int, horizon: float) -> tuple[int, float, int]:
    mod = _derive_module()
    real = mod._control_functions
    count = [0]

    def counting(*a, **k):
        count[0] += 1
        return real(*a, **k)

    mod._control_functions = counting
    try:
        with tempfile.TemporaryDirectory() as tmp:
            spec = Path(tmp) / "chain.yaml"
            spec.write_text(spec_text(n, horizon))
            t0 = time.perf_counter()
            rc = main(["simulate", "--plant", str(spec), "--order", str(n), "--quiet",
                       "--out", str(Path(tmp) / "out")])
            wall = time.perf_counter() - t0
    finally:
        mod._control_functions = real
    return count[0], wall, rc


def cli() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--orders", default="2,4,8")
    ap.add_argument("--horizon", type=float, default=0.01)
    args = ap.parse_args()
    print(f"| n | derivations per `synth simulate` | wall s (horizon {args.horizon} s, C backend) | exit |")
    print("|---|---|---|---|")
    for n in (int(v) for v in args.orders.split(",")):
        c, w, rc = run(n, args.horizon)
        print(f"| {n} | {c} | {w:.1f} | {rc} |", flush=True)


if __name__ == "__main__":
    cli()
