"""Benchmark of the sampled-data loop: us per sample of the compiled loop beside its C bound.

Three figures per case, on one sample period over one horizon (default: the paper's case 2,
Ts = 4e-5 s over 2 s, 50000 samples):

* compiled loop: :func:`synth.simulate.sampled.integrate_sampled` (the simulator's loop: the
  generated step() of every agent, the plants' RK4 in CasADi-generated C, the full-rate summary,
  the stored record, blocks of samples called from Python), wall time / samples;
* C bound: benchmarks/bench_sampled_driver.c, a C program that calls the same step() of every
  agent and the same plant substep and nothing else, median of repeats;
* Python loop: the reference loop (``loop="python"``) over the first ``--python-samples``
  samples, for scale.

The ratio compiled / bound is the loop's overhead; the target is 3 or less.

Run:  .venv/bin/python benchmarks/sampled.py [--case case2] [--sample-period 4e-5] [--horizon 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
sys.path.insert(0, str(ROOT))

from synth.law.backstepping import derive  # noqa: E402
from synth.simulate import sampled  # noqa: E402
from synth.simulate.adapters.c_runtime import CBackend  # noqa: E402
from synth.simulate.closed_loop import build_closed_loop  # noqa: E402
from synth.simulate.options import substeps  # noqa: E402
from synth.simulate.sampled_c import CompiledLoop  # noqa: E402
from synth.spec.model import load_spec  # noqa: E402

CC = os.environ.get("CC", "cc")
TARGET = 3.0


def adapter(law, cl, be) -> str:
    """bench_sampled_adapter.h: the calls the driver makes, for this package and case."""
    L = cl.layout
    n, P = L.n, law.design.name
    M = P.upper()
    xi = L.index_arrays()["x"].ravel()
    nx = len(xi)
    out = [f'#include "{P}.h"', '#include "synth_plant.h"', "",
           f"#define BENCH_SIZE {L.size}", f"#define BENCH_NX {nx}", f"#define BENCH_NA {L.N}", "",
           "static const double bench_x0[BENCH_SIZE] = {" + ", ".join(f"{v:.17g}" for v in cl.x0) + "};", "",
           "static int bench_law(double t, double Ts, const double *snap, double *s, double *u)", "{",
           f"    {P}_state st;", f"    {P}_control_out out;", f"    {P}_real x[{n}];", "    int bad = 0, k;"]
    for i, (a, w) in enumerate(zip(law.agents, be.mod.AGENTS)):
        o = L.offset[i]
        out += ["    {", f"        {P}_real nb[{max(1, len(a.neighbors) * n)}];",
                f"        for (k = 0; k < {n}; ++k) {{ x[k] = snap[{o} + k]; st.yhat[k] = snap[{o + n} + k]; }}"]
        for jj, j in enumerate(a.neighbors):
            out.append(f"        for (k = 0; k < {n}; ++k) nb[{jj * n} + k] = snap[{L.offset[j] + n} + k];")
        nb = "nb" if a.neighbors else "NULL"
        out += [f"        for (k = 0; k < {M}_D_MAX; ++k) st.theta_hat[k] = k < {a.d} ? snap[{o + 2 * n} + k] : 0;",
                f"        st.chi = snap[{L.chi(i)}];",
                f"        bad |= {w.c_name}_step(t, Ts, x, {nb}, &st, &out) != {M}_OK;",
                f"        for (k = 0; k < {n}; ++k) s[{o + n} + k] = st.yhat[k];",
                f"        for (k = 0; k < {a.d}; ++k) s[{o + 2 * n} + k] = st.theta_hat[k];",
                f"        s[{L.chi(i)}] = st.chi;", f"        u[{i}] = out.u;", "    }"]
    out += ["    return bad;", "}", "",
            "static void bench_gather(const double *snap, const double *u, double t, double *z)", "{",
            "    int k;"]
    out += [f"    z[{k}] = snap[{int(j)}];" for k, j in enumerate(xi)]
    out += [f"    z[{nx}] = t;", f"    for (k = 0; k < {L.N}; ++k) z[{nx + 1} + k] = u[k];", "}", "",
            "static void bench_scatter(const double *z, double *s)", "{"]
    out += [f"    s[{int(j)}] = z[{k}];" for k, j in enumerate(xi)]
    out += ["}", "",
            "static void bench_plant(double *z, double h)", "{",
            "    static casadi_int iw[64];", "    static casadi_real w[4096];",
            f"    double z2[{nx + 1 + L.N}];", "    const casadi_real *arg[8] = {0};", "    casadi_real *res[8] = {0};",
            "    int k;", "    arg[0] = z;", "    arg[1] = &h;", "    res[0] = z2;",
            "    synth_loop_plant(arg, res, iw, w, 0);",
            f"    for (k = 0; k < {nx + 1 + L.N}; ++k) z[k] = z2[k];", "}", ""]
    return "\n".join(out)


def c_bound(law, cl, be, loop: CompiledLoop, K: int, Ts: float, m: int, repeats: int) -> float:
    with tempfile.TemporaryDirectory(prefix="synth-bench-sampled-") as tmp:
        d = Path(tmp)
        (d / "bench_sampled_adapter.h").write_text(adapter(law, cl, be), encoding="utf-8")
        objs = sorted(str(p) for p in (be.folder / "build" / "pic").glob("*.o"))
        exe = d / "driver"
        cmd = [CC, "-std=c99", "-O2", "-I", str(d), "-I", str(be.folder), "-I", str(loop.build.folder),
               "-o", str(exe), str(BENCH / "bench_sampled_driver.c"), str(loop.build.folder / "synth_plant.c"),
               *objs, "-lm"]
        subprocess.run(cmd, check=True, capture_output=True, text=True)
        line = subprocess.run([str(exe), str(K), repr(Ts), str(m), str(repeats)], check=True,
                              capture_output=True, text=True).stdout.split()
        if int(line[3]) != K:
            raise SystemExit(f"the C bound's run stopped after {line[3]} of {K} samples (a step failed)")
        return float(line[1])


def loop_us(design, law, cl, be, names, T: float, Ts: float, loop: str, repeats: int) -> float:
    grid = np.linspace(0.0, T, 2001)
    times = []
    for _ in range(repeats):
        run = sampled.integrate_sampled(design, law, cl, be, names, T, Ts, grid, quiet=True, loop=loop)
        if run.failure is not None:
            raise SystemExit(f"the {loop} loop failed: {run.failure.message}")
        times.append(run.stats.wall_time / run.stats.steps * 1e6)
    return statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--spec", type=Path, default=ROOT / "specs" / "paper.yaml")
    ap.add_argument("--case", default="case2")
    ap.add_argument("--sample-period", type=float, default=4e-5)
    ap.add_argument("--horizon", type=float, default=2.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--python-samples", type=int, default=2000,
                    help="samples of the Python reference loop (0: skip it)")
    a = ap.parse_args()
    design = load_spec(a.spec).at_order()
    law = derive(design)
    names = tuple(ag.name for ag in design.agents)
    be = CBackend(law)
    cl = build_closed_loop(law, a.case)
    Ts, T = a.sample_period, a.horizon
    K, m = int(round(T / Ts)), substeps(Ts)
    t0 = time.perf_counter()
    loop = CompiledLoop(law, cl, be, a.case)
    build_s = time.perf_counter() - t0
    compiled = loop_us(design, law, cl, be, names, T, Ts, "compiled", a.repeats)
    bound = c_bound(law, cl, be, loop, K, Ts, m, max(3, a.repeats))
    py = (loop_us(design, law, cl, be, names, min(T, a.python_samples * Ts), Ts, "python", 1)
          if a.python_samples > 0 else float("nan"))
    print(f"sampled-data loop: {a.spec.name} {a.case}, Ts = {Ts:g} s, {K} samples over {T:g} s, "
          f"{m} plant substep(s) per sample; medians of {a.repeats} runs (C bound: {max(3, a.repeats)})")
    print()
    print("| case | samples | compiled loop us/sample | C bound us/sample | ratio | Python loop us/sample |")
    print("|---|---:|---:|---:|---:|---:|")
    print(f"| {a.case} | {K} | {compiled:.2f} | {bound:.2f} | {compiled / bound:.2f} | {py:.1f} |")
    print()
    print(f"target: ratio <= {TARGET:g}; compiled loop built (or found in the cache) in {build_s:.2f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
