"""synth tune's throughput: trials per minute at 1 and 2 local workers, and what the search found.

    .venv/bin/python benchmarks/tune.py [--plant specs/compare/tuning-functions.yaml] [--case case1]
        [--trials 40] [--workers 1,2] [--horizon T] [--backend c|casadi]

Each row is one whole `synth tune` search (the library call, no output folder): the same seed, so
every row runs the same trials (checked: the best trial must agree), and its wall time counts
everything a user waits for, the pool's start and each trial's derivation, C build and
simulations included. A trial is one run per case here (no robustness draws). The load average
is printed after the rows: on a shared machine two workers get less than two cores.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.tune import TuneConfig, tune  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plant", default=str(ROOT / "specs" / "compare" / "tuning-functions.yaml"))
    ap.add_argument("--case", default="case1")
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--workers", default="1,2", help="comma-separated worker counts, one row each")
    ap.add_argument("--horizon", type=float, default=None, help="simulated seconds (default: the spec's)")
    ap.add_argument("--backend", choices=("c", "casadi"), default="c")
    args = ap.parse_args()
    cfg = TuneConfig(backend=args.backend)
    rows, bests = [], set()
    for w in (int(x) for x in args.workers.split(",")):
        t0 = time.perf_counter()
        r = tune(args.plant, cfg, None, case=args.case, trials=args.trials, horizon=args.horizon, workers=w)
        wall = time.perf_counter() - t0
        assert r.doc is not None
        best = r.doc["best"]
        bests.add((best["number"], tuple(sorted(best["params"].items()))))
        held = sum(t["feasible"] for t in r.doc["trials"])
        rows.append((w, wall, 60 * args.trials / wall, best["number"], best["feasible"], held))
    horizon = f"{args.horizon:g} s" if args.horizon is not None else "the spec's"
    print(f"synth tune: {Path(args.plant).name}, {args.case}, {args.trials} trials, backend {args.backend}, "
          f"horizon {horizon}, {os.cpu_count()} cores")
    print("| workers | wall [s] | trials/min | best trial | best feasible | feasible trials |")
    print("|---|---|---|---|---|---|")
    for w, wall, rate, num, ok, held in rows:
        print(f"| {w} | {wall:.1f} | {rate:.1f} | {num} | {'yes' if ok else 'no'} | {held}/{args.trials} |")
    print(f"(load average {os.getloadavg()[0]:.1f} after these runs)")
    if len(bests) != 1:
        sys.exit("the rows found different best trials: the search is not reproducible")


if __name__ == "__main__":
    main()
