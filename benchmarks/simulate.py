"""Closed-loop simulation benchmark: speed against a naive baseline, and scale in N.

    .venv/bin/python benchmarks/simulate.py [--budget SECONDS] [--sizes 10,100,1000] [--quick]
                                            [--horizon T] [--smoke]

* Speed: Case 1 and Case 2 of specs/paper.yaml over 20 s with synth's integrator (Radau
  with the CasADi sparse Jacobian), through the generated C (when it is available) and
  through the CasADi closed loop, beside the naive baseline that users would otherwise
  write: scipy's solve_ivp (LSODA) on a pure-Python right-hand side that calls the CasADi
  law agent by agent, without a Jacobian. The baseline is stopped after --budget seconds.
* Integrators: the same closed loop (CasADi law, all SX) under CasADi's own CVODES and IDAS
  (``casadi.integrator``: BDF in C with the exact Jacobian, states on the output grid only)
  beside synth's Radau, at the same tolerances: integration seconds and the final state's
  largest difference from Radau's.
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

import casadi as ca  # noqa: E402

import synth  # noqa: E402
from synth.simulate import simulate  # noqa: E402
from synth.simulate.adapters.casadi_law import CasadiBackend  # noqa: E402
from synth.simulate.closed_loop import build_closed_loop  # noqa: E402
from synth.simulate.rhs import BackendRhs  # noqa: E402


class _OverBudget(Exception):
    pass


def baseline(law, case: str, budget: float, horizon: float) -> tuple[float, int, bool]:
    """solve_ivp(LSODA) on a pure-Python rhs from the CasADi law, no Jacobian."""
    cl = build_closed_loop(law, case)
    rhs = BackendRhs(cl, law, CasadiBackend(law))
    count = [0]
    t0 = time.perf_counter()

    def fun(t, s):
        count[0] += 1
        if count[0] % 256 == 0 and time.perf_counter() - t0 > budget:
            raise _OverBudget
        return rhs(t, s)

    try:
        sol = solve_ivp(fun, (0, horizon), cl.x0, method="LSODA",
                        rtol=1e-6, atol=1e-8)
        done = sol.status == 0
    except _OverBudget:
        done = False
    return time.perf_counter() - t0, count[0], done


def casadi_integrators(law, case: str, horizon: float) -> list[tuple[str, float, float, int]]:
    """(plugin, integration seconds, max |final state - Radau's|, steps) for CVODES and IDAS on
    the all-CasADi closed loop, output every horizon/2000 s, beside synth's Radau on the same."""
    cl = build_closed_loop(law, case)
    r = simulate(law.design, case=case, backend="casadi", quiet=True, law=law, horizon=horizon)
    radau = r.cases[0]
    x_end = np.concatenate([radau.trajectory["x"][-1].ravel()])
    t = ca.SX.sym("t")
    s = ca.SX.sym("s", cl.layout.size)
    grid = np.linspace(0.0, horizon, 2001)
    rows = [("Radau (synth)", radau.stats.wall_time, 0.0, radau.stats.steps)]
    for plugin in ("cvodes", "idas"):
        F = ca.integrator("F", plugin, {"t": t, "x": s, "ode": cl.rhs(t, s)}, 0.0, grid[1:],
                          {"abstol": 1e-8, "reltol": 1e-6, "max_num_steps": 50_000})
        t0 = time.perf_counter()
        X = np.asarray(F(x0=cl.x0)["xf"])
        wall = time.perf_counter() - t0
        xe = np.concatenate([X[cl.layout.x(i), -1] for i in range(cl.layout.N)])
        rows.append((plugin.upper(), wall, float(np.max(np.abs(xe - x_end))), int(F.stats().get("nsteps", 0))))
    return rows


def network_spec(N: int, seed: int = 1, horizon: float = 20.0) -> tuple[str, int]:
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
    lines += ["  leader: {a0: 1}", "simulation:", f"  horizon: {horizon:g}", "  agents:"]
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
    ap.add_argument("--horizon", type=float, default=20.0, help="simulated seconds (default 20)")
    ap.add_argument("--smoke", action="store_true",
                    help="tiny sizes, to check that the benchmark runs: budget 1 s, size 3, horizon 0.2 s")
    ap.add_argument("--sampled", metavar="FILE", help="run only the sampled-data sweep; write it to FILE")
    args = ap.parse_args()
    if args.sampled:
        sampled_sweep(Path(args.sampled))
        return
    if args.quick:
        args.budget, args.sizes = 10.0, "10,100"
    if args.smoke:
        args.budget, args.sizes, args.horizon = 1.0, "3", 0.2
    T = args.horizon
    design = synth.load_spec(ROOT / "specs" / "paper.yaml").at_order()
    law = synth.derive(design)
    try:
        from synth.simulate.adapters.c_runtime import CBackend  # noqa: F401
        backends = ["c", "casadi"]
    except ImportError:
        backends = ["casadi"]

    print(f"Speed: specs/paper.yaml over {T:g} s (wall seconds; synth = build + integrate + signals)")
    print(f"{'case':6} {'backend':8} {'synth [s]':>10} {'integrate [s]':>14} {'nfev':>7} {'njev':>5} "
          f"{'steps':>6} {'baseline [s]':>13} {'baseline nfev':>14} {'speed-up':>9}")
    for case in ("case1", "case2"):
        base_t, base_n, done = baseline(law, case, args.budget, T)
        base_s = f"{base_t:.2f}" if done else f"> {args.budget:.0f}"
        for be in backends:
            t0 = time.perf_counter()
            r = simulate(design, case=case, backend=be, quiet=True, law=law, horizon=T)
            wall = time.perf_counter() - t0
            st = r.cases[0].stats
            ok = "" if r.ok else "  (bound broken!)"
            print(f"{case:6} {be:8} {wall:10.2f} {st.wall_time:14.2f} {st.nfev:7d} {st.njev:5d} "
                  f"{st.steps:6d} {base_s:>13} {base_n:14d} {('>' if not done else '') + f'{base_t / wall:.0f}x':>9}{ok}")  # noqa: E501

    print()
    print(f"Integrators: specs/paper.yaml over {T:g} s, CasADi closed loop, rtol 1e-6, atol 1e-8 "
          "(seconds of integration alone)")
    print(f"{'case':6} {'integrator':14} {'integrate [s]':>14} {'steps':>6} {'max |x(T) - Radau|':>19}")
    for case in ("case1", "case2"):
        for name, wall, diff, steps in casadi_integrators(law, case, T):
            print(f"{case:6} {name:14} {wall:14.3f} {steps:6d} {diff:19.2e}")

    print()
    print(f"Scale: n = 2, random digraph with a spanning tree rooted at the leader, {T:g} s, CasADi closed loop, BDF + sparse Jacobian")  # noqa: E501
    print(f"{'N':>6} {'edges':>6} {'states':>7} {'jac nnz':>8} {'derive+build [s]':>17} {'integrate [s]':>14} "
          f"{'steps':>6} {'nfev':>6} {'ms/step':>8} {'ok':>4}")
    for N in (int(v) for v in args.sizes.split(",")):
        text, n_edges = network_spec(N, horizon=T)
        t0 = time.perf_counter()
        d = synth.loads_spec(text, f"net{N}.yaml").at_order()
        lw = synth.derive(d)
        cl = build_closed_loop(lw, "case1")
        t_build = time.perf_counter() - t0
        r = simulate(d, backend="casadi", quiet=True, law=lw, dt_out=T / 400, method="BDF")
        st = r.cases[0].stats
        print(f"{N:6d} {n_edges:6d} {cl.layout.size:7d} {cl.jac.sparsity_out(0).nnz():8d} {t_build:17.2f} "
              f"{st.wall_time:14.2f} {st.steps:6d} {st.nfev:6d} {1e3 * st.wall_time / max(st.steps, 1):8.2f} "
              f"{'yes' if r.ok else 'NO':>4}")


if __name__ == "__main__":
    main()
