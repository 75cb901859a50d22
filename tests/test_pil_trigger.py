"""`synth pil` of an event-triggered network (issue 28): the trigger runs on the target.

The harness calls each sender's generated ``<P>_<agent>_trigger()`` per out-edge before the
agents step, holds the filter states last sent and steps every agent with them; the host's
reference is the networked run deploy-test compares with (synth.nodes.deploy_trigger). Measured
on specs/paper_triggered.yaml, case2, Ts = 3.978e-5 s, 0.01 s (251 samples), double: every
edge sends 1 packet of 251 on the target and on the host, and |du| <= 8.9e-16 (3.1e-16 of the
peak: one ulp; libm is newlib's on the target, glibc's on the host, and the periodic
specs/paper.yaml gives 1.3e-15 in the same run). The bound below, 1e-12 of the peak |u|
(deploy-test's), catches a target
that steps with the neighbours' current values: that run differs by 0.018 in u (5.9e-3 of the
peak) and reports no packets.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from synth.pil import build as pil_build
from synth.pil import pil
from synth.pil.report import format_pil

SPEC = Path(__file__).resolve().parent.parent / "specs" / "paper_triggered.yaml"
TS = 3.978e-5
HORIZON = 0.01              # 251 samples: each edge's one packet after its start
U_REL_BOUND = 1e-12

pytestmark = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
    reason="arm-none-eabi-gcc or qemu-system-arm not on PATH; .ci/run installs both")


def _run(**kw):
    return pil(SPEC, TS, case="case2", precision="double", horizon=HORIZON, **kw)


@pytest.fixture(scope="module")
def triggered():
    return _run()


def test_the_target_triggers_as_the_host_packet_for_packet(triggered) -> None:
    c = triggered.block["pil"]["cases"]["case2"]
    a = c["agreement"]
    assert a["samples_compared"] == 251 and c["failure"] is None
    assert a["max_rel_u"] <= U_REL_BOUND, a["max_rel_u"]
    assert all(v[s]["rel"] <= U_REL_BOUND for v in a["agents"].values() for s in v
               if isinstance(v[s], dict) and s != "u"), a["agents"]
    edges = {e["edge"]: e for e in c["packets"]}
    assert set(edges) == {"agent3->agent1", "agent3->agent2", "agent2->agent4"}
    for e in edges.values():
        assert e["agree"] and e["sent"] == e["host_sent"] and e["asked"] == e["host_asked"] == 251, e
        assert 0 < e["sent"] < e["asked"], e             # a trigger that saves packets, not a periodic edge
    text = format_pil(triggered)
    assert "agent3->agent1     packets 1 of 251 on the target, 1 of 251 on the host" in text
    assert "DIFFER" not in text


def test_a_target_that_ignores_the_trigger_is_caught(monkeypatch, triggered) -> None:
    """The same run with the harness built without the trigger (every agent steps with its
    neighbours' current filter states): the comparison fails, in u and in the packets."""
    real = pil_build.build_image

    def untriggered(law, precision, folder, **kw):
        kw["trigger"] = None
        return real(law, precision, folder, **kw)

    monkeypatch.setattr("synth.pil.session.build_image", untriggered)
    c = _run().block["pil"]["cases"]["case2"]
    assert c["agreement"]["max_rel_u"] > 1e3 * U_REL_BOUND, c["agreement"]["max_rel_u"]
    assert not any(e["agree"] for e in c["packets"]), c["packets"]
    # the good run's figures, beside: what this test tells apart
    assert triggered.block["pil"]["cases"]["case2"]["agreement"]["max_rel_u"] <= U_REL_BOUND


def test_trigger_with_agents_on_the_host_is_refused_in_one_line() -> None:
    from synth.errors import SpecError
    with pytest.raises(SpecError, match=r"--agents does not combine with simulation.network.trigger"):
        _run(agents="agent1")


def test_float_on_the_target_counts_the_host_float_packets_into_summary_json(tmp_path: Path) -> None:
    """float: newlib's sinf/expf differ from glibc's by an ulp (tests/test_pil.py), so u agrees
    to test_pil's bound, not the bit; the trigger's decisions, on those values, are the host's
    (measured over 0.1 s, 2513 samples: 11 packets per edge on both, |du| 2.4e-6 of the peak)."""
    import json
    r = pil(SPEC, TS, case="case2", precision="float", horizon=HORIZON, out=tmp_path / "out")
    c = r.block["pil"]["cases"]["case2"]
    assert c["agreement"]["max_rel_u"] <= 1e-5, c["agreement"]["max_rel_u"]
    assert all(e["agree"] and e["sent"] == 1 for e in c["packets"]), c["packets"]
    written = json.loads((tmp_path / "out" / "summary.json").read_text())["pil"]["cases"]["case2"]["packets"]
    assert written == c["packets"]


def test_a_dynamic_trigger_with_a_dwell_and_leader_input_on_the_target(tmp_path: Path) -> None:
    """Girard's eta and the dwell live in the target's trigger state, the pinned agent takes the
    reference of each request: 140 packets of 300 on agent1->agent2, as on the host (and as
    deploy-test's nodes, tests/test_dds_nodes.py); |du| 7.1e-15 (1.2e-17 of the peak)."""
    root = Path(__file__).resolve().parent
    text = (root / "data" / "compose_small.yaml").read_text().replace("leader: sin(t)\n", "leader: input\n")
    spec = tmp_path / "dyn.yaml"
    spec.write_text(text.replace("  horizon: 0.5\n", "  horizon: 0.5\n  reference: sin(t)\n  network: {trigger: "
                                 "{rule: dynamic, sigma: 0.05, floor: 1.0e-4, beta: 5, eta0: 0.001, dwell: 0.002}}\n"))
    c = pil(spec, 1e-3, case="nominal", precision="double", horizon=0.3).block["pil"]["cases"]["nominal"]
    assert c["agreement"]["max_rel_u"] <= U_REL_BOUND, c["agreement"]
    (p,) = c["packets"]
    assert p["edge"] == "agent1->agent2" and p["agree"] and p["sent"] == 140 and p["asked"] == 300, p


def test_the_reply_ends_with_each_edges_packets_and_asked() -> None:
    from synth.pil.protocol import decode_reply
    agent = "0 7 " + " ".join(["3f800000"] * (1 + 2 + 1 + 3))       # n = 2, d_max = 1: u yhat th chi zf zt
    r = decode_reply("float", f"R {agent} {agent} 3 10 10 10", 2, 2, 1, n_edges=2)
    assert r.packets.tolist() == [[3, 10], [10, 10]] and r.u.tolist() == [1.0, 1.0]
    with pytest.raises(ValueError, match="malformed"):
        decode_reply("float", f"R {agent} {agent} 3 10", 2, 2, 1, n_edges=2)
    assert decode_reply("float", f"R {agent} {agent}", 2, 2, 1).packets.shape == (0, 2)
