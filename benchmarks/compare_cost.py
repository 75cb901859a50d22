"""What `synth compare` costs against the sum of its simulations (the anchor, measured in the
same run): CPU time of the command and of every process it waited for (compilers, QEMU).

    .venv/bin/python benchmarks/compare_cost.py [--case case1] [--horizon H] [--specs A.yaml B.yaml ...]
                                                [--no-warm | --cold]

Rows: one `synth simulate --plant SPEC --case C --no-figures --quiet` per spec (each its own
process, as a user would run them; their sum is the anchor), `synth compare` with --host-only
(the simulations and the overlay figure only) and `synth compare` as it runs by default (also
each law's Cortex-M4 .text and its instructions per step under QEMU). The cache (generated
packages, their host libraries, the Cortex-M4 objects) is warmed by a first compare that is not
counted, so that no row pays a build another does not; with --cold every row instead runs with
its own empty SYNTH_CACHE, so that each pays every build it needs (the first run on a machine).
Target: `synth compare specs/compare/*.yaml --case case1` under 6 s of CPU.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from short_runs import ROOT, SYNTH, load_line, run_timed  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--specs", nargs="+", default=sorted(str(p) for p in (ROOT / "specs" / "compare").glob("*.yaml")))
    ap.add_argument("--case", default="case1")
    ap.add_argument("--horizon", type=float, default=None)
    ap.add_argument("--no-warm", action="store_true", help="no warm-up compare first (the cache is warm already)")
    ap.add_argument("--cold", action="store_true",
                    help="every row with its own empty SYNTH_CACHE (no warm-up; each row builds what it needs)")
    ap.add_argument("--host-only", action="store_true", help="leave out the default compare (no QEMU, no gcc-arm)")
    a = ap.parse_args()
    a.specs = [str(p if p.is_absolute() or p.exists() else ROOT / p) for p in map(Path, a.specs)]
    out = Path(tempfile.mkdtemp(prefix="synth-bench-compare-"))
    hz = [] if a.horizon is None else ["--horizon", str(a.horizon)]
    compare = [str(SYNTH), "compare", *a.specs, "--case", a.case, "--quiet", *hz]
    print(load_line() + " (before)")
    warm = [*compare, "--host-only"] if a.host_only else compare
    if not (a.no_warm or a.cold):
        run_timed([*warm, "--out", str(out / "warm")])          # builds what the cache lacks; not counted

    def timed(argv: list[str], row: str) -> tuple[float, float]:
        if a.cold:      # a fresh, empty, private cache for this row alone
            os.environ["SYNTH_CACHE"] = str(out / "cache" / row)
        return run_timed(argv)[:2]

    sims = []
    for spec in a.specs:
        wall, cpu = timed([str(SYNTH), "simulate", "--plant", spec, "--case", a.case, "--no-figures",
                           "--quiet", *hz, "--out", str(out / Path(spec).stem)], Path(spec).stem)
        sims.append((Path(spec).name, wall, cpu))
    host = timed([*compare, "--host-only", "--out", str(out / "host")], "host")
    full = None if a.host_only else timed([*compare, "--out", str(out / "full")], "full")
    print(load_line() + " (after)")
    shutil.rmtree(out / "cache", ignore_errors=True)        # --cold: the rows' caches (megabytes each)
    anchor = sum(c for _, _, c in sims)
    print(f"\n| run ({len(a.specs)} specs, --case {a.case}, cache {'cold' if a.cold else 'warm'}) "
          "| wall s | CPU s | CPU / anchor |")
    print("|---|---|---|---|")
    for name, wall, cpu in sims:
        print(f"| simulate {name} | {wall:.2f} | {cpu:.2f} | |")
    print(f"| sum of the simulate runs (anchor) | {sum(w for _, w, _ in sims):.2f} | {anchor:.2f} | 1.00x |")
    for label, row in (("compare --host-only", host), ("compare", full)):
        if row is None:
            continue
        wall, cpu = row
        print(f"| {label} | {wall:.2f} | {cpu:.2f} | {cpu / anchor:.2f}x |")


if __name__ == "__main__":
    main()
