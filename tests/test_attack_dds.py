"""DDS nodes take samples only from the run's expected writers, and a run never meets another.

A foreign publisher on `paper_plant_agent1` once steered agent 1 until its step reported
PERFORMANCE_VIOLATED, and two concurrent runs met on one domain 1 time in 199. Now each run has
its own partition (synth-<token>) and every sample carries the token and its sender's index:
here foreign writers publish plausible samples for every sample index on the topics agent 1
reads, (a) in the run's partition with another token, (b) in it with the right token but the
wrong sender, (c) with the right token and sender but from another run's partition. The run
agrees with the host bit for bit, and agent 1 counts what it dropped of (a) and (b)."""

from __future__ import annotations

import os
import secrets
import subprocess
from pathlib import Path

import pytest

from synth.cli import main
from synth.emit.build import compiler
from synth.nodes import deploy
from tests.test_dds_nodes import needs_dds

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"

FOREIGN = r"""
#include <stdlib.h>
#include <string.h>
#include "paper_node.h"

/* Publishes, every 2 ms until killed, sample k = 0, 1, 2, ... on the plant's topic to agent 1
 * (sender 0) and agent 3's topic (sender 2), with token FOREIGN_TOKEN and sender + FOREIGN_SHIFT. */
int main(int argc, char **argv)
{
    paper_node_args args;
    paper_msg msg;
    dds_entity_t participant, w_plant, w_nbr;
    dds_qos_t *qos;
    uint64_t k;
    int32_t m, shift = (int32_t)strtol(getenv("FOREIGN_SHIFT"), NULL, 10);
    if (paper_node_parse(argc, argv, &args, argv[0]) != 0) {
        return 2;
    }
    participant = dds_create_participant((dds_domainid_t)args.domain, NULL, NULL);
    qos = paper_node_qos(&args);
    w_plant = dds_create_writer(participant, paper_node_topic(participant, "paper_plant_agent1"), qos, NULL);
    w_nbr = dds_create_writer(participant, paper_node_topic(participant, "paper_agent3"), qos, NULL);
    dds_delete_qos(qos);
    if (participant < 0 || w_plant < 0 || w_nbr < 0) {
        return 3;
    }
    memset(&msg, 0, sizeof(msg));
    msg.run = (uint64_t)strtoull(getenv("FOREIGN_TOKEN"), NULL, 16);
    for (k = 0;; ++k) {
        msg.seq = k % 600u;
        for (m = 0; m < 16; ++m) {
            msg.v[m] = 1e3;
        }
        msg.agent = 0 + shift;
        (void)paper_node_publish(w_plant, &msg);
        msg.agent = 2 + shift;
        (void)paper_node_publish(w_nbr, &msg);
        dds_sleepfor(DDS_MSECS(2));
    }
}
"""


@needs_dds
@pytest.mark.slow
def test_foreign_writers_are_dropped_and_counted_and_another_runs_partition_never_meets(tmp_path, monkeypatch):
    pkg = tmp_path / "pkg"
    assert main(["--plant", str(PAPER), "--node", "dds", "--out", str(pkg)]) == 0
    (pkg / "foreign.c").write_text(FOREIGN)
    cc = compiler()
    assert cc is not None
    b = subprocess.run([cc, "-std=c99", "-o", "foreign", "foreign.c", "paper_node_common.c", "-lddsc"],
                       cwd=pkg, capture_output=True, text=True)
    assert b.returncode == 0, b.stderr
    domain, token, other = 17, secrets.token_hex(8), secrets.token_hex(8)
    monkeypatch.setattr(deploy, "_run_ids", lambda: (domain, token))
    env = {**os.environ, "CYCLONEDDS_URI": deploy.DDS_CONFIG.format(maxp=20)}
    wrong = f"{int(token, 16) ^ 1:016x}"
    foreign = [("a", token, wrong, 0), ("b", token, token, 1), ("c", other, token, 0)]
    procs = [subprocess.Popen([str(pkg / "foreign"), "--domain", str(domain), "--run", part, "--samples", "1",
                               "--period", "1"], env={**env, "FOREIGN_TOKEN": mark, "FOREIGN_SHIFT": str(shift)},
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for _name, part, mark, shift in foreign]
    try:
        r = deploy.deploy_test(PAPER, "case2", 4e-5, 0.02, timeout=120.0)
    finally:
        for p in procs:
            p.kill()
            p.wait()
    assert [p.returncode for p in procs] == [-9] * 3      # they ran all along
    assert r.agree and not r.silent, deploy.format_deploy(r)
    # lock-step agent 1 reads the plant's topic only (which relays agent 3's filter states); the
    # plant reads agent 3's topic, and drops what the foreign writer put there
    a1 = dict(r.agents[0].dropped)
    assert a1["paper_plant_agent1"] > 0 and "paper_agent3" not in a1, a1
    assert dict(r.plant_dropped)["paper_agent3"] > 0, r.plant_dropped
    text = deploy.format_deploy(r)
    assert "agent agent1 dropped" in text and "foreign writer on paper_plant_agent1" in text
    assert r.to_json()["dropped_foreign"] == r.dropped > 0


def test_deploy_test_does_not_exit_0_when_a_node_reported_no_status(monkeypatch, capsys):
    quiet = deploy.AgentAgreement(name="agent1", samples=0, max_du=float("inf"), max_rel_du=float("inf"),
                                  max_dstate=0.0, max_dx=0.0, status=None)
    fine = deploy.AgentAgreement(name="agent2", samples=50, max_du=0.0, max_rel_du=0.0, max_dstate=0.0,
                                 max_dx=0.0, status=0)
    result = deploy.DeployResult(design="paper", case="case2", sample_period=2e-3, horizon=0.1, samples=50,
                                 processes=3, free_run=True, wall_per_sample=1e-3, agents=(quiet, fine),
                                 host_failure=None)
    monkeypatch.setattr(deploy, "deploy_test", lambda *a, **k: result)
    code = main(["deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", "2e-3",
                 "--horizon", "0.1", "--free-run"])
    out = capsys.readouterr().out
    assert code == 1 and "no status from the node(s) of agent1" in out, out
    assert result.to_json()["agents"]["agent1"]["status"] is None
