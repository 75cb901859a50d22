"""`synth pil` (issue 10): every agent's step() on an emulated Cortex-M4F (QEMU mps2-an386),
in lock step with the host's plants, compared with the host build of the same precision.

Agreement bound. The float PIL run is not bit-identical with the host float run, and should
not be expected to be: the generated code has no fused multiply-add on either side
(-std=c99 keeps -ffp-contract=off; the Cortex-M4 code uses only the unfused vmla/vmls), but
sinf, cosf, expf and logf come from newlib on the target and from glibc on the host, and
the two differ by one ulp on roughly 7-10 % of arguments (measured over 20000 points in
[-10, 10]). Those single-ulp differences enter the loop through u and are carried by the
states. Measured on the paper's case1 at Ts = 2e-5 s over 1000 samples (0.02 s): the
largest |u_PIL - u_host| relative to the host's peak |u| is 2.4e-7 (two float ulps), the
largest relative state difference 4e-8. The bounds below (1e-5 for u, 1e-6 for the states)
leave a factor of about 40 for other compiler versions and still catch a real defect (a
wrong argument order or a truncated real gives differences of order 1).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from synth.cli import main
from synth.errors import SynthError
from synth.pil import pil
from synth.pil.protocol import decode_reply, encode_sample
from synth.pil.run import PilTargetError

SPEC = Path(__file__).resolve().parent.parent / "specs" / "paper.yaml"
#: specs/paper.yaml with ``leader: input`` and ``simulation.reference: sin(t)``: the same law
INPUT_SPEC = Path(__file__).resolve().parent / "data" / "paper_input.yaml"
TS = 2e-5
U_REL_BOUND = 1e-5
STATE_REL_BOUND = 1e-6

needs_tools = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
    reason="arm-none-eabi-gcc (Debian: gcc-arm-none-eabi) or qemu-system-arm (Debian: qemu-system-arm) "
           "not on PATH; .ci/run installs both")


def _qemu_children(parent: int | None = None) -> list[int]:
    """The pids of this process's (or ``parent``'s) children that are, or were as zombies, QEMU."""
    me, found = os.getpid() if parent is None else parent, []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        name = stat[stat.index("(") + 1:stat.rindex(")")]
        ppid = int(stat[stat.rindex(")") + 2:].split()[1])
        if ppid == me and name.startswith("qemu-system"):
            found.append(int(d.name))
    return found


# ----------------------------------------------------------------------------- protocol

def test_protocol_carries_the_exact_bits() -> None:
    vals = np.array([0.1, -0.0, 1e-40, 3.4e38, -2.5, np.float32(1) / 3])
    for precision, real in (("float", np.float32), ("double", np.float64)):
        x = vals[:4].reshape(2, 2)
        line = encode_sample(precision, 0.5, 2e-5, x, -x, np.array([[1.0], [2.0]]), np.array([3.0, 4.0]))
        fields = line.decode().split()
        assert fields[0] == "S" and len(fields) == 1 + 2 + 2 * 6
        width = 8 if precision == "float" else 16
        assert all(len(f) == width for f in fields[1:])
        # a reply in the target's format, built from the same bit patterns
        # (u, yhat, theta_hat, chi, zeta_filter, zeta_track) = (x1, yhat, theta_hat, chi, x2, t)
        body = []
        for i in range(2):
            x1, x2, yh1, yh2, th, chi = fields[3 + 6 * i:3 + 6 * i + 6]
            body.append(f"0 40 {x1} {yh1} {yh2} {th} {chi} {x2} {fields[1]}")
        r = decode_reply(precision, "R " + " ".join(body), 2, 2, 1)
        assert r.u.tolist() == [float(real(v)) for v in (vals[0], vals[2])]
        assert r.yhat.tolist() == [[float(-real(v)) for v in x[i]] for i in range(2)]
        assert np.signbit(r.zeta_filter[0]) and r.zeta_filter[0] == 0.0   # -0.0 survives as -0.0
        assert r.zeta_track.tolist() == [0.5, 0.5]
        assert r.chi.tolist() == [3.0, 4.0] and r.ticks.tolist() == [40, 40]
    with pytest.raises(ValueError):
        decode_reply("float", "R 0 1 2", 2, 2, 1)


def test_the_reference_travels_after_dt_and_only_with_leader_input() -> None:
    x, th, chi = np.array([[1.0, -2.0]]), np.array([[0.5]]), np.array([0.25])
    plain = encode_sample("float", 0.5, 0.25, x, -x, th, chi)
    # the expression-leader line as it always was: t dt x yhat theta_hat chi
    assert plain == (b"S 3f000000 3e800000 3f800000 c0000000 bf800000 40000000 3f000000 3e800000\n")
    y0 = np.array([np.sin(0.5), np.cos(0.5), -np.sin(0.5)])
    with_y0 = encode_sample("float", 0.5, 0.25, x, -x, th, chi, y0).decode().split()
    assert with_y0[:3] + with_y0[6:] == plain.decode().split()
    assert [np.uint32(int(f, 16)).view(np.float32) for f in with_y0[3:6]] == [np.float32(v) for v in y0]
    # the harness: the pinned agent (agent3) gets y0, the others keep their signature
    from synth.law.backstepping import derive
    from synth.pil.build import render_harness
    from synth.spec.model import as_design
    expr = render_harness(derive(as_design(SPEC, 2)), "float")["pil_main.c"]
    main_c = render_harness(derive(as_design(INPUT_SPEC, 2)), "float")["pil_main.c"]
    assert "y0" not in expr and '"READY 2 4 8\\n"' in expr
    assert '"READY 2 4 8 3\\n"' in main_c and "paper_input_agent3_step(t, dt, y0, x[2], NULL," in main_c
    assert main_c.count("y0, x[") == 1 and "steps[3](t, dt, x[3], y_nbr," in main_c


# ----------------------------------------------------------------------------- the target

@needs_tools
@pytest.mark.slow
def test_pil_cli_matches_the_host_float_run(tmp_path: Path) -> None:
    out = tmp_path / "pil"
    rc = main(["pil", "--plant", str(SPEC), "--case", "case1", "--sample-period", str(TS), "--horizon", "0.02",
               "--out", str(out), "--quiet"])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert (out / "case1_pil_u.png").stat().st_size > 10000 and (out / "case1.npz").exists()
    block = summary["pil"]
    assert block["precision"] == "float" and block["sample_period"] == TS
    c = block["cases"]["case1"]
    a = c["agreement"]
    assert c["failure"] is None and a["samples_compared"] == 1000
    for name, v in a["agents"].items():
        assert v["on_target"]
        assert v["u"]["rel"] <= U_REL_BOUND, (name, v["u"])
        for sig, d in v.items():
            if isinstance(d, dict) and sig != "u":
                assert d["rel"] <= STATE_REL_BOUND, (name, sig, d)
        f = c["worst_funnel_ratio"][name]
        assert 0 < f["zeta_filter"] < 1 and 0 < f["zeta_track"] < 1
        cost = c["instructions_per_step"][name]
        # One RK4 step: four filter and control evaluations with expf/logf/sinf: thousands of
        # instructions; SysTick resolves 40.
        assert 1000 < cost["min"] <= cost["median"] <= cost["max"] < 100000
        assert cost["min"] % 40 == 0
    assert not _qemu_children()


@needs_tools
@pytest.mark.slow
def test_leader_input_matches_the_host_and_the_expression_leader() -> None:
    # leader: input on the target: each sample carries y0 = (sin t, cos t, -sin t) from
    # simulation.reference, as the host build is fed. Measured over these 1000 samples (float):
    # u within 3.8e-7 of the host's peak |u| (the expression leader's figure), and the PIL run
    # of specs/paper.yaml (sinf(t) on the target) within 1.2e-7 in u (1.2e-8 of the peak) and
    # 2.8e-12 in x. A y0 lost or misplaced on the way is an error of order 1 in agent3's u.
    ri = pil(INPUT_SPEC, TS, case="case1", horizon=0.02)
    c = ri.block["pil"]["cases"]["case1"]
    a = c["agreement"]
    assert c["failure"] is None and a["samples_compared"] == 1000
    for name, v in a["agents"].items():
        assert v["u"]["rel"] <= U_REL_BOUND, (name, v["u"])
        for sig, d in v.items():
            if isinstance(d, dict) and sig != "u":
                assert d["rel"] <= STATE_REL_BOUND, (name, sig, d)
    assert 1000 < c["instructions_per_step"]["agent3"]["min"]
    re_ = pil(SPEC, TS, case="case1", horizon=0.02)
    ti, te = ri.pil.cases[0].trajectory, re_.pil.cases[0].trajectory
    ui, ue = ti["u"][ti.on_grid], te["u"][te.on_grid]
    assert ui.shape == ue.shape == (1001, 4)          # the grid: t = 0, Ts, ..., 0.02
    assert np.max(np.abs(ui - ue)) <= 1e-6 * np.max(np.abs(ue)), np.max(np.abs(ui - ue))
    assert np.max(np.abs(ti["x"][ti.on_grid] - te["x"][te.on_grid])) <= 1e-9
    assert not _qemu_children()


@needs_tools
@pytest.mark.slow
def test_agents_left_on_the_host_follow_the_host_exactly() -> None:
    # Nobody hears agent1, so with only agent1 on the target agents 2..4 must be bit-identical.
    r = pil(SPEC, TS, case="case1", horizon=0.002, agents="agent1")
    c = r.block["pil"]["cases"]["case1"]
    assert list(c["instructions_per_step"]) == ["agent1"]
    ag = c["agreement"]["agents"]
    assert ag["agent1"]["on_target"] and not ag["agent2"]["on_target"]
    assert all(ag[n]["bit_identical"] for n in ("agent2", "agent3", "agent4"))
    with pytest.raises(SynthError, match="--agents"):
        pil(SPEC, TS, case="case1", horizon=0.002, agents="agent9")


@needs_tools
def test_a_non_ok_status_is_reported_like_a_host_failure() -> None:
    # Ts = 0.05 s is far too long for this loop: the host build and the target both stop
    # at the same sample, same agent, same status.
    r = pil(SPEC, 0.05, case="case1", horizon=1.0)
    fp, fh = r.pil.cases[0].failure, r.host.cases[0].failure
    assert fp is not None and fh is not None
    assert (fp.kind, fp.agent, fp.time) == (fh.kind, fh.agent, fh.time)
    # with the proof's filter agent1's law overflows first (printed form: agent4 left its funnel)
    assert (fp.kind, fp.agent, fp.time) == ("backend", "agent1", pytest.approx(0.15))
    assert r.pil.exit_status != 0
    assert not _qemu_children()


@needs_tools
def test_a_hard_fault_is_reported_not_hung() -> None:
    with pytest.raises(PilTargetError, match=r"hard fault at sample 5 \(t = 0\.0001 s\).*last status: ok at t = 8e-05"):
        pil(SPEC, TS, case="case1", horizon=0.002, fault_at=5, timeout=60.0)   # a fault answers at once
    assert not _qemu_children()


@pytest.mark.slow
@needs_tools
def test_a_hung_target_is_detected_by_the_timeout() -> None:
    # The one sample before the hang must answer within the timeout on a loaded machine too: one
    # exchange costs microseconds of QEMU, so 15 s is generous (the test then waits that long for
    # the hang to be declared; it waited 60 s behind three samples).
    with pytest.raises(PilTargetError, match=r"stopped answering at sample 1 .*within 15 s.*last status: ok"):
        pil(SPEC, TS, case="case1", horizon=0.002, hang_at=1, timeout=15.0)
    assert not _qemu_children()


def test_missing_tools_name_the_debian_package(monkeypatch, capsys, tmp_path: Path) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))           # neither the cross compiler nor QEMU
    rc = main(["pil", "--plant", str(SPEC), "--case", "case1", "--sample-period", "2e-5", "--horizon", "0.002",
               "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err
    assert "arm-none-eabi-gcc" in err and "apt-get install gcc-arm-none-eabi" in err
    assert not (tmp_path / "o").exists()


@needs_tools
def test_the_harness_serves_a_spec_without_edges(tmp_path: Path) -> None:
    # One pinned agent, no neighbours (no y_nbr, no copy of the network's states), d = 2.
    from synth.law.backstepping import derive
    from synth.pil.build import build_image
    from synth.pil.run import PilTarget
    from synth.simulate.adapters.c_runtime import CBackend
    from synth.spec.model import as_design
    law = derive(as_design(SPEC.parent / "bench_chain.yaml", 2))
    image = build_image(law, "float", tmp_path)
    yh, th, chi = np.array([[0.0, 1.0]]), np.array([[0.2, -0.1]]), np.array([0.1])
    x = yh + 0.005
    with PilTarget(image, timeout=60.0) as target:
        r = target.step(0.0, TS, x, yh, th, chi)
    h = CBackend(law, precision="float").step_network(0.0, TS, x, yh, th, chi)
    assert r.status.tolist() == [0] and int(h[0][0]) == 0
    assert r.ticks[0] > 0
    np.testing.assert_allclose(r.u, h[1], rtol=1e-5)
    np.testing.assert_allclose(r.theta_hat, h[3], rtol=1e-5, atol=1e-12)
    assert not _qemu_children()


@needs_tools
@pytest.mark.skipif(not (Path(sys.executable).parent / "synth").exists(), reason="no synth console script")
@pytest.mark.slow
def test_sigint_ends_qemu_too(tmp_path: Path) -> None:
    # SIGINT to synth alone (QEMU does not get it, as when synth runs under another
    # supervisor): synth must end its QEMU child itself, exit 130 with one line.
    proc = subprocess.Popen([str(Path(sys.executable).parent / "synth"), "pil", "--plant", str(SPEC),
                             "--case", "case1", "--sample-period", str(TS), "--horizon", "5",
                             "--out", str(tmp_path / "o"), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        qemu: list[int] = []
        deadline = time.monotonic() + 120
        while not qemu and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            qemu = _qemu_children(proc.pid)
        assert qemu, "QEMU never started"
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130 and err == "synth: interrupted\n", (proc.returncode, err)
    for pid in qemu:
        assert not Path(f"/proc/{pid}").exists(), f"QEMU {pid} outlived synth"
    assert not (tmp_path / "o").exists()
