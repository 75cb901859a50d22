"""Benchmark of ``synth deploy-test``'s lock-step: wall per sample beside one DDS exchange.

Two figures, measured alternately in the same run (``--repeats`` times each; the median is the
figure):

* deploy-test: :func:`synth.nodes.deploy.deploy_test` in lock-step, its ``wall_per_sample``
  (the slowest node's sample loop over the samples: the step() of the agent, the plant's
  integration and the messages);
* one exchange: a ping-pong of the same processes' shape and nothing else, written here over
  the package's own ``<P>_node.h`` (the same message type and size, QoS, partition, sender
  filter and waits): a hub publishes one message to each of the N agents' topics and waits for
  every reply, N echo processes reply to each. Wall of K exchanges over K.
* ddsperf (Cyclone's own tool, where installed, as issue 25 measured it): ``ddsperf ping`` with
  N ``ddsperf pong`` processes, a ping upon receiving all pongs, of the same payload size; its
  exchanges per second (the median of its 1 s reports) give the wall of one exchange. It is
  leaner than the nodes' waits, so it is a floor rather than the anchor of the ratio.

Both run with deploy-test's loopback configuration (unicast on lo, multicast off). Lock-step
deploy-test is one exchange per sample (the plant's message relays the neighbours' filter
states), so the ratio is the cost of the computation and the bookkeeping around it; the
target is 1.3 or less. Wall time, not CPU: a DDS exchange is waits. On a loaded machine the
waits include waits for a core: the load average is printed beside the table.

Run:  .venv/bin/python benchmarks/deploy_exchange.py [--plant specs/paper.yaml] [--case case2]
      [--sample-period 4e-5] [--horizon 0.02] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from string import Template

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from synth.emit.build import compiler  # noqa: E402
from synth.emit.package import render  # noqa: E402
from synth.law.backstepping import derive  # noqa: E402
from synth.nodes.deploy import DDS_CONFIG, _run_ids, deploy_test  # noqa: E402
from synth.spec.model import as_design, load_spec  # noqa: E402

TARGET = 1.3

# The ping-pong, over the package's node API ($P: the prefix, a checked C identifier). Role
# (--state R): -1 the hub, i >= 0 the echo of agent i.
PINGPONG = Template(r"""
#define _POSIX_C_SOURCE 200809L
#include <stdio.h>
#include <string.h>
#include "${P}_node.h"

#define N_AGENTS $N
static const char *const agent_topics[N_AGENTS] = { $AGENT_TOPICS };
static const char *const plant_topics[N_AGENTS] = { $PLANT_TOPICS };

