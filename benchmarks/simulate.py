"""Closed-loop simulation benchmark: speed against a naive baseline, and scale in N.

    .venv/bin/python benchmarks/simulate.py [--budget SECONDS] [--sizes 10,100,1000] [--quick]

* Speed: Case 1 and Case 2 of specs/paper.yaml over 20 s with synth's integrator (Radau
  with the CasADi sparse Jacobian), through the generated C (when it is available) and
  through the CasADi closed loop, beside the naive baseline that users would otherwise
  write: scipy's solve_ivp (LSODA) on a pure-Python right-hand side that calls the CasADi
  law agent by agent, without a Jacobian. The baseline is stopped after --budget seconds.
* Scale: n = 2 agents on a random digraph with a spanning tree rooted at the leader plus
  about N extra edges, N = 10, 100, 1000, over 20 s (CasADi closed loop; sparse Jacobian).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import synth  # noqa: E402
from synth.simulate.adapters.casadi_law import CasadiBackend  # noqa: E402
from synth.simulate.closed_loop import build_closed_loop  # noqa: E402
from synth.simulate.run import _BackendRhs, simulate  # noqa: E402


class _OverBudget(Exception):
    pass


def baseline(law, case: str, budget: float) -> tuple[float, int, bool]:
    """solve_ivp(LSODA) on a pure-Python rhs from the CasADi law, no Jacobian."""
    cl = build_closed_loop(law, case)
    rhs = _BackendRhs(cl, law, CasadiBackend(law))
    count = [0]
    t0 = time.perf_counter()

    def fun(t, s):
        count[0] += 1
        if count[0] % 256 == 0 and time.perf_counter() - t0 > budget:
            raise _OverBudget
        return rhs(t, s)

    try:
        sol = solve_ivp(fun, (0, law.design.simulation.horizon), cl.x0, method="LSODA",
                        rtol=1e-6, atol=1e-8)
        done = sol.status == 0
    except _OverBudget:
        done = False
    return time.perf_counter() - t0, count[0], done


def network_spec(N: int, seed: int = 1) -> tuple[str, int]:
    """YAML of N paper-like agents (n = 2) on a random digraph rooted at the leader."""
    rng = np.random.default_rng(seed)
    lines = [f"name: net{N}", "order: 2", "leader: sin(t)",
             "performance:", "  rho:   {p0: 2.0, pinf: 0.03}", "  beta2: {p0: 2.4, pinf: 0.03}",
             "  iota: 1", "  lambda: 2", "agents:"]
    for i in range(N):
        lines.append(f"  - {{name: a{i}, d: 1, phi: {{1: [sin(x1)], 2: [x2]}}, c: [1, 1], "
                     f"gamma: 0.5, filter_c: 4}}")
    edges = set()
    for i in range(1, N):                      # the spanning tree: every agent hears an earlier one
        edges.add((int(rng.integers(i)), i))
    while len(edges) < 2 * (N - 1):            # plus about N random extra edges
        a, b = (int(v) for v in rng.integers(N, size=2))
        if a != b:
            edges.add((a, b))
    lines += ["graph:", "  edges:"]
    lines += [f"    - {{from: a{a}, to: a{b}}}" for a, b in sorted(edges)]
    lines += ["  leader: {a0: 1}", "simulation:", "  horizon: 20", "  agents:"]
    for i in range(N):
        x1, x2 = rng.uniform(-0.5, 0.5, 2)
        y1, y2 = rng.uniform(-0.05, 0.05), 1 + rng.uniform(-0.05, 0.05)
        lines.append(f"    a{i}: {{theta: [0.7], x0: [{x1:.4f}, {x2:.4f}], yhat0: [{y1:.4f}, {y2:.4f}]}}")
    lines += ["  cases:", "    case1:"]
    for i in range(N):
        sign = "" if i % 2 else "-"
        lines.append(f"      a{i}: {sign}(1 + 0.2*cos(x2**2))")
    return "\n".join(lines) + "\n", len(edges)


SWEEP = (2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3)


def sampled_sweep(path: Path) -> None:
    """Largest sample period Ts of SWEEP at which every bound of specs/paper.yaml holds."""
    design = synth.load_spec(ROOT / "specs" / "paper.yaml").at_order()
    law = synth.derive(design)
    rows = ["| Ts [s] | case1 | case2 |", "|---:|:---|:---|"]
    best = {}
    for Ts in SWEEP:
        cells = []
        for case in ("case1", "case2"):
            r = simulate(design, case=case, backend="c", quiet=True, sample_period=Ts, law=law)
            c = r.cases[0]
            worst = max(max(a.zbar_over_rho, a.delta_over_beta1, a.eps_over_beta2, a.e_over_beta)
                        for a in c.summary)
            if c.ok:
                cells.append(f"holds (max ratio {worst:.3f}, peak u {max(a.peak_u for a in c.summary):.3g})")
                best[case] = max(best.get(case, 0), Ts)
            else:
                why = c.failure.message.splitlines()[0].split(" (sample period")[0] if c.failure else f"max ratio {worst:.3g}"  # noqa: E501
                cells.append(f"broken: {why.replace('|', '')}")
            print(f"Ts = {Ts:g} {case}: {cells[-1]}  [{c.stats.wall_time:.1f} s]", flush=True)
        rows.append(f"| {Ts:g} | {cells[0]} | {cells[1]} |")
    text = ["# Sampled-data sweep (synth simulate --sample-period Ts), specs/paper.yaml, 20 s",
            "", "Controllers: the generated C `<agent>_step(dt)` (RK4, x and neighbours held) at",
            "period Ts with u held; plants integrated continuously (RK4 substeps <= 1e-4 s).", "",
            *rows, "",
            "The loop's fastest closed-loop eigenvalue grows to about 9e3 1/s as beta_2 shrinks",
            "(PPC gains scale like 1/beta, times N(chi) ~ e^5), so a held u needs Ts |lambda| < ~1.", "",
            "Largest Ts of the sweep at which every prescribed bound holds: "
            + ", ".join(f"{c}: {best[c]:g} s" if c in best else f"{c}: none" for c in ("case1", "case2")),
            ""]
    path.write_text("\n".join(text))
    print("\n".join(text))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=60.0, help="seconds for the baseline per case")
    ap.add_argument("--sizes", default="10,100,1000")
    ap.add_argument("--quick", action="store_true", help="budget 10 s, sizes 10,100")
    ap.add_argument("--sampled", metavar="FILE", help="run only the sampled-data sweep; write it to FILE")
    args = ap.parse_args()
    if args.sampled:
        sampled_sweep(Path(args.sampled))
        return
    if args.quick:
        args.budget, args.sizes = 10.0, "10,100"
    design = synth.load_spec(ROOT / "specs" / "paper.yaml").at_order()
    law = synth.derive(design)
    try:
        from synth.simulate.adapters.c_runtime import CBackend  # noqa: F401
        backends = ["c", "casadi"]
    except ImportError:
        backends = ["casadi"]

    print("Speed: specs/paper.yaml over 20 s (wall seconds; synth = derive + build + integrate + signals)")
    print(f"{'case':6} {'backend':8} {'synth [s]':>10} {'integrate [s]':>14} {'nfev':>7} {'njev':>5} "
          f"{'steps':>6} {'baseline [s]':>13} {'baseline nfev':>14} {'speed-up':>9}")
    for case in ("case1", "case2"):
        base_t, base_n, done = baseline(law, case, args.budget)
        base_s = f"{base_t:.2f}" if done else f"> {args.budget:.0f}"
        for be in backends:
            t0 = time.perf_counter()
            r = simulate(design, case=case, backend=be, quiet=True)
            wall = time.perf_counter() - t0
            st = r.cases[0].stats
            ok = "" if r.ok else "  (bound broken!)"
            print(f"{case:6} {be:8} {wall:10.2f} {st.wall_time:14.2f} {st.nfev:7d} {st.njev:5d} "
                  f"{st.steps:6d} {base_s:>13} {base_n:14d} {('>' if not done else '') + f'{base_t / wall:.0f}x':>9}{ok}")  # noqa: E501

    print()
    print("Scale: n = 2, random digraph with a spanning tree rooted at the leader, 20 s, CasADi closed loop, BDF + sparse Jacobian")  # noqa: E501
    print(f"{'N':>6} {'edges':>6} {'states':>7} {'jac nnz':>8} {'derive+build [s]':>17} {'integrate [s]':>14} "
          f"{'steps':>6} {'nfev':>6} {'ms/step':>8} {'ok':>4}")
    for N in (int(v) for v in args.sizes.split(",")):
        text, n_edges = network_spec(N)
        t0 = time.perf_counter()
        d = synth.loads_spec(text, f"net{N}.yaml").at_order()
        lw = synth.derive(d)
        cl = build_closed_loop(lw, "case1")
        t_build = time.perf_counter() - t0
        r = simulate(d, backend="casadi", quiet=True, law=lw, dt_out=0.05, method="BDF")
        st = r.cases[0].stats
        print(f"{N:6d} {n_edges:6d} {cl.layout.size:7d} {cl.jac.sparsity_out(0).nnz():8d} {t_build:17.2f} "
              f"{st.wall_time:14.2f} {st.steps:6d} {st.nfev:6d} {1e3 * st.wall_time / max(st.steps, 1):8.2f} "
              f"{'yes' if r.ok else 'NO':>4}")


if __name__ == "__main__":
    main()
