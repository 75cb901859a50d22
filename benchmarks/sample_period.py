"""Sample-period benchmark: the largest safe Ts of specs/paper.yaml against the steady funnels.

    .venv/bin/python benchmarks/sample_period.py [--case case2] [--horizon T] [--beta2 0.03,0.1,0.3,1]
                                                 [--rho 0.1,0.3,1] [--both 1] [--tolerance 0.1]

Each row runs ``synth sample-period`` (synth.simulate.sample_period: bracket, log-scale
bisection, confirmation below the answer; the chosen case, or both; the generated C in double)
on the paper's spec with beta_2.pinf, rho.pinf or both (``--both``) changed, everything else as
printed in the spec. A row that refuses prints ``none >= <min period>`` and the reason.
It prints, per row, the largest safe Ts, the worst ratio there, the first failing Ts and
what fails first, the fastest closed-loop eigenvalue, and the wall time and simulation count of
the search. Read the table backwards for the trade-off: the smallest steady funnel at which
Ts = 1e-4 s or 1e-3 s still holds.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import synth  # noqa: E402
from synth.simulate import sample_period  # noqa: E402
from synth.simulate.options import MAX_SAMPLES  # noqa: E402


def variant(fields: tuple[str, ...], pinf: float) -> synth.Design:
    """specs/paper.yaml with performance.<field>.pinf = pinf for every field of ``fields``."""
    doc = yaml.safe_load((ROOT / "specs" / "paper.yaml").read_text())
    for f in fields:
        doc["performance"][f]["pinf"] = pinf
    return synth.loads_spec(yaml.safe_dump(doc, sort_keys=False), name="paper.yaml").at_order()


def row(fields: tuple[str, ...], pinf: float, args: argparse.Namespace) -> str:
    design = variant(fields, pinf)
    t0 = time.perf_counter()
    r = sample_period(design, case=args.case, horizon=args.horizon, tolerance=args.tolerance, quiet=True,
                      max_simulations=args.max_simulations, min_period=args.min_period)
    wall = time.perf_counter() - t0
    lam = max(r.stiffness, key=lambda s: s.max_abs_eigenvalue)
    floor = args.min_period if args.min_period is not None else max(1e-6, r.horizon / MAX_SAMPLES)
    ts = (f"{r.sample_period:.4g}" if r.sample_period is not None
          else f"none >= {floor:.3g} ({(r.refusal or '').replace('|', '')})")
    worst = f"{r.worst_ratio:.3f}" if r.worst_ratio is not None else "-"
    fail = f"{r.failing_period:.3g}" if r.failing_period is not None else "-"
    first = (f"{r.first_failure.case} {r.first_failure.agent} {r.first_failure.signal} "
             f"t={r.first_failure.time:.3g}" if r.first_failure is not None and r.first_failure.time is not None
             else "-")
    name = " = ".join(f"{f}.pinf" for f in fields)
    line = (f"| {name} = {pinf:g} | {ts} | {worst} | {fail} | {first.replace('|', '')} | "
            f"{lam.max_abs_eigenvalue:.3g} ({lam.case}, {lam.agent}, t={lam.time:.3g}) | {lam.rk4_limit:.2g} | "
            f"{r.simulations} | {wall:.0f} |")
    print(line, flush=True)
    return line


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", default="all", help="a case of specs/paper.yaml, or all")
    ap.add_argument("--horizon", type=float, default=None, help="simulated time (default: the spec's 20 s)")
    ap.add_argument("--beta2", default="0.03,0.1,0.3,1", help="beta_2.pinf values")
    ap.add_argument("--rho", default="0.1,0.3,1", help="rho.pinf values (beta_2.pinf as in the spec)")
    ap.add_argument("--both", default="", help="values set on beta_2.pinf and rho.pinf together")
    ap.add_argument("--min-period", type=float, default=None, help="the smallest period tried (s)")
    ap.add_argument("--tolerance", type=float, default=0.1, help="bisection tolerance (failing/holding - 1)")
    ap.add_argument("--max-simulations", type=int, default=60)
    args = ap.parse_args()
    print(f"# synth sample-period on specs/paper.yaml variants, case {args.case}, "
          f"horizon {args.horizon or 20:g} s, tolerance {args.tolerance:g}")
    print("| variant | largest safe Ts [s] | worst ratio | failing Ts [s] | first failure | "
          "max abs(lambda) [1/s] | RK4 limit [s] | simulations | wall [s] |")
    print("|---|---:|---:|---:|---|---:|---:|---:|---:|")
    for fields, values in ((("beta2",), args.beta2), (("rho",), args.rho), (("beta2", "rho"), args.both)):
        for v in values.split(","):
            if v:
                row(fields, float(v), args)


if __name__ == "__main__":
    main()
