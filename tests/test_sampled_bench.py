"""A smoke run of benchmarks/sampled.py at tiny sizes: it runs and prints its table (no timing asserted)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_sampled_loop_benchmark_prints_its_table():
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "sampled.py"), "--horizon", "0.004",
                           "--repeats", "1", "--python-samples", "5"],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    head = "| case | samples | compiled loop us/sample | C bound us/sample | ratio | Python loop us/sample |"
    assert head in lines
    row = lines[lines.index(head) + 2].strip("|").split("|")
    assert row[0].strip() == "case2" and int(row[1]) == 100
    assert all(float(v) > 0 for v in row[2:])
