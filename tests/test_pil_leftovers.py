"""`synth pil` builds in a folder of the temporary directory and runs QEMU in a process group of
its own. SIGKILL during a run once left that folder behind for good (about 200 KB each), until the
next run; each run now has a watchdog (synth/watchdog.py) that kills QEMU and removes the folder as
soon as synth dies, and the next run still removes the folders of runs whose watchdog died too, and
only those (synth/pil/scratch.py): a live concurrent run's folder is never touched."""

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

from synth.pil.scratch import LOCK, PREFIX, build_folder, clean_stale

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "specs" / "paper.yaml"
SCRIPT = Path(sys.executable).parent / "synth"
SCRATCH = ROOT / "synth" / "pil" / "scratch.py"
DEADLINE = 120.0

needs_tools = pytest.mark.skipif(
    shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
    reason="arm-none-eabi-gcc or qemu-system-arm not on PATH; .ci/run installs both")


def _holder(base: Path) -> tuple[subprocess.Popen, Path, int]:
    """A process inside build_folder() in ``base``, its folder, and its watchdog's pid."""
    # scratch.py and watchdog.py alone (both need only the standard library), synth a bare
    # package: importing synth's __init__ would cost seconds of CasADi and NumPy start-up on a
    # loaded machine.
    code = ("import importlib.util, sys, tempfile, time, types\n"
            f"tempfile.tempdir = {str(base)!r}\n"
            "pkg = types.ModuleType('synth')\n"
            f"pkg.__path__ = [{str(SCRATCH.parents[1])!r}]\n"
            "sys.modules['synth'] = pkg\n"
            f"spec = importlib.util.spec_from_file_location('scratch', {str(SCRATCH)!r})\n"
            "scratch = importlib.util.module_from_spec(spec)\n"
            "spec.loader.exec_module(scratch)\n"
            "with scratch.build_folder() as (f, dog):\n"
            "    print(f, dog.proc.pid, flush=True)\n"
            "    time.sleep(600)\n")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    line = proc.stdout.readline().split() if proc.stdout else []    # blocks until it is inside
    assert line, "the holder ended before it made its folder"
    return proc, Path(line[0]), int(line[1])


def _end(proc: subprocess.Popen, sig: int) -> None:
    proc.send_signal(sig)
    proc.wait(timeout=DEADLINE)
    if proc.stdout:
        proc.stdout.close()


def _gone(path: Path) -> bool:
    deadline = time.monotonic() + DEADLINE
    while path.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    return not path.exists()


def _kill_pid(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except OSError:
        pass


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_the_watchdog_removes_a_killed_runs_folder_and_keeps_a_live_one(tmp_path: Path, sig: int) -> None:
    live, live_dir, live_dog = _holder(tmp_path)
    dead, dead_dir, _ = _holder(tmp_path)
    try:
        (dead_dir / "pil.elf").write_bytes(b"x" * 1000)
        _end(dead, sig)                   # the holder does not unwind on SIGTERM: SIGKILL's case
        assert _gone(dead_dir), "a killed run's folder stayed"
        assert live_dir.is_dir() and (live_dir / LOCK).exists()
        assert clean_stale(tmp_path) == [] and live_dir.is_dir()
    finally:
        _end(live, signal.SIGKILL)
    assert _gone(live_dir)


def test_the_next_run_removes_a_folder_whose_watchdog_died_too(tmp_path: Path) -> None:
    live, live_dir, _ = _holder(tmp_path)
    dead, dead_dir, dead_dog = _holder(tmp_path)
    try:
        (dead_dir / "pil.elf").write_bytes(b"x" * 1000)
        _kill_pid(dead_dog)               # SIGKILL of every process of the run
        _end(dead, signal.SIGKILL)
        assert dead_dir.is_dir() and (dead_dir / LOCK).exists()      # what such a run leaves
        assert clean_stale(tmp_path) == [dead_dir]
        assert not dead_dir.exists() and live_dir.is_dir()
        assert clean_stale(tmp_path) == []
    finally:
        _end(live, signal.SIGKILL)
    assert _gone(live_dir)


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
    with build_folder() as (folder, _):
        assert folder.parent == tmp_path and sorted(p.name for p in folder.iterdir()) == [LOCK]
    assert list(tmp_path.iterdir()) == []


def _qemu(base: Path) -> list[int]:
    """The QEMU processes (not zombies) whose command line names a folder in ``base``."""
    found = []
    for d in Path("/proc").iterdir():
        try:
            argv = (d / "cmdline").read_bytes() if d.name.isdigit() else b""
            stat = (d / "stat").read_text() if argv else ""
        except OSError:
            continue
        if b"qemu-system" in argv.split(b"\0")[0] and str(base).encode() in argv \
                and stat.rsplit(")", 1)[1].split()[0] != "Z":
            found.append(int(d.name))
    return found


def _left(base: Path) -> tuple[list[int], list[str]]:
    """What a run left once it settled: QEMU processes, and entries of TMPDIR (generous deadline)."""
    deadline = time.monotonic() + DEADLINE
    while (_qemu(base) or any(base.iterdir())) and time.monotonic() < deadline:
        time.sleep(0.1)
    return _qemu(base), sorted(p.name for p in base.iterdir())


def _pil_run(tmp_path: Path) -> tuple[subprocess.Popen, Path, int]:
    """A ``synth pil`` run in its own TMPDIR, once its QEMU runs; and that QEMU's pid."""
    base = tmp_path / "tmp"
    base.mkdir()
    proc = subprocess.Popen([str(SCRIPT), "pil", "--plant", str(SPEC), "--case", "case1", "--sample-period",
                             "2e-5", "--horizon", "5", "--quiet"], cwd=tmp_path,
                            env={**os.environ, "TMPDIR": str(base)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + DEADLINE
    while not _qemu(base) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    qemu = _qemu(base)
    if not qemu:
        proc.kill()
        proc.communicate()
        pytest.fail("QEMU never started")
    time.sleep(0.5)                      # mid-run: samples are going back and forth
    return proc, base, qemu[0]


def _finish(proc: subprocess.Popen) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, err


@pytest.mark.slow
@needs_tools
@pytest.mark.skipif(not SCRIPT.exists(), reason="no synth console script")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM, signal.SIGINT])
def test_a_pil_run_whose_synth_is_signalled_leaves_nothing(tmp_path: Path, sig: int) -> None:
    """SIGKILL of synth left its build folder until the next run (and QEMU ran on in its own group)."""
    proc, base, qemu = _pil_run(tmp_path)
    proc.send_signal(sig)
    rc, err = _finish(proc)
    qemus, entries = _left(base)
    for pid in qemus:
        os.kill(pid, signal.SIGKILL)
    assert qemus == [] and entries == [], (qemus, entries)
    if sig != signal.SIGKILL:
        assert rc == 128 + sig and err.count("\n") <= 1, err
    assert clean_stale(base) == []           # and the next run has nothing left to remove


@pytest.mark.slow
@needs_tools
@pytest.mark.skipif(not SCRIPT.exists(), reason="no synth console script")
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_pil_run_whose_qemu_is_signalled_says_so_in_one_line_and_leaves_nothing(tmp_path: Path,
                                                                                    sig: int) -> None:
    proc, base, qemu = _pil_run(tmp_path)
    os.kill(qemu, sig)
    rc, err = _finish(proc)
    qemus, entries = _left(base)
    assert qemus == [] and entries == [], (qemus, entries)
    assert rc != 0 and err.count("\n") == 1 and "PIL target" in err and "Traceback" not in err, err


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
