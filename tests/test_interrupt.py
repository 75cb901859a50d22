"""Issue 7 item 13: Ctrl-C anywhere, including during the imports at start-up, exits 130
with one line and leaves nothing half-written. Real processes, real SIGINT."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from synth import cli, interrupt

ROOT = Path(__file__).resolve().parents[1]
CHAIN = ROOT / "specs" / "bench_chain.yaml"
SCRIPT = Path(sys.executable).parent / "synth"


PAPER = ROOT / "specs" / "paper.yaml"
DEADLINE = 120.0


def _holds_sigint(pid: int) -> bool:
    """Whether process ``pid`` blocks SIGINT: synth's launcher does while it imports the command's
    modules, right after it has claimed SIGINT. (A caught SIGINT would not tell: CPython installs
    its own handler at start-up.)"""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("SigBlk:"):
                return bool(int(line.split()[1], 16) >> (signal.SIGINT - 1) & 1)
    except OSError:
        pass
    return False


def _wait_claimed(proc: subprocess.Popen) -> None:
    """Poll until synth's launcher has claimed SIGINT and is importing: the moment the delays of a
    trial count from, so that a loaded machine's slower interpreter start-up does not move them."""
    deadline = time.monotonic() + DEADLINE
    while not _holds_sigint(proc.pid) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.001)
    assert _holds_sigint(proc.pid), "synth's launcher never reached its imports"


def _ignoring_sigint() -> None:
    # What a shell script does to a job it starts with '&': SIGINT ignored, inherited over exec.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _trial(tmp_path: Path, delay: float) -> tuple[int, str, list[str]]:
    work = tmp_path / f"d{delay}"
    work.mkdir()
    proc = subprocess.Popen([str(SCRIPT), "--plant", str(CHAIN), "--order", "6", "--out", "out"], cwd=work,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_claimed(proc)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    # The lock file beside --out stays by design (it carries synth's journal of staging folders).
    return proc.returncode, err, sorted(n for n in os.listdir(work) if not n.endswith(".synth-lock"))


@pytest.mark.skipif(not SCRIPT.exists(), reason="the synth console script is not installed")
@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.slow
def test_sigint_at_several_delays_exits_130_with_one_line(tmp_path):
    # n = 6 takes about 2.2 s on an idle machine (0.6 s at n = 3 finished before the later
    # signals). 0.15 s after synth claims SIGINT falls in the imports of CasADi/NumPy, later delays
    # in the derivation, the rendering and the compile; before the fix the early ones printed a
    # traceback.
    outcomes = []
    for delay in (0.15, 0.3, 0.5, 0.8, 1.2):
        rc, err, left = _trial(tmp_path, delay)
        outcomes.append(rc)
        assert "Traceback" not in err, (delay, err)
        if rc == 0:                              # finished before the signal: a whole package
            assert left == ["out"] and (tmp_path / f"d{delay}" / "out" / "manifest.json").exists()
        else:
            assert (rc, err, left) == (130, "synth: interrupted\n", []), (delay, rc, err, left)
    assert outcomes.count(130) >= 3, outcomes


def _simulate(tmp_path: Path, name: str, delay: float, *, ignored: bool, from_claim: bool):
    """``synth simulate`` of the paper over 1 s (as the report that found the fault ran it), in a
    session of its own, SIGINT to its process group ``delay`` s after it starts or after synth's
    code claims SIGINT; its exit code, stderr, and what it left in its folder."""
    work = tmp_path / name
    work.mkdir()
    proc = subprocess.Popen([str(SCRIPT), "simulate", "--plant", str(PAPER), "--horizon", "1", "--out", "out"],
                            cwd=work, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_ignoring_sigint if ignored else None)
    try:
        if from_claim:
            _wait_claimed(proc)
        time.sleep(delay)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=DEADLINE)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return proc.returncode, err, sorted(n for n in os.listdir(work) if not n.endswith(".synth-lock"))


@pytest.mark.skipif(not SCRIPT.exists(), reason="the synth console script is not installed")
@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.parametrize("ignored", [False, True], ids=["terminal", "script-background-job"])
@pytest.mark.slow
def test_an_early_sigint_ends_the_run_with_130_and_nothing_written(tmp_path, ignored):
    # From the moment the launcher starts its imports: 0, 10, 30 and 50 ms land in the heavy
    # imports, where SIGINT is held back until they are done, whatever SIGINT was on entry.
    for delay in (0.0, 0.01, 0.03, 0.05):
        rc, err, left = _simulate(tmp_path, f"d{delay}", delay, ignored=ignored, from_claim=True)
        assert (rc, err, left) == (130, "synth: interrupted\n", []), (delay, rc, err, left)


@pytest.mark.skipif(not SCRIPT.exists(), reason="the synth console script is not installed")
@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
@pytest.mark.slow
def test_a_sigint_during_the_interpreters_start_up_writes_nothing(tmp_path):
    # 0 to 50 ms after the start (a terminal's Ctrl-C: SIGINT not ignored) lands in CPython's own
    # start-up or in synth's: either way the run ends and writes nothing. (CPython's handling of a
    # signal before the first line of synth is its own: killed by SIGINT, or a KeyboardInterrupt
    # traceback from site.py.)
    for delay in (0.0, 0.01, 0.03, 0.05):
        rc, err, left = _simulate(tmp_path, f"d{delay}", delay, ignored=False, from_claim=False)
        assert left == [], (delay, rc, err, left)
        assert rc in (130, -signal.SIGINT) or (rc == 1 and err.rstrip().endswith("KeyboardInterrupt")), \
            (delay, rc, err)
        if rc == 130:
            assert err == "synth: interrupted\n", (delay, err)