int main(int argc, char **argv)
{
    ${P}_node_args args;
    ${P}_msg msg, got;
    ${P}_inbox in[N_AGENTS];
    dds_entity_t participant, writers[N_AGENTS];
    dds_qos_t *qos;
    uint64_t k;
    int32_t i, role, n_io;
    int rc = 0;
    double start;
    if (${P}_node_parse(argc, argv, &args, argv[0]) != 0 || args.n_state != 1) {
        return 2;
    }
    role = (int32_t)args.state[0];
    participant = dds_create_participant((dds_domainid_t)args.domain, NULL, NULL);
    if (participant < 0) {
        return 3;
    }
    qos = ${P}_node_qos(&args);
    n_io = role < 0 ? N_AGENTS : 1;
    for (i = 0; i < n_io; ++i) {
        const int32_t a = role < 0 ? i : role;
        writers[i] = dds_create_writer(participant, ${P}_node_topic(participant,
                role < 0 ? plant_topics[a] : agent_topics[a]), qos, NULL);
        if (writers[i] < 0 || ${P}_inbox_open(&in[i], participant, ${P}_node_topic(participant,
                role < 0 ? agent_topics[a] : plant_topics[a]), qos, &args, a) != 0) {
            return 3;
        }
    }
    dds_delete_qos(qos);
    if (${P}_node_wait_matched(writers, n_io, 1, in, n_io, args.timeout) != 0) {
        fprintf(stderr, "%s: no peers within %g s\n", argv[0], args.timeout);
        return 3;
    }
    memset(&msg, 0, sizeof(msg));
    msg.run = args.run;
    start = ${P}_node_now();
    for (k = 0; k < args.samples && rc == 0; ++k) {
        if (role < 0) {
            for (i = 0; i < N_AGENTS && rc == 0; ++i) {
                msg.agent = i;
                msg.seq = k;
                rc = ${P}_node_publish(writers[i], &msg);
            }
            for (i = 0; i < N_AGENTS && rc == 0; ++i) {
                rc = ${P}_node_take_seq(&in[i], k + 1u, args.timeout, &got);
            }
        } else if (${P}_node_take_seq(&in[0], k, args.timeout, &got) != 0) {
            rc = -1;
        } else {
            msg.agent = role;
            msg.seq = k + 1u;
            rc = ${P}_node_publish(writers[0], &msg);
        }
    }
    if (role < 0) {
        printf("wall %a\n", ${P}_node_now() - start);
    }
    fflush(stdout);
    dds_sleepfor(DDS_MSECS(50));
    dds_delete(participant);
    return rc == 0 ? 0 : 3;
}
""")


def build_pingpong(folder: Path, law) -> Path:
    """The package's node files and the ping-pong over them, built in ``folder``."""
    P = law.design.name
    for name, text in render(law, "double", node="dds").files.items():
        if name.startswith(f"{P}_node"):
            (folder / name).write_text(text, encoding="utf-8")
    names = [a.name for a in law.design.agents]
    src = PINGPONG.substitute(P=P, N=len(names), AGENT_TOPICS=", ".join(f'"{P}_{a}"' for a in names),
                              PLANT_TOPICS=", ".join(f'"{P}_plant_{a}"' for a in names))
    (folder / "pingpong.c").write_text(src, encoding="utf-8")
    cc = compiler() or "cc"
    exe = folder / "pingpong"
    subprocess.run([cc, "-O2", "-std=c99", "-o", str(exe), "pingpong.c", f"{P}_node_common.c", "-lddsc", "-lm"],
                   cwd=folder, check=True, capture_output=True)
    return exe


def exchange(exe: Path, n_agents: int, samples: int, timeout: float = 120.0) -> float:
    """Seconds of wall per exchange: the hub's loop over ``samples`` exchanges."""
    domain, token = _run_ids()
    env = {**os.environ, "CYCLONEDDS_URI": DDS_CONFIG.format(maxp=n_agents + 10)}
    common = ["--domain", str(domain), "--run", token, "--samples", str(samples), "--period", "1",
              "--timeout", str(timeout)]
    echoes = [subprocess.Popen([str(exe), *common, "--state", str(i)], env=env, stdout=subprocess.DEVNULL)
              for i in range(n_agents)]
    try:
        hub = subprocess.run([str(exe), *common, "--state", "-1"], env=env, capture_output=True, text=True,
                             timeout=timeout * 3)
        for p in echoes:
            p.wait(timeout=timeout)
    finally:
        for p in echoes:
            if p.poll() is None:
                p.kill()
                p.wait()
    if hub.returncode != 0:
        raise SystemExit(f"the ping-pong hub failed ({hub.returncode}): {hub.stderr.strip()}")
    wall = next(float.fromhex(f.split()[1]) for f in hub.stdout.splitlines() if f.startswith("wall "))
    return wall / samples


MSG_BYTES = 4 + 4 + 8 + 8 + 8 + 8     # the message's fixed fields; then 8 bytes per value of v


