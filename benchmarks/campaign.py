"""Campaign throughput: samples per second locally (1 and 2 workers) and on a 2-worker LocalCluster,
the scheduling overhead per task, and the scaling efficiency.

    .venv/bin/python benchmarks/campaign.py [--samples 48] [--horizon 0.5] [--empty-tasks 200]
        [--ceiling-seconds 2]

The study is campaigns/paper_robustness.yaml (the paper's example under random theta, g and
initial conditions) with the given sample count and horizon. Each row runs the same samples
(their table must be equal, which is checked); the time counts from the first task submitted to
the last result, after the pool or cluster is up and every worker has loaded the design (a
warm-up task per worker), so that it measures the campaign's steady state. "CPU/sample" is the
CPU time a worker spent in one sample (its process time): when it stays put from 1 to 2 workers
while the speed-up falls short, the workers did not get a core each (a shared, loaded machine),
rather than doing more work per sample. The overhead is an empty task's round trip on the
LocalCluster (the one the campaign row ran on) against a real sample's wall time.
Targets (issue 11): overhead per task < 5% of a sample; 2 local workers >= 1.7x one.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import multiprocessing
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.campaign import load_config  # noqa: E402
from synth.campaign.run import plan  # noqa: E402
from synth.campaign.task import empty_task, load_design, run_sample  # noqa: E402


def _warm(payload) -> int:
    load_design(payload)
    return os.getpid()


def _timed(payload, draw, horizon: float):
    cpu = time.process_time()
    row = run_sample(payload, draw, horizon)
    return row, time.process_time() - cpu


def local(pl, horizon: float, workers: int) -> tuple[float, list]:
    tasks = [(pl.payloads[d.point], d) for d in pl.draws]
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        list(pool.map(_warm, [pl.payloads[0]] * (4 * workers)))
        t0 = time.perf_counter()
        rows = [f.result() for f in cf.as_completed([pool.submit(_timed, p, d, horizon) for p, d in tasks])]
        return time.perf_counter() - t0, rows


def cluster(client, pl, horizon: float, empty: bool = False) -> tuple[float, list]:
    """One timed campaign on ``client``'s LocalCluster (its workers already up and warm)."""
    from dask.distributed import as_completed
    # hash=False: a unique key per call. With the content's hash, this call's scatter raced the release
    # of the previous call's future for the same key, and the tasks were cancelled (lost dependencies).
    payload = client.scatter(pl.payloads[0], broadcast=True, hash=False)
    client.run(_warm, pl.payloads[0])     # returns a pid: the loaded design stays on the worker
    fn = empty_task if empty else _timed
    t0 = time.perf_counter()
    futs = [client.submit(fn, payload, d, horizon, pure=False) for d in pl.draws]
    rows = [f.result() for f in as_completed(futs)]
    return time.perf_counter() - t0, rows


def _burn(seconds: float) -> float:
    t0 = time.process_time()
    while time.process_time() - t0 < seconds:
        pass
    return time.process_time() - t0


def machine_ceiling(seconds: float = 2.0) -> float:
    """The speed-up of 2 processes over 1 on pure Python busy work (no I/O, no shared state):
    what this machine's cores allow any 2-worker run. A virtual machine whose 2 CPUs share one
    physical core shows about 1x here, and then no campaign can reach 1.7x on it."""
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        list(pool.map(_burn, [0.01, 0.01]))
        t0 = time.perf_counter()
        list(pool.map(_burn, [seconds]))
        one = time.perf_counter() - t0
        t0 = time.perf_counter()
        list(pool.map(_burn, [seconds, seconds]))
        two = time.perf_counter() - t0
    return 2 * one / two


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--samples", type=int, default=48)
    ap.add_argument("--horizon", type=float, default=0.5)
    ap.add_argument("--empty-tasks", type=int, default=200, help="empty tasks timed for the overhead")
    ap.add_argument("--ceiling-seconds", type=float, default=2.0,
                    help="busy work per process when measuring the machine's 2-process ceiling")
    args = ap.parse_args()
    cfg = replace(load_config(ROOT / "campaigns" / "paper_robustness.yaml"), horizon=args.horizon)
    pl = plan(ROOT / "specs" / "paper.yaml", cfg, samples=args.samples)
    print(f"paper example, {args.samples} samples of {args.horizon:g} s, C backend, {os.cpu_count()} cores "
          f"(load average {os.getloadavg()[0]:.1f})\n")
    ceiling = machine_ceiling(args.ceiling_seconds)
    print(f"machine ceiling: 2 processes of busy work run {ceiling:.2f}x one (the most any 2-worker row "
          "below can reach here)\n")
    runs = {}
    runs["local, 1 worker"] = local(pl, args.horizon, 1)
    runs["local, 2 workers"] = local(pl, args.horizon, 2)
    from dask.distributed import Client, LocalCluster
    # One cluster for the campaign row and the empty tasks: both time only after it is up.
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      silence_logs=40) as lc, Client(lc) as client:
        runs["LocalCluster, 2 workers"] = cluster(client, pl, args.horizon)
        report(args, pl, runs)
        n_empty = args.empty_tasks
        pl_empty = replace(pl, draws=tuple(pl.draws[i % len(pl.draws)] for i in range(n_empty)))
        wall, _ = cluster(client, pl_empty, args.horizon, empty=True)
    per_task = wall / n_empty * 2          # two workers share the tasks: the cost of one task
    sample_wall = sum(r.wall_time for r, _ in runs["local, 1 worker"][1]) / args.samples
    print(f"\nscheduling overhead per task (LocalCluster, {n_empty} empty tasks): {per_task * 1e3:.2f} ms; "
          f"a real sample: {sample_wall * 1e3:.0f} ms; overhead {per_task / sample_wall:.2%} (target < 5%)")


def report(args, pl, runs: dict) -> None:
    """The table of the campaign rows, checked against the 1-worker row's outcomes."""
    ref = sorted(r.outcome() for r, _ in runs["local, 1 worker"][1])
    print(f"{'run':<26} {'wall (s)':>9} {'samples/s':>10} {'speed-up':>9} {'efficiency':>11} "
          f"{'CPU/sample (ms)':>16} {'same table':>11}")
    base = args.samples / runs["local, 1 worker"][0]
    for name, (wall, rows) in runs.items():
        rate = args.samples / wall
        w = 1 if "1 worker" in name else 2
        same = sorted(r.outcome() for r, _ in rows) == ref
        cpu = sum(c for _, c in rows) / len(rows)
        print(f"{name:<26} {wall:>9.2f} {rate:>10.3f} {rate / base:>8.2f}x {rate / base / w:>10.0%} "
              f"{cpu * 1e3:>16.0f} {same!s:>11}")
    print(f"(load average {os.getloadavg()[0]:.1f} after these runs)")

if __name__ == "__main__":
    main()
