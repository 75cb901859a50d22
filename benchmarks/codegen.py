"""Benchmark of the generated C (issue 3, section 9): prints a Markdown table.

(a) ns per call of the generated control function of a paper agent (agent1 of
    specs/paper.yaml) beside the hand-written C of the same n = 2 law
    (benchmarks/hand_law.c), both compiled with the same flags and timed by the same C
    driver (benchmarks/bench_driver.c: a loop over a table of precomputed points inside
    the funnel, many iterations, median of repeats, a volatile sink).
(b) specs/bench_chain.yaml at n = 2..8 (``--max-order 10`` for the high orders): ns per
    call, instructions per call from ``valgrind --tool=callgrind`` (the driver runs a known
    number of calls; the same loop without the call is subtracted), the size of the
    generated C source, how many C functions the control kernel is split into, and the
    gcc -O2 compile of the source: wall and CPU seconds and the compiler's peak RSS.
(c) Cortex-M4 float ``.text`` and stack (-fstack-usage) at n = 2 and n = 3, through the
    generated Makefile's ``make cortex-m4`` (skipped with a message without
    arm-none-eabi-gcc).

Run:  .venv/bin/python benchmarks/codegen.py [--quick]
Targets: generated <= 1.1x hand-written at n = 2; n = 3 float on Cortex-M4: .text <= 16 KiB
and stack <= 2 KiB; gcc -O2 at n = 8 under 15 s CPU and 1 GiB, at n = 10 under 60 s CPU
(summed over the agent's files, and as make -j2 wall time).

The hand-written law is checked against synth.derive's CasADi Function at every benchmark
point before it is timed; the generated one is checked the same way.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
sys.path.insert(0, str(ROOT))

from synth.emit import generate  # noqa: E402
from synth.law.backstepping import derive  # noqa: E402
from synth.spec.model import load_spec  # noqa: E402

CC = os.environ.get("CC", "cc")
CFLAGS = ["-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic"]
TEXT_TARGET = 16 * 1024
STACK_TARGET = 2 * 1024
RATIO_TARGET = 1.1
# issue 8, section 6: gcc -O2 of the agent's files (CPU summed; make -j2 wall), n -> (seconds, peak MiB).
COMPILE_TARGETS = {8: (15.0, 1024.0), 10: (60.0, None)}
ROUNDS = 5


# ----------------------------------------------------------------------------- points

def sample_points(design, law, count: int, seed: int, t_max: float = 5.0,
                  zeta_max: float = 0.9, spread: float = 1.0) -> np.ndarray:
    """Rows (t, x[n], yhat[n], theta_hat[d], chi, nu) inside the funnel with finite outputs.

    The CasADi law decides which rows are kept, so every timed call takes the OK path.
    """
    n, d = law.n, law.d
    rng = np.random.default_rng(seed)
    p0, pinf, iota = design.beta2.p0, design.beta2.pinf, design.iota
    rows = []
    tries = 0
    while len(rows) < count and tries < 50 * count:
        tries += 1
        t = rng.uniform(0.0, t_max)
        beta = (p0 - pinf) * np.exp(-iota * t) + pinf
        yhat = rng.normal(0.0, spread, n)
        x = rng.normal(0.0, spread, n)
        x[0] = yhat[0] + rng.uniform(-zeta_max, zeta_max) * beta
        th = rng.normal(0.0, 1.0, d)
        chi = rng.normal(0.0, 1.0)
        nu = rng.normal(0.0, 1.0)
        out = law.control(t, x, yhat, th, chi, nu)
        if all(np.all(np.isfinite(np.array(o))) for o in out):
            rows.append(np.concatenate([[t], x, yhat, th, [chi, nu]]))
    if len(rows) < min(count, 16):
        raise RuntimeError(f"only {len(rows)} finite benchmark points found")
    return np.array(rows)


def points_c(points: np.ndarray, pad: int) -> str:
    """The C table of points; ``pad`` zeros after each row (the filter struct's zbar, zeta)."""
    rows = [", ".join(repr(float(v)) for v in np.concatenate([p, np.zeros(pad)])) for p in points]
    return ("const double bench_points[] = {\n  " + ",\n  ".join(rows) + "\n};\n"
            f"const int bench_npoints = {len(points)};\n")


# ----------------------------------------------------------------------------- adapters

def hand_adapter() -> str:
    return ('#include "hand_law.h"\n#define BENCH_NIN 8\n'
            "#define BENCH_CALL(p, sink) do { double u_, ub_, cd_, thd_[1], e_[2], al_[1], z_; \\\n"
            "    (void)hand_control((p)[0], (p) + 1, (p) + 3, (p) + 5, (p)[6], (p)[7], \\\n"
            "                       &u_, &ub_, &cd_, thd_, e_, al_, &z_); (sink) += u_; } while (0)\n")


def generated_adapter(prefix: str, agent: str, n: int, d: int) -> str:
    """Call <prefix>_<agent>_control on a row laid out as (t, x, [yhat, theta_hat, chi], [nu, 0, 0]).

    The bracketed parts are exactly the header's state and filter structs (checked at
    compile time), so the call reads the row in place like the hand-written one does.
    """
    P = prefix.upper()
    return (f'#include "{prefix}.h"\n'
            f"#define BENCH_NIN ({1 + 2 * n + d + 1 + 3})\n"
            f"typedef char bench_state_layout[(sizeof({prefix}_state) == ({P}_N + {P}_D_MAX + 1) "
            f"* sizeof(double) && {P}_D_MAX == {d}) ? 1 : -1];\n"
            f"typedef char bench_filter_layout[(sizeof({prefix}_filter_out) == 3 * sizeof(double)) "
            f"? 1 : -1];\n"
            f"#define BENCH_CALL(p, sink) do {{ {prefix}_control_out o_; \\\n"
            f"    (void){prefix}_{agent}_control((p)[0], (p) + 1, \\\n"
            f"        (const {prefix}_state *)(const void *)((p) + 1 + {n}), \\\n"
            f"        (const {prefix}_filter_out *)(const void *)((p) + 1 + 2 * {n} + {d} + 1), &o_); \\\n"
            f"    (sink) += o_.u; }} while (0)\n")


# ----------------------------------------------------------------------------- builds

def run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    """subprocess.run that shows the tool's own message when it fails."""
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stdout}{r.stderr}")
    return r


