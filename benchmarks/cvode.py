"""The compiled continuous-time loop (``--integrator cvode``) against its anchors, measured in one run.

    .venv/bin/python benchmarks/cvode.py [--horizon T] [--agreement SPEC ...] [--smoke]

* Per step: the CVODE loop's integration time per accepted step (the generated law, CasADi's
  Jacobian and plants, all in C) against the evaluation floor measured on the same states by
  the same library: one bare-C right-hand side, one Jacobian and one dense LU factorisation.
* Command: the CPU of ``synth simulate --plant specs/paper.yaml --case all --quiet --no-figures``
  with ``--integrator cvode`` against ``--integrator radau`` (fresh processes, the package and
  the loop already in the cache: a first run also compiles them).
* Agreement (``--agreement``): every case of each spec under both integrators, each at its default
  tolerances, at the spec's own horizon (``--horizon`` shortens it): held/broken, the failure's
  kind, agent, signal and time, the largest relative difference of peak |u| and of the worst
  ratios over the agents, and each integrator's distance from a converged run (Radau at rtol 1e-9,
  atol 1e-11; ``--no-reference`` leaves it out).
"""

from __future__ import annotations

import argparse
import ctypes
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.law.backstepping import derive  # noqa: E402
from synth.simulate import simulate  # noqa: E402
from synth.simulate.closed_loop import build_closed_loop  # noqa: E402
from synth.simulate.cvode_integrator import compiled_loop, integrate_cvode  # noqa: E402
from synth.simulate.options import DEFAULT_TOLERANCES  # noqa: E402
from synth.simulate.run import make_backend  # noqa: E402
from synth.spec.model import as_design  # noqa: E402

LAUNCH = [sys.executable, "-c", "import sys, synth_launcher; sys.exit(synth_launcher.main())"]
RATIOS = ("zbar_over_rho", "delta_over_beta1", "eps_over_beta2", "e_over_beta")
_PD = ctypes.POINTER(ctypes.c_double)


def per_step(spec: str, case: str, horizon: float) -> tuple[int, float, float]:
    """(steps, seconds per accepted step, floor seconds per evaluation of rhs + jac + LU)."""
    design = as_design(spec, None)
    law = derive(design)
    be = make_backend("c", law)
    cl = build_closed_loop(law, case)
    loop = compiled_loop(cl, law, be, case)
    assert loop is not None
    grid = np.linspace(0.0, horizon, 2001)
    rtol, atol = DEFAULT_TOLERANCES["CVODE"]         # what the default integrator runs at
    run = integrate_cvode(loop, [a.name for a in design.agents], horizon, grid, rtol=rtol, atol=atol)
    best = float("inf")
    for _ in range(3):          # the C loop alone (the run's law signals at its rows are apart)
        t0 = time.process_time()
        loop.run(horizon, grid, rtol, atol, 50_000)
        best = min(best, (time.process_time() - t0) / max(run.stats.steps, 1))
    # the floor on the run's own states
    t, y = np.ascontiguousarray(run.t), np.ascontiguousarray(run.y)
    fn = ctypes.CDLL(str(loop.library)).synth_cv_floor
    fn.restype = ctypes.c_int32
    fn.argtypes = [ctypes.c_int64, _PD, _PD, _PD]
    floor = float("inf")
    for _ in range(3):
        t0 = time.process_time()
        fn(len(t), loop.params.ctypes.data_as(_PD), t.ctypes.data_as(_PD), y.ctypes.data_as(_PD))
        floor = min(floor, (time.process_time() - t0) / len(t))
    return run.stats.steps, best, floor


def command_cpu(integrator: str, horizon: float | None) -> float:
    """CPU seconds (user + system) of one `synth simulate` process on the paper's two cases."""
    with tempfile.TemporaryDirectory(prefix="synth-cvode-") as tmp:
        cmd = [*LAUNCH, "simulate", "--plant", str(ROOT / "specs" / "paper.yaml"),
               "--case", "all", "--quiet", "--no-figures", "--out", tmp]
        cmd += ["--integrator", integrator] if integrator else []
        if horizon is not None:
            cmd += ["--horizon", str(horizon)]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        subprocess.run(cmd, check=True, capture_output=True, cwd=ROOT)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def command_table(horizon: float | None) -> None:
    """The command's CPU by default and under each integrator, the least of 3 runs each after a
    warm-up, and the ratio to Radau (the former default)."""
    command_cpu("", horizon)      # warm the caches (package, loop, templates) outside the measurement
    cpu = {name: min(command_cpu(name, horizon) for _ in range(3)) for name in ("", "cvode", "radau")}
    print("| command (specs/paper.yaml --case all --quiet --no-figures) | CPU s | ratio to radau |")
    print("|---|---|---|")
    for name, label in (("", "(default)"), ("cvode", "--integrator cvode"), ("radau", "--integrator radau")):
        print(f"| {label} | {cpu[name]:.2f} | {cpu[name] / cpu['radau']:.2f} |")


