"""`synth pil` builds in a folder of the temporary directory. SIGKILL or SIGTERM during a run once
left that folder behind for good (about 200 KB each); the next run now removes the folders of
runs that have ended, and only those (synth/pil/scratch.py)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from synth.cli import main
from synth.pil.scratch import LOCK, PREFIX, build_folder, clean_stale

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "paper.yaml"
SCRIPT = Path(sys.executable).parent / "synth"
SCRATCH = ROOT / "synth" / "pil" / "scratch.py"
DEADLINE = 120.0

needs_tools = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
    reason="arm-none-eabi-gcc or qemu-system-arm not on PATH; .ci/run installs both")


def _holder(base: Path) -> tuple[subprocess.Popen, Path]:
    """A process inside build_folder() in ``base``, and its folder."""
    # scratch.py alone (it needs only the standard library): importing the synth package would
    # cost seconds of CasADi and NumPy start-up on a loaded machine.
    code = ("import importlib.util, sys, tempfile, time\n"
            f"tempfile.tempdir = {str(base)!r}\n"
            f"spec = importlib.util.spec_from_file_location('scratch', {str(SCRATCH)!r})\n"
            "scratch = importlib.util.module_from_spec(spec)\n"
            "spec.loader.exec_module(scratch)\n"
            "with scratch.build_folder() as f:\n"
            "    print(f, flush=True)\n"
            "    time.sleep(600)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline().strip() if proc.stdout else ""    # blocks until it is inside
    assert line, "the holder ended before it made its folder"
    return proc, Path(line)


def _end(proc: subprocess.Popen, sig: int) -> None:
    proc.send_signal(sig)
    proc.wait(timeout=DEADLINE)
    if proc.stdout:
        proc.stdout.close()


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_the_folder_of_a_killed_run_is_removed_and_a_live_one_kept(tmp_path: Path, sig: int) -> None:
    live, live_dir = _holder(tmp_path)
    dead, dead_dir = _holder(tmp_path)
    try:
        (dead_dir / "pil.elf").write_bytes(b"x" * 1000)
        _end(dead, sig)
        assert dead_dir.is_dir() and (dead_dir / LOCK).exists()      # what a killed run leaves
        assert clean_stale(tmp_path) == [dead_dir]
        assert not dead_dir.exists() and live_dir.is_dir()
        assert clean_stale(tmp_path) == []
    finally:
        _end(live, signal.SIGKILL)
    assert clean_stale(tmp_path) == [live_dir]


def test_folders_that_are_not_a_runs_are_never_touched(tmp_path: Path) -> None:
    plain = tmp_path / f"{PREFIX}plain"                # another program's, or an older synth's
    plain.mkdir()
    (plain / "keep").write_text("x")
    target = tmp_path / "elsewhere"                   # a link to a folder with a free lock file
    target.mkdir()
    (target / LOCK).write_text("")
    (tmp_path / f"{PREFIX}link").symlink_to(target)
    (tmp_path / f"{PREFIX}file").write_text("x")
    assert clean_stale(tmp_path) == []
    assert (plain / "keep").exists() and (target / LOCK).exists() and (tmp_path / f"{PREFIX}file").exists()


def test_build_folder_removes_its_own_folder(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with build_folder() as folder:
        assert folder.parent == tmp_path and sorted(p.name for p in folder.iterdir()) == [LOCK]
    assert list(tmp_path.iterdir()) == []


def _qemu_child(pid: int) -> bool:
    for d in Path("/proc").iterdir():
        try:
            stat = (d / "stat").read_text() if d.name.isdigit() else ""
        except OSError:
            continue
        if stat and "qemu-system" in stat[:stat.rindex(")")] and int(stat[stat.rindex(")") + 2:].split()[1]) == pid:
            return True
    return False


@pytest.mark.slow
@needs_tools
@pytest.mark.skipif(not SCRIPT.exists(), reason="no synth console script")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_the_next_pil_run_removes_what_a_killed_one_left(tmp_path: Path, monkeypatch, sig: int) -> None:
    base = tmp_path / "tmp"
    base.mkdir()
    proc = subprocess.Popen([str(SCRIPT), "pil", "--plant", str(SPEC), "--case", "case1", "--sample-period",
                             "2e-5", "--horizon", "5", "--quiet"], cwd=tmp_path,
                            env={**os.environ, "TMPDIR": str(base)},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + DEADLINE
        while not _qemu_child(proc.pid) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert _qemu_child(proc.pid), "QEMU never started"
        proc.send_signal(sig)
        proc.wait(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    left = [p for p in base.iterdir() if p.name.startswith(PREFIX)]
    assert len(left) == 1 and (left[0] / "pil.elf").exists()           # what the killed run left
    monkeypatch.setattr(tempfile, "tempdir", str(base))
    assert main(["pil", "--plant", str(SPEC), "--case", "case1", "--sample-period", "2e-5", "--horizon", "0.002",
                 "--quiet"]) == 0
    assert list(base.iterdir()) == []


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="reads /proc")
def test_a_silent_qemu_wrapper_leaves_no_process(tmp_path, monkeypatch):
    """A qemu-system-arm that is a script starting the real emulator: the boot timeout killed
    the script and left its child running for good (the attack replay's only orphan)."""
    from types import SimpleNamespace

    from synth.pil.run import PilTarget, PilTargetError

    fake = tmp_path / "bin" / "qemu-system-arm"
    fake.parent.mkdir()
    fake.write_text("#!/bin/sh\nsleep 1000 &\necho $! > child.pid\nwait\n")
    fake.chmod(0o755)
    monkeypatch.setenv("PATH", f"{fake.parent}{os.pathsep}{os.environ['PATH']}")
    elf = tmp_path / "image.elf"
    elf.write_bytes(b"")
    image = SimpleNamespace(elf=elf, n=2, n_agents=1, precision="double", y0_len=0)
    with pytest.raises(PilTargetError):
        PilTarget(image, boot_timeout=2.0)   # type: ignore[arg-type]
    deadline = time.monotonic() + 60
    while not (tmp_path / "child.pid").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    child = int((tmp_path / "child.pid").read_text())

    def alive() -> bool:
        try:
            return Path(f"/proc/{child}/stat").read_text().split(")")[-1].split()[0] != "Z"
        except OSError:
            return False
    while alive() and time.monotonic() < deadline:
        time.sleep(0.1)
    if alive():
        os.kill(child, signal.SIGKILL)
        pytest.fail("the wrapper's child outlived the PIL target")
