"""Every script in benchmarks/ runs at tiny sizes and prints its table, so that none breaks
unnoticed (benchmarks/simulate.py once failed with a TypeError after its 60 s baseline).

Each runs as its own process, as a user would run it; only the exit status and the table's
header are checked (the figures are measurements, not tests). A new script needs a row here.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
BENCH = ROOT / "benchmarks"
DEADLINE = 1800        # seconds per script: generous, for a loaded 2-core host

# script -> (tiny-size arguments, a line of the table it prints, tools it needs)
SMOKE = {
    "simulate.py": (["--smoke"], "Integrators: specs/paper.yaml", ()),
    "campaign.py": (["--samples", "2", "--horizon", "0.02", "--empty-tasks", "4", "--ceiling-seconds", "0.05"],
                    "samples/s", ()),
    "campaign_samples.py": (["--samples", "2", "--horizon", "0.02"], "| samples | total CPU s |", ("gcc",)),
    "codegen.py": (["--quick", "--min-order", "2", "--max-order", "2"], "| n |", ("gcc",)),
    "derivations.py": (["--orders", "2", "--horizon", "0.01"], "| n | derivations per", ()),
    "derive.py": (["--max-order", "2", "--naive-max", "2", "--family-max", "2"], "| n | synth s |", ()),
    "float_time.py": ([], "|", ()),
    "pil.py": (["--horizon", "0.0002", "--samples", "3", "--max-order", "2"], "| spec | agent |",
               ("qemu-system-arm", "arm-none-eabi-gcc")),
    "prove.py": (["--specs", "specs/compare/paper.yaml", "--orders", "--precisions", "double", "--agents", "1"],
                 "| spec | precision | agent | CPU s |", ("frama-c", "make")),
    "sample_period.py": (["--case", "case2", "--horizon", "0.02", "--beta2", "1", "--rho", "",
                          "--max-simulations", "2"], "| variant | largest safe Ts [s] |", ()),
    "cvode.py": (["--smoke"], "| paper case1 |", ("gcc",)),
    "imports.py": (["--repeats", "1", "--horizon", "0.005"], "| command | wall s", ()),
    "figures.py": (["--horizon", "0.01", "--case", "case1", "--repeats", "1"], "| with figures |", ()),
    "compare_cost.py": (["--specs", "specs/compare/paper.yaml", "--horizon", "0.01", "--host-only", "--no-warm"],
                        "| sum of the simulate runs (anchor) |", ()),
    "tune.py": (["--trials", "2", "--workers", "1", "--horizon", "0.05", "--backend", "casadi"],
                "| workers | wall [s] | trials/min |", ()),
    "mcap_record.py": (["--horizon", "0.01", "--sample-period", "0.001"], "| rows | channels | messages |", ()),
    "deploy_exchange.py": (["--plant", str(ROOT / "tests" / "data" / "compose_small.yaml"), "--case", "nominal",
                            "--sample-period", "1e-3", "--horizon", "0.01", "--repeats", "1", "--ddsperf-seconds", "0"],
                           "| repeat | deploy-test [us/sample] |", ("make",)),
}


def test_every_benchmark_script_has_a_smoke_run() -> None:
    scripts = {p.name for p in BENCH.glob("*.py")}
    # sampled.py and orders.py have smoke runs of their own (test_sampled_bench.py, test_bench_orders_smoke.py)
    own = {"sampled.py", "orders.py", "short_runs.py"}     # short_runs.py: the helpers of three scripts
    assert scripts <= set(SMOKE) | own, f"add a smoke row for {sorted(scripts - set(SMOKE) - own)}"


@pytest.mark.parametrize("script", sorted(SMOKE))
def test_benchmark_runs_at_tiny_sizes(script: str, tmp_path: Path) -> None:
    args, table, tools = SMOKE[script]
    missing = [t for t in tools if shutil.which(t) is None]
    if missing:
        pytest.skip(f"needs {', '.join(missing)}")
    env = {**os.environ, "PYTHONHASHSEED": "0"}
    proc = subprocess.run([sys.executable, str(BENCH / script), *args], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=DEADLINE)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert table in proc.stdout, proc.stdout[-3000:]