def ddsperf_exchange(n_agents: int, payload: int, seconds: int) -> float | None:
    """Seconds of wall per exchange of ``ddsperf ping`` with ``n_agents`` pongs (None: no ddsperf,
    or ``seconds`` is 0)."""
    exe = shutil.which("ddsperf")
    if exe is None or seconds <= 0:
        return None
    domain, _token = _run_ids()
    env = {**os.environ, "CYCLONEDDS_URI": DDS_CONFIG.format(maxp=n_agents + 10)}
    pongs = [subprocess.Popen([exe, "-i", str(domain), "-D", str(seconds + 4), "pong", "waitset"], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for _ in range(n_agents)]
    try:
        time.sleep(1.0)
        ping = subprocess.run([exe, "-i", str(domain), "-D", str(seconds + 1), "ping", "size", str(payload),
                               "waitset"], env=env, capture_output=True, text=True, timeout=seconds + 60)
    finally:
        for p in pongs:
            p.kill()
            p.wait()
    # "[pid] 3.000  host:pid size 168 mean ... cnt 487": pongs of one peer in that second; the first
    # second is discovery, and a second with fewer than all peers' reports is partial
    per_time: dict[str, list[int]] = {}
    for m in re.finditer(r"^\[\d+\] (\d+\.\d+) +\S+ size \d+ .* cnt (\d+)$", ping.stdout, re.M):
        per_time.setdefault(m.group(1), []).append(int(m.group(2)))
    counts = [min(c) for t, c in sorted(per_time.items(), key=lambda kv: float(kv[0]))[1:] if len(c) == n_agents]
    return 1.0 / statistics.median(counts) if counts else None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plant", default=str(ROOT / "specs" / "paper.yaml"))
    ap.add_argument("--case", default="case2")
    ap.add_argument("--sample-period", type=float, default=4e-5)
    ap.add_argument("--horizon", type=float, default=0.02)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ddsperf-seconds", type=int, default=4, help="seconds of each ddsperf run (0: none)")
    a = ap.parse_args(argv)
    design = as_design(load_spec(a.plant), None)
    law = derive(design)
    header = render(law, "double", node="dds").files[f"{design.name}_node.h"]
    found = re.search(r"_MSG_V (\d+)", header)            # the payload the nodes are built with
    msg_v = int(found.group(1)) if found else 16
    samples = int(a.horizon / a.sample_period + 1e-9)
    rows = []
    with tempfile.TemporaryDirectory(prefix="synth-bench-dds-") as tmp:
        exe = build_pingpong(Path(tmp), law)
        for r in range(a.repeats):
            ex = exchange(exe, len(design.agents), samples)
            dep = deploy_test(design, a.case, a.sample_period, a.horizon, timeout=120.0).wall_per_sample
            perf = ddsperf_exchange(len(design.agents), MSG_BYTES + 8 * msg_v, a.ddsperf_seconds)
            rows.append((r + 1, dep, ex, perf, os.getloadavg()[0]))
            time.sleep(0.1)
    med_dep = statistics.median(r[1] for r in rows)
    med_ex = statistics.median(r[2] for r in rows)
    print(f"deploy-test lock-step vs one DDS exchange: {Path(a.plant).name} {a.case}, {len(design.agents)} nodes, "
          f"{samples} samples of {a.sample_period:g} s; load average {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} cores")
    print()
    perfs = [r[3] for r in rows if r[3] is not None]

    def us(v: float | None) -> str:
        return f"{v * 1e6:.1f}" if v is not None else "-"
    print("| repeat | deploy-test [us/sample] | one exchange [us] | ratio | ddsperf exchange [us] | load |")
    print("| --- | ---: | ---: | ---: | ---: | ---: |")
    for r, dep, ex, perf, load in rows:
        print(f"| {r} | {dep * 1e6:.1f} | {ex * 1e6:.1f} | {dep / ex:.2f} | {us(perf)} | {load:.2f} |")
    print(f"| median | {med_dep * 1e6:.1f} | {med_ex * 1e6:.1f} | {med_dep / med_ex:.2f} | "
          f"{us(statistics.median(perfs) if perfs else None)} | |")
    print()
    print(f"target: ratio <= {TARGET} ({'met' if med_dep / med_ex <= TARGET else 'not met'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
