"""What a campaign sample costs in CPU, its compilers included, on an empty cache: the samples of
a study run one after the other in one process by synth.campaign.task.run_sample, the design
loaded first (its package built, not counted).

    .venv/bin/python benchmarks/campaign_samples.py [--samples 32] [--horizon 1.0]
        [--config campaigns/paper_robustness.yaml]

Each sample's CPU is this process' and its children's (RUSAGE_SELF + RUSAGE_CHILDREN: gcc builds
the compiled loop in a child). The compiled continuous loop takes a sample's drawn theta and g as
inputs, so the study builds one loop per shape of g, not one per sample; the table says how many
it built. A sample that reaches the step limit under CVODE is run again under Radau (the step limit
is Radau's to decide under the default), which the "step limit" column counts.
"""

from __future__ import annotations

import argparse
import collections
import os
import resource
import statistics
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _cpu() -> float:
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--horizon", type=float, default=1.0)
    ap.add_argument("--config", default=str(ROOT / "campaigns" / "paper_robustness.yaml"))
    a = ap.parse_args()
    cache = tempfile.mkdtemp(prefix="synth-bench-samples-")
    os.environ["SYNTH_CACHE"] = cache          # before synth reads it: an empty cache
    from synth.campaign import load_config
    from synth.campaign.run import plan
    from synth.campaign.task import load_design, run_sample

    cfg = replace(load_config(a.config), horizon=a.horizon)
    pl = plan(ROOT / "specs" / "paper.yaml", cfg, samples=a.samples)
    load_design(pl.payloads[0])
    cpus, outcomes, limited = [], collections.Counter(), 0.0
    for d in pl.draws:
        t = _cpu()
        row = run_sample(pl.payloads[d.point], d, a.horizon)
        cpus.append(_cpu() - t)
        outcomes["held" if row.held else (row.failure_kind or "failed")] += 1
        limited += cpus[-1] if row.failure_kind == "step limit" else 0.0
    loops = Path(cache) / "cvode-loops"
    built = sum(1 for e in loops.iterdir() if e.is_dir() and not e.name.startswith(".")) if loops.is_dir() else 0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{Path(a.config).name}: {len(cpus)} samples of {a.horizon:g} s, empty cache, load average {load:.1f}\n")
    print("| samples | total CPU s | median CPU ms/sample | max CPU ms/sample | compiled loops built | "
          "held | step limit (their CPU s) | other |")
    print("|---|---|---|---|---|---|---|---|")
    other = sum(v for k, v in outcomes.items() if k not in ("held", "step limit"))
    print(f"| {len(cpus)} | {sum(cpus):.2f} | {1000 * statistics.median(cpus):.0f} | {1000 * max(cpus):.0f} | "
          f"{built} | {outcomes['held']} | {outcomes['step limit']} ({limited:.2f}) | {other} |")


if __name__ == "__main__":
    main()
