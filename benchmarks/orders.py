"""Generation cost against the order: `synth --plant specs/bench_chain.yaml --order N --out DIR`.

Prints a Markdown table, one row per n = 2..10: the wall and CPU seconds of the whole command
(derivation, rendering and the compile check, gcc included), its peak resident memory (the
largest of the command and the compilers it ran, as ``/usr/bin/time -v`` reports it), the
operations of the control kernel, how many C files and bytes of C it wrote, and with
``--make`` the wall and CPU seconds of ``make -j2 shared`` in the written folder.

Each generation runs in a fresh process, so that each row's peak memory is its own.

    python benchmarks/orders.py [--min-order 2] [--max-order 10] [--make] [--jobs 2]

Targets (issue 16): n = 8 under 8 s; n = 10 under 60 s and 1 GB, and `make -j2 shared` under
120 s. The machine's load is printed with the table: the wall times depend on it, the CPU
seconds and the memory much less.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "bench_chain.yaml"
# The console script beside this interpreter, as a user runs it.
LAUNCH = [sys.executable, "-c", "import sys, synth_launcher; sys.exit(synth_launcher.main())"]
KERNEL_OPS = re.compile(r"^/\* control_k0: (\d+) operations", re.M)


@dataclass(frozen=True)
class Run:
    wall: float
    cpu: float
    peak_mib: float


def measured(cmd: list[str], cwd: Path | None = None) -> Run:
    """Run ``cmd``: its wall seconds, CPU seconds and peak RSS, its children included. A fresh
    helper process runs it, so that the helper's RUSAGE_CHILDREN holds this command only."""
    helper = (
        "import resource, subprocess, sys, time\n"
        "t0 = time.perf_counter()\n"
        "p = subprocess.run(sys.argv[1:], capture_output=True, text=True)\n"
        "wall = time.perf_counter() - t0\n"
        "r = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
        "sys.stderr.write(p.stdout[-2000:] + p.stderr[-4000:]) if p.returncode else None\n"
        "print(p.returncode, wall, r.ru_utime + r.ru_stime, r.ru_maxrss / 1024)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    proc = subprocess.run([sys.executable, "-c", helper, *cmd], cwd=cwd, env=env, capture_output=True, text=True)
    rc, wall, cpu, peak = proc.stdout.split()
    if int(rc) != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({rc}):\n{proc.stderr}")
    return Run(wall=float(wall), cpu=float(cpu), peak_mib=float(peak))


def load() -> str:
    try:
        one, five, _ = os.getloadavg()
    except OSError:
        return "load unknown"
    return f"load average {one:.1f} (1 min), {five:.1f} (5 min) on {os.cpu_count()} CPUs"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--min-order", type=int, default=2)
    ap.add_argument("--max-order", type=int, default=10)
    ap.add_argument("--make", action="store_true", help="also time `make -j<jobs> shared` of each package")
    ap.add_argument("--jobs", type=int, default=2, help="make's -j (default 2)")
    ap.add_argument("--work", type=Path, default=None, help="keep the packages in this folder")
    args = ap.parse_args(argv)
    if args.min_order < 1 or args.max_order < args.min_order:
        ap.error("need 1 <= --min-order <= --max-order")
    print(f"`synth --plant {SPEC.relative_to(ROOT)} --order N --out DIR`, one fresh process per row; "
          f"{load()}\n")
    make_head = f" | make -j{args.jobs} shared wall s | make CPU s" if args.make else ""
    print(f"| n | operations | C files | C KiB | wall s | CPU s | peak MiB{make_head} |")
    print("|---|---|---|---|---|---|---|" + ("---|---|" if args.make else ""))
    with tempfile.TemporaryDirectory(prefix="synth-orders-") as tmp:
        work = args.work or Path(tmp)
        for n in range(args.min_order, args.max_order + 1):
            out = work / f"bench_chain_n{n}"
            gen = measured([*LAUNCH, "--plant", str(SPEC), "--order", str(n), "--out", str(out), "--force",
                            "--allow-large"])
            sources = sorted(out.glob("*.c"))
            agent = (out / "bench_chain_chain.c").read_text()
            m = KERNEL_OPS.search(agent)
            ops = m.group(1) if m else "?"
            kib = sum(p.stat().st_size for p in sources) / 1024
            row = (f"| {n} | {ops} | {len(sources)} | {kib:.0f} | {gen.wall:.2f} | {gen.cpu:.2f} | "
                   f"{gen.peak_mib:.0f}")
            if args.make:
                built = measured(["make", "-C", str(out), f"-j{args.jobs}", "shared"])
                row += f" | {built.wall:.1f} | {built.cpu:.1f}"
            print(row + " |", flush=True)
    print(f"\nafter the runs: {load()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