@dataclass(frozen=True)
class Compile:
    """One compile: wall seconds, CPU seconds (user + system, independent of the machine's
    load) and peak resident memory of the compiler."""
    wall_s: float
    cpu_s: float
    rss_mib: float


def compile_object(src: Path, includes: list[Path], work: Path,
                   flags: list[str] = CFLAGS) -> tuple[Path, Compile]:
    """Compile one law source once (position independent, so both the timing driver and the
    ctypes check library link the same object); returns the object and the compile's figures."""
    work.mkdir(parents=True, exist_ok=True)
    obj = work / (src.stem + ".o")
    cmd = [CC, *flags, "-fPIC", *[f"-I{i}" for i in includes], "-c", str(src), "-o", str(obj)]
    # GNU time reports the compiler's own peak RSS; without it, getrusage of the children
    # gives the peak of every child so far (an upper bound).
    stats = work / (src.stem + ".time")
    timer = ["/usr/bin/time", "-f", "%U %S %M", "-o", str(stats)] if Path("/usr/bin/time").exists() else []
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    run([*timer, *cmd])
    wall = time.perf_counter() - t0
    if timer:
        user, system, rss_kb = stats.read_text().split()[-3:]
        return obj, Compile(wall, float(user) + float(system), int(rss_kb) / 1024)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return obj, Compile(wall, cpu, after.ru_maxrss / 1024)


@dataclass(frozen=True)
class AgentCompile:
    """The compile of one agent's files, one gcc each: CPU summed, the largest single gcc."""
    files: int
    cpu_s: float
    max_cpu_s: float
    rss_mib: float


def agent_sources(pkg: Path, ident: str) -> list[Path]:
    """The C files a node of agent ``ident`` compiles: its own and its split kernel's units."""
    units = sorted(pkg.glob(f"{ident}_k*.c"), key=lambda p: int(p.stem.rsplit("_k", 1)[1]))
    return [pkg / f"{ident}.c", *units]


def compile_agent(pkg: Path, ident: str, work: Path,
                  unit_flags: list[str] | None = None) -> tuple[list[Path], AgentCompile]:
    """Compile every file of one agent (``unit_flags`` replaces CFLAGS for the units)."""
    objs, comps = [], []
    for src in agent_sources(pkg, ident):
        flags = unit_flags if (unit_flags is not None and src.stem != ident) else CFLAGS
        obj, comp = compile_object(src, [pkg], work, flags)
        objs.append(obj)
        comps.append(comp)
    return objs, AgentCompile(len(objs), sum(c.cpu_s for c in comps), max(c.cpu_s for c in comps),
                              max(c.rss_mib for c in comps))


