"""Benchmark of ``synth pil`` (issue 10): prints a Markdown table.

For the paper's agents (specs/paper.yaml, case1, float, Ts = 2e-5 s, a short horizon) and for
specs/bench_chain.yaml at n = 2..5 (float), per agent:

* instructions per ``step()`` on QEMU's mps2-an386 (Cortex-M4F) with ``-icount shift=0``:
  min / median / max over the samples. QEMU counts instructions (one per virtual ns), not
  cycles; SysTick on the 25 MHz system clock resolves 40 of them, so each figure is
  +-40 instructions;
* the host's ns per call of the same float ``step()`` (gcc -O2, a C loop timed with
  clock_gettime, median of repeats), beside it;
* for the paper: the PIL run's wall time per simulated second (QEMU, the pipe and the
  host's plants together).

bench_chain has no ``simulation:`` section, so its steps are fed states inside the funnels
(yhat = the leader's derivatives plus noise, x = yhat + noise, theta_hat = 0, chi = 0.1)
instead of a closed loop.

Run:  .venv/bin/python benchmarks/pil.py [--horizon T] [--samples K] [--max-order N]
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from synth.emit.cache import cached_folder
from synth.law.backstepping import derive
from synth.pil import pil
from synth.pil.build import build_image
from synth.pil.run import INSTRUCTIONS_PER_TICK, PilTarget
from synth.spec.model import as_design

DRIVER = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <time.h>
#include "{name}.h"
static double now(void) {{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e9 + ts.tv_nsec;
}}
int main(void) {{
    static const {name}_real x[{N}][{n}] = {x};
    static const {name}_real yh[{N}][{n}] = {yh};
    static const {name}_real ynb[{N}][{nbmax}] = {ynb};
    volatile {name}_real sink = 0;
    const int M = {M};
{body}
    return 0;
}}
"""
AGENT = r"""
    {{
        double best = 1e30;
        for (int rep = 0; rep < 7; rep++) {{
            double t0 = now();
            for (int k = 0; k < M; k++) {{
                {name}_state s; {name}_control_out o;
                for (int j = 0; j < {n}; j++) s.yhat[j] = yh[{i}][j];
                for (int j = 0; j < {dmax}; j++) s.theta_hat[j] = 0;
                s.chi = ({name}_real)0.1;
                (void){c}_step(({name}_real)(k * 1e-6), ({name}_real)2e-5, x[{i}], {nb}, &s, &o);
                sink += o.u;
            }}
            double dt = (now() - t0) / M;
            if (dt < best) best = dt;
        }}
        printf("%d %.1f\n", {i}, best);
    }}
"""


def _c(v: float) -> str:
    return f"{float(np.float32(v)).hex()}f"


def host_ns(law, x: np.ndarray, yh: np.ndarray, M: int = 20000) -> list[float]:
    """ns per float step() call on the host, per agent (inputs inside the funnels)."""
    name, n, N = law.design.name, law.n, len(law.agents)
    dmax = max(a.d for a in law.agents)
    nbmax = max([len(a.neighbors) * n for a in law.agents] + [1])
    ynb = np.zeros((N, nbmax))
    for i, a in enumerate(law.agents):
        for q, j in enumerate(a.neighbors):
            ynb[i, q * n:(q + 1) * n] = yh[j]

    def arr(a):
        return "{" + ", ".join("{" + ", ".join(_c(v) for v in row) + "}" for row in a) + "}"

    body = "".join(AGENT.format(name=name, n=n, i=i, dmax=dmax, c=f"{name}_{a.name}",
                                nb=f"ynb[{i}]" if a.neighbors else "NULL") for i, a in enumerate(law.agents))
    src = DRIVER.format(name=name, N=N, n=n, nbmax=nbmax, x=arr(x), yh=arr(yh), ynb=arr(ynb), M=M, body=body)
    pkg = cached_folder(law, "float")
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        (d / "drv.c").write_text(src)
        files = [str(p) for p in pkg.glob("*.c") if not p.name.endswith("_sim.c")]
        subprocess.run(["cc", "-std=c99", "-O2", f"-I{pkg}", str(d / "drv.c"), *files, "-o", str(d / "drv"), "-lm"],
                       check=True)
        out = subprocess.run([str(d / "drv")], check=True, capture_output=True, text=True).stdout
    return [float(line.split()[1]) for line in out.splitlines()]


