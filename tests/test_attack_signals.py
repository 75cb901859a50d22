"""After SIGTERM, SIGINT or SIGKILL of any process of a deploy-test run (synth itself, the plant,
a node), no process of the run is left and no synth-deploy-* folder stays in TMPDIR. SIGTERM (what
timeout, CI and systemd send) once killed synth alone: the plant and the nodes ran to their end
and the 5.6 MB folder stayed for good."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.test_dds_nodes import needs_dds

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
SYNTH = [sys.executable, "-c", "import sys, synth_launcher; sys.exit(synth_launcher.main())"]
DEADLINE = 120.0


def _run_processes(base: Path) -> dict[int, bytes]:
    """pid -> argv[0] of every process whose command line names a folder in ``base``."""
    found = {}
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            argv = (d / "cmdline").read_bytes()
            stat = (d / "stat").read_text()
        except OSError:
            continue
        if str(base).encode() in argv and stat.rsplit(")", 1)[1].split()[0] != "Z":
            found[int(d.name)] = argv.split(b"\0")[0]
    return found


def _wait_for(cond, deadline: float):
    end = time.monotonic() + deadline
    while time.monotonic() < end:
        value = cond()
        if value:
            return value
        time.sleep(0.05)
    return cond()


PROGRAMS = ("plant", "agent1_node", "agent2_node", "agent3_node", "agent4_node")


def _started(base: Path) -> dict[str, int] | None:
    """program -> pid once the plant and the four nodes run (the build's compilers match too)."""
    by_name = {Path(a.decode()).name.removeprefix("paper_"): p for p, a in _run_processes(base).items()}
    return by_name if all(n in by_name for n in PROGRAMS) else None


def _leftovers(base: Path) -> list[str]:
    return sorted(p.name for p in base.iterdir() if p.name.startswith("synth-deploy-"))


@needs_dds
@pytest.mark.slow
# Three cases (each run builds the nodes: 11 s idle, 25 s under load). SIGINT of synth, SIGTERM of
# the plant and SIGKILL of a node passed too when this was written (the parameters below take
# them); Ctrl-C of synth is also test_dds_nodes.py's.
@pytest.mark.parametrize("target,sig", [("synth", signal.SIGTERM), ("synth", signal.SIGKILL),
                                        ("agent2", signal.SIGINT)])
def test_a_signal_to_any_process_of_a_run_leaves_no_process_and_no_folder(tmp_path, target, sig):
    base = tmp_path / "tmp"
    base.mkdir()
    env = {**os.environ, "TMPDIR": str(base)}
    proc = subprocess.Popen([*SYNTH, "deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period",
                             "2e-3", "--horizon", "19", "--free-run"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        running = _wait_for(lambda: _started(base), 300.0)
        assert running, ("the run's processes never started", proc.poll(), _run_processes(base))
        if target == "synth":
            proc.send_signal(sig)
        else:
            os.kill(running["plant" if target == "plant" else f"{target}_node"], sig)
        _out, err = proc.communicate(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if target == "synth" and sig != signal.SIGKILL:
        assert proc.returncode == 128 + sig, err
        assert len(err.strip().splitlines()) == 1, err
    elif target != "synth":
        assert proc.returncode == 2 and "process exited with status" in err, err
    assert _wait_for(lambda: not _run_processes(base), DEADLINE), _run_processes(base)
    assert _wait_for(lambda: not _leftovers(base), DEADLINE), _leftovers(base)