def make_wall(pkg: Path, jobs: int) -> float:
    """Wall seconds of the generated Makefile's shared library with ``make -j<jobs>``."""
    run(["make", "-s", "clean"], cwd=pkg)
    t0 = time.perf_counter()
    run(["make", "-s", f"-j{jobs}", "shared"], cwd=pkg)
    return time.perf_counter() - t0


def build_driver(work: Path, adapter: str, points: str, objects: list[Path],
                 includes: list[Path], flags: list[str] = CFLAGS) -> Path:
    work.mkdir(parents=True, exist_ok=True)
    (work / "bench_adapter.h").write_text(adapter)
    (work / "bench_points.c").write_text(points)
    exe = work / "driver"
    cmd = [CC, *flags, f"-I{work}", *[f"-I{i}" for i in includes], str(BENCH / "bench_driver.c"),
           str(work / "bench_points.c"), *map(str, objects), "-o", str(exe), "-lm"]
    run(cmd)
    return exe


def time_ns(exe: Path, iters: int, repeats: int) -> float:
    out = run([str(exe), "time", str(iters), str(repeats)]).stdout
    return float(out.split()[1])


def callgrind_total(exe: Path, mode: str, iters: int, work: Path) -> int:
    out_file = work / f"callgrind.{mode}.out"
    r = run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out_file}",
             str(exe), mode, str(iters)])
    m = re.search(r"Collected\s*:\s*(\d+)", r.stderr)
    if not m:
        raise RuntimeError("callgrind printed no 'Collected' total:\n" + r.stderr)
    return int(m.group(1))


def instructions_per_call(exe: Path, iters: int, work: Path) -> float:
    """(calls - baseline) / iters: process start-up and the loop itself cancel out."""
    return (callgrind_total(exe, "count", iters, work)
            - callgrind_total(exe, "baseline", iters, work)) / iters


def check_against_casadi(objects: list[Path], includes: list[Path], caller: str,
                         law, points: np.ndarray, work: Path) -> float:
    """Largest relative error of u over ``points`` of a C law versus the CasADi Function.

    ``caller`` is C source defining ``int bench_eval(const double *p, double *u)``.
    """
    work.mkdir(parents=True, exist_ok=True)
    src = work / "bench_eval.c"
    src.write_text(caller)
    so = work / "libbench_eval.so"
    run([CC, *CFLAGS, "-fPIC", "-shared", *[f"-I{i}" for i in includes], str(src),
         *map(str, objects), "-o", str(so), "-lm"])
    lib = ctypes.CDLL(str(so))
    lib.bench_eval.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_double)]
    n, d = law.n, law.d
    worst = 0.0
    for p in points:
        row = np.ascontiguousarray(np.concatenate([p, np.zeros(2)]))
        u = ctypes.c_double()
        status = lib.bench_eval(row.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                ctypes.byref(u))
        ref = float(law.control(p[0], p[1:1 + n], p[1 + n:1 + 2 * n], p[1 + 2 * n:1 + 2 * n + d],
                                p[1 + 2 * n + d], p[2 + 2 * n + d])[0])
        if status != 0:
            raise RuntimeError(f"status {status} at a benchmark point")
        worst = max(worst, abs(u.value - ref) / max(abs(ref), 1e-300))
    return worst


def eval_caller(adapter: str) -> str:
    return (adapter + "int bench_eval(const double *p, double *u);\n"
            "int bench_eval(const double *p, double *u) { double s = 0.0; BENCH_CALL(p, s); "
            "*u = s; return 0; }\n")


# ----------------------------------------------------------------------------- cortex-m4

@dataclass(frozen=True)
class M4Figures:
    text: int
    data: int
    bss: int
    stack_max: int          # largest single frame
    stack_max_fn: str
    stack_sum: int          # sum of every frame: bounds any call chain (no recursion)
    qualifiers: tuple[str, ...]