def chain_row(n: int, samples: int) -> list[tuple]:
    design = as_design(ROOT / "specs" / "bench_chain.yaml", n)
    law = derive(design)
    N = len(law.agents)
    dmax = max(a.d for a in law.agents)
    rng = np.random.default_rng(0)
    ticks, status = [], []
    with tempfile.TemporaryDirectory() as tmp:
        image = build_image(law, "float", Path(tmp))
        with PilTarget(image) as target:
            for k in range(samples):
                t = k * 1e-3
                # the leader sin(t) and its derivatives, plus a little noise: inside the funnels
                yh = np.array([[np.sin(t + q * np.pi / 2) for q in range(n)]] * N) + rng.uniform(-0.01, 0.01, (N, n))
                x = yh + rng.uniform(-0.01, 0.01, (N, n))
                r = target.step(t, 2e-5, x, yh, np.zeros((N, dmax)), np.full(N, 0.1))
                ticks.append(r.ticks)
                status.append(r.status)
    T = np.array(ticks) * INSTRUCTIONS_PER_TICK
    S = np.array(status)
    yh = np.array([[np.sin(q * np.pi / 2) for q in range(n)]] * N)
    ns = host_ns(law, yh + 0.005, yh)
    rows = []
    for i, a in enumerate(law.agents):
        ok = S[:, i] == 0
        # A non-OK step returns early: its count is not the cost of a step; show how many.
        Ti = T[ok, i] if ok.any() else T[:, i]
        note = "" if ok.all() else f" ({int((~ok).sum())}/{len(ok)} not ok: status {sorted(set(S[~ok, i].tolist()))})"
        rows.append((f"bench_chain n={n}", a.name + note, int(Ti.min()), int(np.median(Ti)), int(Ti.max()), ns[i], ""))
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--horizon", type=float, default=0.05, help="simulated seconds of the paper's PIL run")
    ap.add_argument("--samples", type=int, default=200, help="samples per bench_chain order")
    ap.add_argument("--max-order", type=int, default=5, help="bench_chain orders 2 to this one")
    args = ap.parse_args()
    if shutil.which("qemu-system-arm") is None or shutil.which("arm-none-eabi-gcc") is None:
        print("needs qemu-system-arm and arm-none-eabi-gcc (Debian: qemu-system-arm gcc-arm-none-eabi)")
        return 1
    rows = []
    design = as_design(ROOT / "specs" / "paper.yaml", None)
    law = derive(design)
    r = pil(design, 2e-5, case="case1", horizon=args.horizon, law=law)
    b = r.block["pil"]
    c = b["cases"]["case1"]
    per_s = b["wall_s"]["pil"] / c["simulated_s"]
    N = len(law.agents)
    ns = host_ns(law, np.full((N, law.n), 0.105), np.full((N, law.n), 0.1))
    for i, a in enumerate(law.agents):
        cost = c["instructions_per_step"][a.name]
        rows.append(("paper case1", a.name, int(cost["min"]), int(cost["median"]), int(cost["max"]), ns[i],
                     f"{per_s:.1f}" if i == 0 else ""))
    for n in range(2, args.max_order + 1):
        rows.extend(chain_row(n, args.samples))
    print(f"PIL: qemu-system-arm -M mps2-an386 -icount shift=0, float, Ts = 2e-5 s; paper over "
          f"{c['simulated_s']:g} s ({c['agreement']['samples_compared']} samples), max rel |du| vs host "
          f"{c['agreement']['max_rel_u']:.2g}")
    print()
    print("| spec | agent | instr/step min | median | max | host ns/call | PIL wall s per simulated s |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for spec, ag, lo, med, hi, hns, wall in rows:
        print(f"| {spec} | {ag} | {lo} | {med} | {hi} | {hns:.0f} | {wall} |")
    print()
    print(f"instructions, not cycles: QEMU retires one instruction per virtual ns; SysTick (25 MHz) "
          f"resolves {INSTRUCTIONS_PER_TICK}. Host median of 7 repeats of 20000 calls, gcc -O2.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
