"""Smoke run of benchmarks/orders.py at tiny orders, so that the script cannot break unnoticed.

It asserts the table's shape and that its figures are read from what synth wrote, never a
wall time."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_orders_benchmark_prints_a_row_per_order(tmp_path):
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "orders.py"), "--min-order", "2",
                           "--max-order", "3", "--make", "--work", str(tmp_path)],
                          capture_output=True, text=True, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    num = r"([\d.]+)"
    rows = re.findall(r"^\| (\d+) \| (\d+) \| (\d+) \| (\d+) \| " + " \\| ".join([num] * 5) + r" \|$",
                      proc.stdout, re.M)
    assert [r[0] for r in rows] == ["2", "3"], proc.stdout
    ops = [int(r[1]) for r in rows]
    assert ops[0] < ops[1]                                  # the law grows with the order
    for n, r in zip((2, 3), rows):
        text = (tmp_path / f"bench_chain_n{n}" / "bench_chain_chain.c").read_text()
        assert f"/* control_k0: {r[1]} operations */" in text
        assert int(r[2]) == len(list((tmp_path / f"bench_chain_n{n}").glob("*.c")))
        assert float(r[6]) > 0 and float(r[5]) > 0            # peak memory and CPU were measured
        assert (tmp_path / f"bench_chain_n{n}" / "build" / "libbench_chain.so").is_file()   # --make built it


def test_orders_benchmark_refuses_an_empty_range():
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "orders.py"), "--min-order", "3",
                           "--max-order", "2"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 2 and "--min-order" in proc.stderr