def cortex_m4(pkg: Path, node: str) -> M4Figures:
    """Run the package's ``make cortex-m4`` and parse arm-none-eabi-size and the .su file of
    ``node``.c, one agent's file: what a node links."""
    r = run(["make", "-s", "cortex-m4"], cwd=pkg)
    m = re.search(rf"^\s*(\d+)\s+(\d+)\s+(\d+)\s+(\d+)\s+[0-9a-f]+\s+\S*\b{node}\.o\s*$", r.stdout, re.M)
    if not m:
        raise RuntimeError(f"no arm-none-eabi-size line for {node}.o in `make cortex-m4` output:\n" + r.stdout)
    su_file = pkg / "build" / "cortex-m4" / f"{node}.su"
    if not su_file.exists():
        raise RuntimeError(f"make cortex-m4 wrote no {su_file.name}")
    frames = []
    for line in su_file.read_text().splitlines():
        loc, size, qual = line.split("\t")
        frames.append((int(size), loc.rsplit(":", 1)[-1], qual))
    top = max(frames)
    return M4Figures(text=int(m.group(1)), data=int(m.group(2)), bss=int(m.group(3)),
                     stack_max=top[0], stack_max_fn=top[1], stack_sum=sum(f[0] for f in frames),
                     qualifiers=tuple(sorted({f[2] for f in frames})))


# ----------------------------------------------------------------------------- main

