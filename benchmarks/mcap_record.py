"""Benchmark of ``--mcap``: the size of a case's MCAP beside its NPZ, and the time to write and
read it back (synth.mcap_log).

One simulation of one case (default: the paper's case 2 over its 20 s, continuous time; give
``--sample-period`` for a sampled run), then its record written as the NPZ and as MCAP, and the
MCAP read back with ``read_mcap``. CPU time (``time.process_time``), not wall: on a shared
machine the wall clock counts the waits for a core. The simulation itself is not timed.

Run:  .venv/bin/python benchmarks/mcap_record.py [--case case2] [--horizon T] [--sample-period Ts]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.mcap_log import read_mcap, record_signals, write_mcap  # noqa: E402
from synth.simulate import simulate  # noqa: E402
from synth.simulate.results import case_arrays  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "specs" / "paper.yaml"))
    ap.add_argument("--case", default="case2")
    ap.add_argument("--horizon", type=float, default=None, help="default: the spec's")
    ap.add_argument("--sample-period", type=float, default=None, help="default: continuous time")
    a = ap.parse_args()
    r = simulate(a.spec, case=a.case, quiet=True, figures=False, horizon=a.horizon, sample_period=a.sample_period)
    arrays = case_arrays(r.cases[0], r.agents)
    with tempfile.TemporaryDirectory() as tmp:
        npz, mc = Path(tmp) / "r.npz", Path(tmp) / "r.mcap"
        t0 = time.process_time()
        np.savez_compressed(npz, **arrays)
        t_npz = time.process_time() - t0
        t0 = time.process_time()
        signals = record_signals(r.agents, arrays)
        write_mcap(mc, signals)
        t_write = time.process_time() - t0
        t0 = time.process_time()
        read_mcap(mc)
        t_read = time.process_time() - t0
        messages = sum(len(s.t) for s in signals)
        run = f"Ts = {a.sample_period:g} s" if a.sample_period else "continuous"
        print(f"MCAP of {Path(a.spec).name} {a.case} ({run}, {float(arrays['t'][-1]):g} s)\n")
        print("| rows | channels | messages | NPZ bytes | MCAP bytes | NPZ write CPU s | MCAP write CPU s "
              "| MCAP read CPU s |")
        print("|---:|---:|---:|---:|---:|---:|---:|---:|")
        print(f"| {len(arrays['t'])} | {len(signals)} | {messages} | {npz.stat().st_size} | {mc.stat().st_size} "
              f"| {t_npz:.2f} | {t_write:.2f} | {t_read:.2f} |")


if __name__ == "__main__":
    main()