def _rel(a: float, b: float) -> float:
    return 0.0 if a == b else abs(a - b) / max(abs(b), 1e-300)


# The converged reference of the agreement table: Radau at tolerances a thousand times tighter.
REFERENCE = {"method": "Radau", "rtol": 1e-9, "atol": 1e-11}


def _verdict(f) -> str:
    return "held" if f is None else f"{f.kind}: {f.agent}, {f.signal}, t = {f.time:.6g}"


def _diffs(a, b) -> tuple[float, float]:
    """The largest relative difference over the agents of peak |u|, and of the worst ratios."""
    du = max(_rel(x.peak_u, y.peak_u) for x, y in zip(a.summary, b.summary))
    dr = max(_rel(getattr(x, k), getattr(y, k)) for x, y in zip(a.summary, b.summary) for k in RATIOS)
    return du, dr


def agreement(spec: str, horizon: float | None, reference: bool = True) -> list[str]:
    """One row per case: Radau and CVODE at their default tolerances (the default integrator's
    and the former default's), their verdicts, and (with ``reference``) each one's distance
    from a converged run (:data:`REFERENCE`)."""
    opts = {} if horizon is None else {"horizon": horizon}
    rows = []
    r = simulate(spec, case="all", method="Radau", quiet=True, **opts)
    c = simulate(spec, case="all", method="CVODE", quiet=True, **opts)
    ref = simulate(spec, case="all", quiet=True, **REFERENCE, **opts) if reference else None
    for i, (a, b) in enumerate(zip(c.cases, r.cases)):
        fa, fb = a.failure, b.failure
        same = (fa is None) == (fb is None) and (fa is None or (fa.kind, fa.agent, fa.signal) ==
                                                 (fb.kind, fb.agent, fb.signal))
        dt = 0.0 if fa is None or fb is None else _rel(fa.time, fb.time)
        du, dr = _diffs(a, b)
        if ref is not None:
            (ru, rr), (cu, cr) = _diffs(b, ref.cases[i]), _diffs(a, ref.cases[i])
            to_ref = f"{ru:.1e} / {cu:.1e} | {rr:.1e} / {cr:.1e}"
        else:
            to_ref = "- | -"
        rows.append(f"| {Path(spec).name} {a.case} | {_verdict(fb)} | {_verdict(fa)} | {'yes' if same else 'NO'} "
                    f"| {dt:.1e} | {du:.1e} | {dr:.1e} | {to_ref} | {b.stats.steps} / {a.stats.steps} "
                    f"| {b.stats.wall_time:.2f} / {a.stats.wall_time:.3f} |")
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--horizon", type=float, default=None, help="simulated seconds (default: the specs' own)")
    ap.add_argument("--agreement", nargs="*", default=None, metavar="SPEC",
                    help="specs whose every case is compared under both integrators")
    ap.add_argument("--no-reference", action="store_true",
                    help="leave out the converged reference run (Radau at rtol 1e-9) of the agreement table")
    ap.add_argument("--smoke", action="store_true", help="tiny sizes, for the test suite")
    args = ap.parse_args()
    horizon = 0.05 if args.smoke else args.horizon
    paper = str(ROOT / "specs" / "paper.yaml")
    load = Path("/proc/loadavg").read_text().split()[0] if Path("/proc/loadavg").exists() else "?"
    when = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    print(f"Compiled loop (CVODE) against its anchors; load average {load}, {when}")
    print()
    print("| case | steps | CVODE CPU us/step | floor us (rhs + jac + LU) | ratio |")
    print("|---|---|---|---|---|")
    for case in ("case1",) if args.smoke else ("case1", "case2"):
        steps, step, floor = per_step(paper, case, horizon if horizon is not None else 20.0)
        print(f"| paper {case} | {steps} | {step * 1e6:.1f} | {floor * 1e6:.1f} | {step / floor:.2f}x |")
    print()
    if args.smoke:          # two more processes of imports (~5 s of CPU): not for the test suite
        print("(the command's CPU is measured without --smoke)")
    else:
        command_table(horizon)
    if args.agreement is not None:
        print()
        print("| spec case | Radau | CVODE | same verdict | failure time rel | peak |u| rel | worst ratio rel "
              "| peak |u| to ref R / C | worst ratio to ref R / C | steps R / C | wall s R / C |")
        print("|---|---|---|---|---|---|---|---|---|---|---|")
        for spec in args.agreement or [paper]:
            for line in agreement(spec, horizon, reference=not args.no_reference):
                print(line, flush=True)


if __name__ == "__main__":
    main()
