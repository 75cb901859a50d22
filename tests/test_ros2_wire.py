"""`--ros2`: the DDS nodes speak as ROS 2 nodes over rmw_cyclonedds would (issue 26, item 2).

A subscriber written as a ROS 2 node's DDS layer would be (the PyPI `cyclonedds` package: topic
rt/<namespace>/<agent>/state, type <name>_msgs::msg::dds_::Sample_, XCDR1 only, the default
partition) decodes every u the nodes publish during `deploy-test --ros2`, equal to the node's
own log, which agrees with the host bit for bit. Bad input is one line, exit 2.
"""

# no `from __future__ import annotations`: the IDL types are read off evaluated annotations
import secrets
from dataclasses import dataclass
from pathlib import Path

import pytest

from synth.cli import main
from synth.nodes import deploy
from tests.test_dds_nodes import needs_dds

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
INPUT = ROOT / "tests" / "data" / "paper_input.yaml"
NS = "synth_test"


def _sample_type():
    from cyclonedds.idl import IdlStruct
    from cyclonedds.idl.annotations import final
    from cyclonedds.idl.types import array, float64, int32, uint64

    @dataclass
    @final
    class Sample(IdlStruct, typename="paper_msgs::msg::dds_::Sample_"):
        agent: int32
        status: int32
        seq: uint64
        run: uint64
        t: float64
        stamp: float64
        v: array[float64, 16]
    return Sample


@needs_dds
@pytest.mark.slow
def test_a_ros2_subscriber_decodes_every_nodes_u_equal_to_the_host(tmp_path, monkeypatch):
    pytest.importorskip("cyclonedds")
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
    domain, token = secrets.choice(range(200, 231)), secrets.token_hex(8)
    monkeypatch.setattr(deploy, "_run_ids", lambda: (domain, token))
    monkeypatch.setenv("CYCLONEDDS_URI", deploy.DDS_CONFIG.format(maxp=20))
    Sample = _sample_type()
    dp = DomainParticipant(domain)
    qos = Qos(Policy.Reliability.Reliable(duration(seconds=10)), Policy.History.KeepAll,
              Policy.DataRepresentation(use_cdrv0_representation=True, use_xcdrv2_representation=False))
    names = ("agent1", "agent2", "agent3", "agent4")
    readers = {a: DataReader(dp, Topic(dp, f"rt/{NS}/{a}/state", Sample), qos=qos) for a in names}
    out = tmp_path / "dep"
    K = 50
    r = deploy.deploy_test(PAPER, "case2", 4e-5, K * 4e-5, out=out, timeout=120.0, ros2=True, ros2_namespace=NS,
                           listeners=1)
    assert r.agree and all(a.max_du == 0.0 and a.samples == K for a in r.agents), deploy.format_deploy(r)
    for i, a in enumerate(names):
        got = [s for s in readers[a].take(N=10 * K) if s.run == int(token, 16)]
        assert {s.agent for s in got} == {i}
        u_wire = {s.seq - 1: s.v[2] for s in got if s.seq >= 1}      # n = 2: v[n] is u of sample seq - 1
        logged = [line.split() for line in (out / f"{a}_out.log").read_text().splitlines()]
        u_node = {int(f[0]): float.fromhex(f[2]) for f in logged if f and f[0].isdigit()}
        assert sorted(u_wire) == list(range(K)), (a, sorted(u_wire)[:5])
        assert u_wire == u_node, a                  # the bits the node logged, which are the host's


def test_ros2_package_and_names_in_the_generated_files(tmp_path):
    from synth.emit import render
    from synth.law.backstepping import derive
    from synth.spec.model import as_design, load_spec
    law = derive(as_design(load_spec(PAPER), None))
    files = render(law, node="dds", ros2="robots").files
    assert "int32 agent\nint32 status\nuint64 seq\nuint64 run\nfloat64 t\nfloat64 stamp\nfloat64[16] v\n" in \
        files["paper_msgs/msg/Sample.msg"]
    assert "<name>paper_msgs</name>" in files["paper_msgs/package.xml"]
    assert '"rt/robots/agent1/plant", "rt/robots/agent3/state"' in files["paper_agent1_node.c"]
    common = files["paper_node_common.c"]
    assert '"paper_msgs::msg::dds_::Sample_"' in common and "DDS_DATA_REPRESENTATION_XCDR1" in common
    assert "dds_qset_partition1" not in common
    plain = render(law, node="dds").files
    assert not any(name.startswith("paper_msgs/") for name in plain)
    assert '"paper::msg"' in plain["paper_node_common.c"] and "dds_qset_partition1" in plain["paper_node_common.c"]


@pytest.mark.parametrize(("args", "words"), [
    (["--plant", str(PAPER), "--node", "dds", "--ros2", "--ros2-namespace", "bad-name"], "--ros2-namespace"),
    (["--plant", str(PAPER), "--node", "dds", "--ros2-namespace", "two__underscores"], "--ros2-namespace"),
    (["--plant", str(PAPER), "--ros2"], "--node dds"),
    (["--plant", str(INPUT), "--node", "dds", "--ros2"], "reference topic"),
    (["deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", "4e-5", "--horizon", "0.02",
      "--ros2", "--ros2-namespace", "9lives"], "--ros2-namespace"),
])
def test_ros2_refusals_are_one_line_exit_2(args, words, tmp_path, capsys):
    code = main([*args, *(["--out", str(tmp_path / "o")] if args[0] == "--plant" else [])])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and words in err[0], err
    assert not (tmp_path / "o").exists()


def test_the_message_grows_to_carry_x_and_every_in_neighbours_filter_states():
    """Lock-step relays the in-neighbours' filter states in the plant's message: n (1 + in-degree)
    values (a 9-agent star whose hub hears 8 agents, order 2: 18), never fewer than 16."""
    from types import SimpleNamespace

    from synth.emit.nodes import MSG_V, message_length
    star = SimpleNamespace(n=2, agents=[SimpleNamespace(neighbors=tuple(range(1, 9)))]
                           + [SimpleNamespace(neighbors=(0,)) for _ in range(8)])
    assert message_length(star) == 18
    assert message_length(SimpleNamespace(n=2, agents=[SimpleNamespace(neighbors=(1,))])) == MSG_V == 16
    assert message_length(SimpleNamespace(n=15, agents=[SimpleNamespace(neighbors=())])) == 16
    # a reply carries a send flag per out-edge (the event trigger): a hub heard by 15 agents, n + 1 + 15
    fan = SimpleNamespace(n=2, agents=[SimpleNamespace(neighbors=())] + [SimpleNamespace(neighbors=(0,))] * 15)
    assert message_length(fan) == 18