@pytest.mark.skipif(os.name != "posix", reason="POSIX signals")
def test_a_sigint_before_main_is_entered_is_not_lost(tmp_path):
    # A background job of a script inherits SIGINT ignored; a SIGINT between the launcher's
    # import and main() was discarded, and the run went on to write its package.
    code = ("import os, signal, sys\n"
            "signal.signal(signal.SIGINT, signal.SIG_IGN)\n"
            "import synth_launcher\n"
            "os.kill(os.getpid(), signal.SIGINT)\n"
            f"sys.argv = ['synth', '--plant', {str(CHAIN)!r}, '--order', '2', '--out', 'out']\n"
            "sys.exit(synth_launcher.main())\n")
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
                       timeout=DEADLINE)
    left = sorted(n for n in os.listdir(tmp_path) if not n.endswith(".synth-lock"))
    assert (r.returncode, r.stderr, left) == (130, "synth: interrupted\n", []), (r.returncode, r.stderr, left)


def test_interrupt_inside_a_command_is_one_line_and_130(monkeypatch, capsys):
    def boom(args):
        raise KeyboardInterrupt
    monkeypatch.setitem(cli.HANDLERS, "bounds", boom)
    assert cli.main(["bounds", "--plant", str(ROOT / "specs" / "paper.yaml")]) == 130
    assert capsys.readouterr().err == "synth: interrupted\n"
    # main() gives the previous handler back to an in-process caller.
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_second_sigint_during_clean_up_is_ignored(monkeypatch, capsys):
    # The handler turns the first Ctrl-C into KeyboardInterrupt and ignores the next ones,
    # so a clean-up (a 'finally' removing a temporary folder) runs to its end.
    done = []

    def command(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1)                        # interrupted here
        finally:
            os.kill(os.getpid(), signal.SIGINT)  # a second Ctrl-C during the clean-up
            time.sleep(0.05)
            done.append(True)
    monkeypatch.setitem(cli.HANDLERS, "bounds", command)
    assert cli.main(["bounds", "--plant", str(ROOT / "specs" / "paper.yaml")]) == 130
    assert done == [True] and capsys.readouterr().err == "synth: interrupted\n"


def test_interrupt_raised_where_python_cannot_propagate_it_still_interrupts(monkeypatch, capsys):
    # Seen under load: Ctrl-C landed in a weakref callback of the import machinery, was printed
    # as "Exception ignored ... KeyboardInterrupt" and the command ran on to exit 0.
    # A __del__ is such a place too.
    done = []

    class Dies:
        def __del__(self):
            raise KeyboardInterrupt

    def command(args):
        Dies()
        time.sleep(1)                            # the re-delivered interrupt lands here
        done.append(True)
    monkeypatch.setitem(cli.HANDLERS, "bounds", command)
    assert cli.main(["bounds", "--plant", str(ROOT / "specs" / "paper.yaml")]) == 130
    assert done == []
    err = capsys.readouterr().err
    assert err == "synth: interrupted\n", err


def test_interrupt_turned_into_another_error_by_a_c_extension_is_an_interrupt(monkeypatch, capsys):
    # Seen under load: CasADi's DM conversion, interrupted, raised "SystemError: <method 'get' of
    # 'dict' objects> returned a result with an exception set", caused by the KeyboardInterrupt.
    def command(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as exc:
            raise SystemError("returned a result with an exception set") from exc
    monkeypatch.setitem(cli.HANDLERS, "bounds", command)
    assert cli.main(["bounds", "--plant", str(ROOT / "specs" / "paper.yaml")]) == 130
    assert capsys.readouterr().err == "synth: interrupted\n"


def test_an_error_without_an_interrupt_is_not_taken_for_one(monkeypatch):
    def command(args):
        raise SystemError("a real internal error")
    monkeypatch.setitem(cli.HANDLERS, "bounds", command)
    with pytest.raises(SystemError):
        cli.main(["bounds", "--plant", str(ROOT / "specs" / "paper.yaml")])


def test_an_interrupt_landing_in_casadi_glue_is_raised_after_it(monkeypatch, capsys):
    # Seen in a sampled run: Ctrl-C landed in DM_from_array, which CasADi's SWIG glue calls while it
    # converts a call's arguments; the glue dropped the KeyboardInterrupt and the run went on to its
    # end (1 in 10 trials). The handler must not raise there, but right after.
    import types

    import casadi
    reached, done = [], []

    def command(args):
        glue = types.SimpleNamespace(f_code=types.SimpleNamespace(co_filename=casadi.__file__))
        interrupt.handler(signal.SIGINT, glue)      # as if the signal landed in casadi.py
        reached.append(True)
        time.sleep(1)                             # the interrupt lands here instead
        done.append(True)
    monkeypatch.setitem(cli.HANDLERS, "bounds", command)
    assert cli.main(["bounds", "--plant", str(ROOT / "specs" / "paper.yaml")]) == 130
    assert (reached, done) == ([True], [])
    assert capsys.readouterr().err == "synth: interrupted\n"
