"""After SIGTERM, SIGINT or SIGKILL of a `synth campaign` or `synth tune` run on the local pool
(``--workers 2``), no process of the run is left and nothing stays in its TMPDIR; after SIGTERM or
SIGINT the campaign store resumes to every sample once. The run's processes are found by the
TMPDIR they inherit (the pool workers' and the resource tracker's command lines name no folder)."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
TF = ROOT / "specs" / "compare" / "tuning-functions.yaml"
SYNTH = Path(sys.executable).with_name("synth")
DEADLINE = 120.0

pytestmark = [pytest.mark.skipif(not Path("/proc/self/environ").exists() or not SYNTH.exists(),
                                 reason="reads /proc; needs the synth console script")]

# Sampled, with noise, long enough (12 samples of 0.5 s) that the signal lands mid-run.
CAMPAIGN = """\
samples: 12
seed: 11
horizon: 0.5
backend: c
draws:
  theta: {dist: uniform, spread: 0.3}
  g: {family: scale, low: 0.5, high: 1.5, both_signs: true}
  initial: {fraction: 0.5}
  noise: {sigma: 0.001}
  sample_period: 0.002
"""


def _processes(base: Path) -> list[int]:
    """The live processes (zombies aside) whose environment has TMPDIR=``base``."""
    mark = f"TMPDIR={base}".encode()
    found = []
    for d in Path("/proc").iterdir():
        try:
            env = (d / "environ").read_bytes() if d.name.isdigit() else b""
            stat = (d / "stat").read_text() if mark in env.split(b"\0") else ""
        except OSError:
            continue
        if stat and stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X"):
            found.append(int(d.name))
    return found


def _workers(base: Path) -> list[int]:
    out = []
    for pid in _processes(base):
        try:
            if b"multiprocessing.spawn" in Path(f"/proc/{pid}/cmdline").read_bytes():
                out.append(pid)
        except OSError:
            pass
    return out


def _wait(cond, deadline: float = DEADLINE):
    end = time.monotonic() + deadline
    while not (value := cond()) and time.monotonic() < end:
        time.sleep(0.1)
    return value


@pytest.fixture
def reaper():
    """Ends at teardown whatever a test started and left running: synth runs in its own session
    (a Ctrl-C of pytest does not reach it), and a failed assertion must not leave it and its workers."""
    started: list[tuple[subprocess.Popen, Path]] = []
    yield lambda proc, base: started.append((proc, base))
    for proc, base in started:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
        for pid in _processes(base):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _start(tmp_path: Path, argv: list[str]) -> tuple[subprocess.Popen, Path]:
    base = tmp_path / "tmp"
    base.mkdir()
    # stderr to a file, not a pipe: a worker that outlived synth would hold a pipe open.
    with open(tmp_path / "stderr.txt", "w") as err:
        proc = subprocess.Popen([str(SYNTH), *argv], cwd=tmp_path, env={**os.environ, "TMPDIR": str(base)},
                                stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
    return proc, base


def _settle(proc: subprocess.Popen, base: Path) -> tuple[int, str, list[int], list[str]]:
    """Exit code, stderr, and what the run left once it settled (generous deadline)."""
    try:
        proc.wait(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = (base.parent / "stderr.txt").read_text()
    _wait(lambda: not _processes(base) and not any(base.iterdir()))
    left = _processes(base)
    for pid in left:                        # never leave them to the machine
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError:
            pass
    return proc.returncode, err, left, sorted(p.name for p in base.iterdir())


def _stored(db: Path) -> int:
    # Read-only, never created: a plain connect made an empty campaign.sqlite when it ran between the
    # campaign's creating its folder and its looking for a store there, and the campaign then refused
    # the folder as "already holds a campaign" (seen once in CI, after the campaign's start got faster).
    if not db.exists():
        return 0
    try:
        with sqlite3.connect(f"file:{db}?mode=ro", uri=True) as con:
            return int(con.execute("SELECT COUNT(*) FROM samples").fetchone()[0])
    except sqlite3.Error:
        return 0


@pytest.mark.slow
# Each signal, and each target, at least once: the TERM and INT cases cost about 15 s each
# (two runs of synth, for the resume), so the two pairs left out are the ones other tests hold
# (SIGINT to the campaign alone: test_campaign_store_safety; a group's TERM unwinds as its INT).
@pytest.mark.parametrize(("group", "sig"), [(False, signal.SIGTERM), (True, signal.SIGINT),
                                            (False, signal.SIGKILL), (True, signal.SIGKILL)],
                         ids=["synth-TERM", "group-INT", "synth-KILL", "group-KILL"])
def test_a_signalled_campaign_leaves_nothing_and_resumes(tmp_path: Path, sig: int, group: bool, reaper) -> None:
    """``group``: the whole process group (Ctrl-C in a terminal, ``kill -- -PGID``), else synth
    alone (``timeout``, systemd, the OOM killer)."""
    cfg = tmp_path / "c.yaml"
    cfg.write_text(CAMPAIGN)
    out = tmp_path / "out"
    argv = ["campaign", "--plant", str(PAPER), "--config", str(cfg), "--out", str(out), "--workers", "2", "--quiet"]
    proc, base = _start(tmp_path, argv)
    reaper(proc, base)
    started = _wait(lambda: _stored(out / "campaign.sqlite") >= 1 or proc.poll() is not None)
    assert started and proc.poll() is None and len(_workers(base)) == 2, "the campaign was not mid-run"
    (os.killpg if group else os.kill)(proc.pid, sig)
    rc, err, left, entries = _settle(proc, base)
    assert left == [] and entries == [], (left, entries)
    if sig == signal.SIGKILL:
        return
    assert rc == 128 + sig and err.count("\n") == 1 and "Traceback" not in err, err
    partial = _stored(out / "campaign.sqlite")
    assert 1 <= partial < 12
    res = subprocess.run([str(SYNTH), *argv, "--resume"], cwd=tmp_path, env={**os.environ, "TMPDIR": str(base)},
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    with sqlite3.connect(out / "campaign.sqlite") as con:
        assert con.execute("SELECT COUNT(*), COUNT(DISTINCT j) FROM samples").fetchone() == (12, 12)
    assert _processes(base) == [] and list(base.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_a_signalled_tune_leaves_nothing(tmp_path: Path, sig: int, reaper) -> None:
    cfg = tmp_path / "t.yaml"
    cfg.write_text("backend: casadi\nbatch: 2\ntrials: 2000\n")
    out = tmp_path / "o"
    proc, base = _start(tmp_path, ["tune", "--plant", str(TF), "--case", "case1", "--config", str(cfg),
                                   "--horizon", "0.2", "--workers", "2", "--quiet", "--out", str(out)])
    reaper(proc, base)
    assert _wait(lambda: len(_workers(base)) == 2 or proc.poll() is not None) and proc.poll() is None
    time.sleep(2.0)                         # the workers are in their trials
    assert proc.poll() is None, "the search ended before the signal"
    os.kill(proc.pid, sig)
    rc, err, left, entries = _settle(proc, base)
    assert left == [] and entries == [], (left, entries)
    if sig != signal.SIGKILL:
        assert rc == 128 + sig and "Traceback" not in err, err
    # Nothing half-written beside the output either: no results yet, or the whole folder (with the
    # lock file every write takes beside its target and leaves, by design: synth.atomic).
    assert sorted(p.name for p in tmp_path.iterdir()) in (["stderr.txt", "t.yaml", "tmp"],
                                                           [".o.synth-lock", "o", "stderr.txt", "t.yaml", "tmp"])
    if (tmp_path / "o").exists():
        assert sorted(p.name for p in out.iterdir()) == ["convergence.png", "tune.json", "tune.md", "tuned.yaml"]
