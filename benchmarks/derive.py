"""Derivation cost of the backstepping law against the order n.

Prints a Markdown table for specs/bench_chain.yaml at n = 2..10: derivation seconds,
the operation count of ubar and its growth per order, for synth's CasADi derivation
(one reverse-mode gradient per step on a shared graph). Beside it, for n = 2..4, the
baseline users would otherwise write: SymPy with one diff call per variable, then cse.

Then a row per tracking-law family (synth.families) against n = 1..8 on the same plant, with the
nominal gain 1 + 0.1 cos(x1) for the known-gain families: the operations of u, and those of one whole
control call (u, theta_hat_dot and, for a law with its own states such as command-filtered, their
derivative w_dot: what the C computes per call). Both count the instructions of the outputs that are
not input reads or output writes (a law reading few of its inputs, as command-filtered's u, is not
undercounted).

    python benchmarks/derive.py [--max-order 10] [--naive-max 4] [--family-max 8]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import sympy as sp

import synth
from synth import families
from synth.law.backstepping import operation_count, operations
from synth.spec import expr as ex

SPEC = Path(__file__).resolve().parents[1] / "specs" / "bench_chain.yaml"


def naive_sympy(design: synth.Design) -> tuple[float, int]:
    """The textbook derivation: sp.diff per variable, expanded symbols, cse at the end."""
    t0 = time.perf_counter()
    a = design.agents[0]
    n, d = design.n, a.d
    x = sp.symbols(f"x1:{n + 1}")
    yh = sp.symbols(f"yh0:{n}")
    be = sp.symbols(f"b0:{n + 1}")
    th = sp.symbols(f"th1:{d + 1}")
    nu = sp.Symbol("nu")
    env = {f"x{k + 1}": x[k] for k in range(n)}
    phi = [sp.Matrix([ex.to_sympy(p, env) for p in row]) for row in a.phi]
    G = sp.Matrix(a.gamma)
    thv = sp.Matrix(th)
    zeta = (x[0] - yh[0]) / be[0]
    e = [sp.log((1 + zeta) / (1 - zeta))]
    mu = 2 / (be[0] * (1 - zeta ** 2))
    alpha = [-a.c[0] * e[0] / mu - (thv.T * phi[0])[0] + zeta * be[1]]
    tau = [mu * e[0] * phi[0]]
    dth = []
    for k in range(2, n + 1):
        al = alpha[-1]
        dx = [sp.diff(al, x[j]) for j in range(k - 1)]
        dy = [sp.diff(al, yh[j]) for j in range(k - 1)]
        db = [sp.diff(al, be[j]) for j in range(k)]
        dt = sp.Matrix([sp.diff(al, th[j]) for j in range(d)])
        ek = x[k - 1] - al - yh[k - 1]
        om = phi[k - 1] - sum((dx[j] * phi[j] for j in range(k - 1)), sp.zeros(d, 1))
        tk = tau[-1] + om * ek
        known = sum(dx[j] * x[j + 1] for j in range(k - 1)) + sum(dy[j] * yh[j + 1] for j in range(k - 1)) \
            + sum(db[j] * be[j + 1] for j in range(k))
        couple = mu * e[0] if k == 2 else e[-1]
        cross = sum(((dth[j - 2].T * G * om)[0] * e[j - 1] for j in range(2, k)), sp.Integer(0))
        alpha.append(-a.c[k - 1] * ek - couple - (thv.T * om)[0] + known + (dt.T * G * tk)[0] + cross)
        e.append(ek)
        tau.append(tk)
        dth.append(dt)
    ubar = -alpha[-1] - nu
    repl, red = sp.cse(ubar)
    ops = sum(sp.count_ops(r) for _, r in repl) + sp.count_ops(red[0])
    return time.perf_counter() - t0, int(ops)


def family_spec(family: str) -> synth.PlantSpec:
    """bench_chain under ``law: family``, with a nominal gain b = 1 + 0.1 cos(x1)."""
    text = SPEC.read_text().replace("\nagents:", f"\nlaw: {family}\nagents:", 1)
    text = text.replace("    filter_c: 4\n", "    filter_c: 4\n    gain: 1 + 0.1*cos(x1)\n", 1)
    return synth.loads_spec(text, SPEC.name)


def _table(title: str, rows: dict[str, list[int]], max_order: int) -> None:
    print(f"\n{title}\n")
    print("| law | " + " | ".join(f"n = {n}" for n in range(1, max_order + 1)) + " | growth |")
    print("|---|" + "---|" * (max_order + 1))
    for name, ops in rows.items():
        growth = (ops[-1] / ops[-2]) if len(ops) > 1 else float("nan")
        print(f"| {name} | " + " | ".join(str(v) for v in ops) + f" | {growth:.2f}x |", flush=True)


def family_rows(max_order: int) -> None:
    """Operations of u and of one control call per family against n = 1..max_order, with the
    growth per order at the end."""
    u_rows: dict[str, list[int]] = {}
    call_rows: dict[str, list[int]] = {}
    for name in families.names():
        spec = family_spec(name)
        u_rows[name], call_rows[name] = [], []
        for n in range(1, max_order + 1):
            f = synth.derive(spec, order=n).agents[0].control_raw
            call = ("u", "theta_hat_dot") + (("w_dot",) if "w_dot" in f.name_out() else ())
            u_rows[name].append(operations(f, ("u",)))
            call_rows[name].append(operations(f, call))
    _table(f"Operations of u per law family for {SPEC.name} (d = 2)", u_rows, max_order)
    _table("Operations of one control call (u, theta_hat_dot and w_dot where the law has its own states)",
           call_rows, max_order)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--max-order", type=int, default=10)
    ap.add_argument("--naive-max", type=int, default=4)
    ap.add_argument("--family-max", type=int, default=8, help="largest order of the per-family rows (0: none)")
    args = ap.parse_args()
    spec = synth.load_spec(SPEC)
    print(f"Derivation of the law for {SPEC.name} (d = 2), ubar operation counts\n")
    print("| n | synth s | synth ops(ubar) | growth | naive SymPy s | naive ops(ubar) after cse | growth |")
    print("|---|---|---|---|---|---|---|")
    prev = prev_naive = None
    for n in range(2, args.max_order + 1):
        t0 = time.perf_counter()
        law = synth.derive(spec, order=n)
        secs = time.perf_counter() - t0
        ops = operation_count(law.agents[0].control_raw, "ubar")
        growth = f"{ops / prev:.2f}x" if prev else "-"
        prev = ops
        naive = ["", "", ""]
        if n <= args.naive_max:
            ns, nops = naive_sympy(law.design)
            naive = [f"{ns:.2f}", str(nops), f"{nops / prev_naive:.2f}x" if prev_naive else "-"]
            prev_naive = nops
        print(f"| {n} | {secs:.3f} | {ops} | {growth} | " + " | ".join(naive) + " |", flush=True)
    if args.family_max:
        family_rows(args.family_max)


if __name__ == "__main__":
    main()