def c_source_bytes(pkg: Path) -> int:
    return sum(p.stat().st_size for p in pkg.iterdir() if p.suffix in (".c", ".h"))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer iterations (a smoke run)")
    ap.add_argument("--max-order", type=int, default=8)
    ap.add_argument("--min-order", type=int, default=2)
    ap.add_argument("--targets", type=int, nargs="*", default=None, metavar="N",
                    help="orders of the compile-targets table (d); without N: 8 10")
    ap.add_argument("--unit-flags", default=None,
                    help="gcc flags for the split kernels' _k<N>.c units instead of CFLAGS (e.g. to try -O1)")
    args = ap.parse_args(argv)
    targets = [] if args.targets is None else (args.targets or sorted(COMPILE_TARGETS))
    unit_flags = args.unit_flags.split() if args.unit_flags else None
    iters = 200_000 if args.quick else 2_000_000
    repeats = 7 if args.quick else 21
    cg_iters = 2_000 if args.quick else 20_000
    have_valgrind = shutil.which("valgrind") is not None
    arm = shutil.which("arm-none-eabi-gcc")
    lines: list[str] = []
    misses: list[str] = []
    with tempfile.TemporaryDirectory(prefix="synth-bench-") as tmp_s:
        tmp = Path(tmp_s)
        # (a) paper agent 1: generated vs hand-written.
        spec = load_spec(ROOT / "specs" / "paper.yaml")
        design = spec.at_order(None)
        law = derive(design).agents[0]
        pts = sample_points(design, law, 512, seed=1)
        pkg = tmp / "paper"
        generate(ROOT / "specs" / "paper.yaml", order=None, out=pkg, precision="double",
                 compile_check=False)
        gen_ad = generated_adapter("paper", law.name, law.n, law.d)
        hand_obj, _ = compile_object(BENCH / "hand_law.c", [BENCH], tmp / "hand")
        gen_obj, _ = compile_object(pkg / f"paper_{law.name}.c", [pkg], tmp / "gen")   # the agent links alone
        hand_err = check_against_casadi([hand_obj], [BENCH], eval_caller(hand_adapter()),
                                        law, pts, tmp / "check_hand")
        gen_err = check_against_casadi([gen_obj], [pkg], eval_caller(gen_ad), law, pts,
                                       tmp / "check_gen")
        hand_exe = build_driver(tmp / "hand", hand_adapter(), points_c(pts, 0), [hand_obj], [BENCH])
        gen_exe = build_driver(tmp / "gen", gen_ad, points_c(pts, 2), [gen_obj], [pkg])
        # Interleave the runs so that a drift of the machine hits both alike.
        # The ratio is the median of the per-round ratios, so that a load that comes and goes
        # on a shared machine affects both sides of each pair alike.
        hand_ns, gen_ns = [], []
        for _ in range(ROUNDS):
            hand_ns.append(time_ns(hand_exe, iters, repeats))
            gen_ns.append(time_ns(gen_exe, iters, repeats))
        h, g = statistics.median(hand_ns), statistics.median(gen_ns)
        ratio = statistics.median(gi / hi for gi, hi in zip(gen_ns, hand_ns))
        lines += ["### (a) paper agent1 control, n = 2, double",
                  "",
                  f"flags: `{CC} {' '.join(CFLAGS)}`; {len(pts)} points inside the funnel "
                  f"(|zeta| <= 0.9), {iters} calls x {repeats} repeats, median; {ROUNDS} interleaved rounds",
                  "",
                  "| implementation | ns/call | instr/call | max rel. err of u vs CasADi |",
                  "|---|---:|---:|---:|"]
        ins = {}
        if have_valgrind:
            ins["hand"] = instructions_per_call(hand_exe, cg_iters, tmp / "hand")
            ins["gen"] = instructions_per_call(gen_exe, cg_iters, tmp / "gen")
        fmt_i = (lambda k: f"{ins[k]:.0f}") if have_valgrind else (lambda k: "n/a")
        lines += [f"| hand-written (benchmarks/hand_law.c) | {h:.1f} | {fmt_i('hand')} | {hand_err:.1e} |",
                  f"| generated paper_agent1_control | {g:.1f} | {fmt_i('gen')} | {gen_err:.1e} |",
                  "",
                  f"ratio generated / hand = {ratio:.2f} (time, median of the rounds' ratios)"
                  + (f", {ins['gen'] / ins['hand']:.2f} (instructions)" if have_valgrind else "")
                  + f"; target <= {RATIO_TARGET}: {'met' if ratio <= RATIO_TARGET else 'MISSED'}",
                  ""]
        if ratio > RATIO_TARGET:
            misses.append(f"n = 2 time ratio {ratio:.2f} > {RATIO_TARGET}")

        # (b) bench_chain at n = 2..max_order.
        lines += ["### (b) specs/bench_chain.yaml, double",
                  "",
                  "| n | ns/call | instr/call (callgrind) | C source (bytes) | ops in ubar | "
                  "C functions of the control kernel | C files of the agent | gcc -O2 CPU, sum (s) | "
                  "largest gcc CPU (s) | gcc peak RSS (MiB) |",
                  "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        from synth.law.backstepping import operation_count
        chain_spec = load_spec(ROOT / "specs" / "bench_chain.yaml")
        for n in range(args.min_order, args.max_order + 1):
            d_ = chain_spec.at_order(n)
            claw = derive(d_).agents[0]
            cpts = sample_points(d_, claw, 256, seed=n, t_max=1.0, zeta_max=0.5, spread=0.3)
            cpkg = tmp / f"chain{n}"
            generate(ROOT / "specs" / "bench_chain.yaml", order=n, out=cpkg, precision="double",
                     compile_check=False)
            ad = generated_adapter("bench_chain", claw.name, n, claw.d)
            cobjs, comp = compile_agent(cpkg, f"bench_chain_{claw.name}", tmp / f"drv{n}", unit_flags)
            if n in COMPILE_TARGETS and n not in targets:
                cpu_max, rss_max = COMPILE_TARGETS[n]
                if comp.cpu_s > cpu_max or (rss_max is not None and comp.rss_mib > rss_max):
                    misses.append(f"bench_chain n = {n}: gcc -O2 {comp.cpu_s:.1f} s CPU, "
                                  f"{comp.rss_mib:.0f} MiB")
            err = check_against_casadi(cobjs, [cpkg], eval_caller(ad), claw,
                                       cpts[:64], tmp / f"check_chain{n}")
            if err > 1e-9:
                misses.append(f"bench_chain n = {n}: generated u differs from CasADi by {err:.1e}")
            exe = build_driver(tmp / f"drv{n}", ad, points_c(cpts, 2), cobjs, [cpkg])
            it = max(iters // (4 ** (n - 2)), 20_000)
            ns = time_ns(exe, it, repeats)
            ipc = (f"{instructions_per_call(exe, max(cg_iters // (3 ** (n - 2)), 200), tmp / f'drv{n}'):.0f}"
                   if have_valgrind else "n/a (no valgrind)")
            pieces = sum(len(re.findall(r"^(?:static )?int bench_chain_\w*k_control_k0_s\d+\(",
                                        src.read_text(), re.M))
                         for src in agent_sources(cpkg, f"bench_chain_{claw.name}")) or 1
            lines.append(f"| {n} | {ns:.1f} | {ipc} | {c_source_bytes(cpkg)} | "
                         f"{operation_count(claw.control)} | {pieces} | {comp.files} | "
                         f"{comp.cpu_s:.1f} | {comp.max_cpu_s:.1f} | {comp.rss_mib:.0f} |")
        lines.append("")

        # (d) the compile targets at n = 8 and 10.
        if targets:
            lines += ["### (d) compile targets (issue 8, section 6), specs/bench_chain.yaml, double", "",
                      "gcc per file: the agent's files one gcc at a time (CPU = user + system, GNU time); "
                      "make -j2: the generated Makefile's `make -j2 shared` (every file of the package), "
                      f"wall time on this {os.cpu_count()}-core machine, load included.", "",
                      "| n | ops in ubar | C files of the agent | gcc CPU, sum (s) | largest gcc CPU (s) | "
                      "gcc peak RSS (MiB) | make -j2 wall (s) | target (CPU sum, RSS) | met |",
                      "|---:|---:|---:|---:|---:|---:|---:|---|---|"]
        for n in targets:
            d_ = chain_spec.at_order(n)
            claw = derive(d_).agents[0]
            tpkg = tmp / f"target{n}"
            generate(ROOT / "specs" / "bench_chain.yaml", order=n, out=tpkg, precision="double",
                     compile_check=False)
            _, comp = compile_agent(tpkg, f"bench_chain_{claw.name}", tmp / f"target{n}_obj", unit_flags)
            wall = make_wall(tpkg, 2)
            load = os.getloadavg()[0]
            cpu_max, rss_max = COMPILE_TARGETS.get(n, (float("inf"), None))
            # judged on CPU and memory: the wall time of a shared machine says more about its load
            ok = comp.cpu_s < cpu_max and (rss_max is None or comp.rss_mib < rss_max)
            want = f"< {cpu_max:.0f} s" + (f", < {rss_max:.0f} MiB" if rss_max is not None else "")
            if not ok:
                misses.append(f"bench_chain n = {n}: gcc {comp.cpu_s:.1f} s CPU, make -j2 {wall:.1f} s, "
                              f"{comp.rss_mib:.0f} MiB")
            lines.append(f"| {n} | {operation_count(claw.control)} | {comp.files} | {comp.cpu_s:.1f} | "
                         f"{comp.max_cpu_s:.1f} | {comp.rss_mib:.0f} | {wall:.1f} (load {load:.1f}) | {want} | "
                         f"{'met' if ok else 'MISSED'} |")
        if targets:
            lines.append("")

        # (c) Cortex-M4 float.
        lines += ["### (c) Cortex-M4 float (`make cortex-m4`: arm-none-eabi-gcc -mcpu=cortex-m4 "
                  "-mfpu=fpv4-sp-d16 -mfloat-abi=hard -Os -fstack-usage)", ""]
        if arm is None:
            lines += ["skipped: arm-none-eabi-gcc not found (Debian: apt-get install -y "
                      "gcc-arm-none-eabi)", ""]
        else:
            lines += ["| plant | n | node file | .text (bytes) | .data | .bss | largest frame (bytes) | "
                      "sum of all frames | target |",
                      "|---|---:|---|---:|---:|---:|---:|---:|---|"]
            for plant, n, node in (("paper", 2, "paper_agent1"), ("bench_chain", 2, "bench_chain_chain"),
                                   ("bench_chain", 3, "bench_chain_chain")):
                mpkg = tmp / f"m4_{plant}{n}"
                generate(ROOT / "specs" / f"{plant}.yaml", order=None if plant == "paper" else n,
                         out=mpkg, precision="float")
                f = cortex_m4(mpkg, node)
                target = ""
                if n == 3:
                    ok = f.text <= TEXT_TARGET and f.stack_sum <= STACK_TARGET
                    target = "met" if ok else "MISSED"
                    if not ok:
                        misses.append(f"cortex-m4 n = 3: .text {f.text}, stack {f.stack_sum}")
                lines.append(f"| {plant} | {n} | {node}.c | {f.text} | {f.data} | {f.bss} | "
                             f"{f.stack_max} ({f.stack_max_fn}) | {f.stack_sum} | {target} |")
            lines += ["", "A node links its agent's file only, so the figures are that object's. The sum "
                      "of its frames bounds the stack of any call chain inside it (there is no recursion); "
                      "libm's own frames are not included.", ""]
    lines.append("targets: " + ("all met" if not misses else "MISSED: " + "; ".join(misses)))
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
