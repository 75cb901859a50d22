"""Output folders: no loss under kills, a lock between runs, and no file synth did not write
is ever deleted (issue 7, items 7 and 8).

The packages are the committed golden folders (no derivation, no compile), so the kill
trials are cheap: a forked child writes a package and is SIGKILLed at its n-th file-system
call, for every n until a run completes; strace injects SIGKILL at the rename calls of a
real ``synth`` process.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from synth import atomic
from synth.cli import main
from synth.emit import RenderedPackage, write_package
from synth.emit import package as emit
from synth.errors import OutputError
from synth.simulate.results import check_out, is_own_results

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


def _package(folder: Path) -> RenderedPackage:
    files = {p.name: p.read_text(encoding="utf-8") for p in sorted(folder.iterdir()) if p.is_file()}
    return RenderedPackage(folder.name, files, json.loads(files["manifest.json"]))


A = _package(ROOT / "generated" / "paper")
B = _package(ROOT / "generated" / "bench_chain")


def _content(out: Path) -> dict[str, str] | None:
    if not out.is_dir():
        return None
    return {p.name: p.read_text(encoding="utf-8") for p in out.iterdir() if p.is_file()}


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir()
                  if "synth-new-" in p.name or "synth-old-" in p.name)


# ----------------------------------------------------------------------------- item 7: kills

def _killed_run(pkg: RenderedPackage, out: Path, n: int, fallback: bool) -> bool:
    """Write ``pkg`` to ``out`` in a child killed at its n-th file-system call; True if killed."""
    pid = os.fork()
    if pid == 0:  # pragma: no cover - the child
        try:
            calls = [0]

            def deadly(f):
                def call(*a, **k):
                    calls[0] += 1
                    if calls[0] == n:
                        os.kill(os.getpid(), signal.SIGKILL)
                    return f(*a, **k)
                return call

            for name in ("rename", "mkdir", "rmdir", "unlink", "pwrite", "ftruncate", "chmod"):
                setattr(os, name, deadly(getattr(os, name)))
            atomic.exchange = deadly((lambda a, b: False) if fallback else atomic.exchange)
            emit.open = deadly(open)
            write_package(pkg, out, compile_check=False)
        finally:
            os._exit(0)
    _, status = os.waitpid(pid, 0)
    return os.WIFSIGNALED(status)


@pytest.mark.parametrize("fallback", [False, True], ids=["rename-exchange", "two-renames"])
@pytest.mark.slow
def test_a_kill_at_any_file_operation_loses_nothing(tmp_path, fallback):
    parent = tmp_path / "p"
    out = parent / "out"
    write_package(A, out, compile_check=False)
    (parent / "mine.txt").write_text("a user's file beside --out")
    kills = 0
    for n in range(1, 200):
        killed = _killed_run(B, out, n, fallback)
        if not killed:
            break
        kills += 1
        with atomic.locked_target(out, emit.is_own_package):
            pass                                    # what the next run does first
        assert _content(out) in (A.files, B.files), f"kill at call {n}"
        assert _leftovers(parent) == [], f"kill at call {n}"
        write_package(A, out, compile_check=False)    # back to the old package
        assert _content(out) == A.files
    assert kills >= 8, "the injection never reached the swap"
    assert _content(out) == A.files or _content(out) == B.files
    assert (parent / "mine.txt").read_text() == "a user's file beside --out"
    assert _leftovers(parent) == []


def test_without_exchange_a_kill_between_the_renames_is_restored(tmp_path):
    """The two-rename fallback, killed between the renames: --out is missing until the next
    run, which restores the old package from the folder the journal names."""
    out = tmp_path / "out"
    write_package(A, out, compile_check=False)
    real_rename = os.rename
    calls = []

    def rename(src, dst):
        calls.append((src, dst))
        real_rename(src, dst)
        if len(calls) == 1:
            raise KeyboardInterrupt         # stands for the kill: nothing after it runs

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(atomic, "exchange", lambda a, b: False)
        mp.setattr(os, "rename", rename)
        with pytest.raises(KeyboardInterrupt):
            write_package(B, out, compile_check=False)
    assert not out.exists()
    write_package(B, out, compile_check=False)   # the next run restores, then replaces
    assert _content(out) == B.files
    assert _leftovers(tmp_path) == []


@pytest.mark.skipif(shutil.which("strace") is None, reason="needs strace")
@pytest.mark.parametrize("fallback,when", [(False, 1), (True, 1), (True, 2)])
def test_strace_injected_sigkill_at_a_rename(tmp_path, fallback, when):
    """SIGKILL injected by the kernel tracer at the swap's renames (the issue's reproduction)."""
    out = tmp_path / "out"
    write_package(A, out, compile_check=False)
    code = ("import json, sys; from pathlib import Path; from synth.emit import RenderedPackage, write_package; "
            + ("import synth.atomic; synth.atomic.exchange = lambda a, b: False; " if fallback else "") +
            "src = Path(sys.argv[1]); files = {p.name: p.read_text() for p in sorted(src.iterdir()) if p.is_file()}; "
            "write_package(RenderedPackage(src.name, files, json.loads(files['manifest.json'])), sys.argv[2], "
            "compile_check=False)")
    cmd = ["strace", "-f", "-qq", "-o", os.devnull,
           "-e", f"inject=rename,renameat,renameat2:signal=SIGKILL:when={when}",
           sys.executable, "-c", code, str(ROOT / "generated" / "bench_chain"), str(out)]
    proc = subprocess.run(cmd, capture_output=True, env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    assert proc.returncode != 0          # it was killed
    if fallback and when == 2:
        assert not out.exists()           # between the renames: restored by the next run
    else:
        assert _content(out) in (A.files, B.files)
    write_package(B, out, compile_check=False)
    assert _content(out) == B.files and _leftovers(tmp_path) == []


def test_leftover_folders_synth_did_not_record_are_never_touched(tmp_path):
    out = tmp_path / "out"
    fake = tmp_path / ".out.synth-new-abcdefgh"
    fake.mkdir()
    (fake / "notes.txt").write_text("not synth's")
    write_package(A, out, compile_check=False)
    assert (fake / "notes.txt").read_text() == "not synth's"


def test_a_hostile_journal_cannot_point_outside(tmp_path):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "thesis.tex").write_text("years of work")
    parent = tmp_path / "p"
    parent.mkdir()
    (parent / ".out.synth-lock").write_text(json.dumps({"new": ["../victim", str(victim)],
                                                        "old": ["../victim"]}))
    write_package(A, parent / "out", compile_check=False)
    assert (victim / "thesis.tex").read_text() == "years of work"


def test_two_concurrent_runs_serialize(tmp_path):
    out = tmp_path / "out"
    write_package(A, out, compile_check=False)
    errors: list[BaseException] = []
    seen: list[object] = []
    stop = threading.Event()

    def watch():
        while not stop.is_set():
            seen.append((out / "manifest.json").is_file())

    def run(pkg):
        try:
            for _ in range(10):
                write_package(pkg, out, compile_check=False)
        except BaseException as exc:  # pragma: no cover - reported below
            errors.append(exc)

    watcher = threading.Thread(target=watch)
    watcher.start()
    runs = [threading.Thread(target=run, args=(p,)) for p in (A, B)]
    for t in runs:
        t.start()
    for t in runs:
        t.join()
    stop.set()
    watcher.join()
    assert errors == []
    assert seen and all(seen)               # --out was never missing
    assert _content(out) in (A.files, B.files) and _leftovers(tmp_path) == []


def test_a_held_lock_is_refused_clearly(tmp_path, monkeypatch):
    import fcntl
    out = tmp_path / "out"
    with open(tmp_path / ".out.synth-lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        monkeypatch.setenv("SYNTH_LOCK_TIMEOUT", "0.2")
        with pytest.raises(OutputError, match="another synth run is writing"):
            write_package(A, out, compile_check=False)
    assert not out.exists()


# ----------------------------------------------------------------------------- item 8: foreign files

def _generated(tmp_path: Path) -> Path:
    out = tmp_path / "out"
    write_package(A, out, compile_check=False)
    return out


HOSTILE = {
    "build/notes.txt": lambda o: ((o / "build").mkdir(), (o / "build" / "notes.txt").write_text("x")),
    "__pycache__/mine.py": lambda o: ((o / "__pycache__").mkdir(), (o / "__pycache__" / "mine.py").write_text("x")),
    "empty/": lambda o: (o / "empty").mkdir(),
    "link": lambda o: (o / "link").symlink_to(o.parent),
    "paper_agent1.c symlink": lambda o: ((o / "paper_agent1.c").unlink(), (o / "paper_agent1.c").symlink_to(o / "paper.h")),  # noqa: E501
    "build/libpaper.so/": lambda o: (o / "build" / "libpaper.so" / "x").mkdir(parents=True),
    "thesis.tex": lambda o: (o / "thesis.tex").write_text("years of work"),
    "claimed by the manifest": lambda o: _claim(o, "thesis.tex"),
    "claimed subfolder": lambda o: _claim(o, ".ssh/id_ed25519"),
}


def _claim(out: Path, name: str) -> None:
    """A hostile manifest that lists a user's file with its digest, to have synth delete it."""
    path = out / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("secret")
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["files"][name] = emit._sha256("secret")
    (out / "manifest.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize("force", [False, True], ids=["plain", "force"])
@pytest.mark.parametrize("case", sorted(HOSTILE))
def test_foreign_entries_are_refused_and_kept(tmp_path, case, force):
    out = _generated(tmp_path)
    HOSTILE[case](out)
    before = sorted(str(p.relative_to(out)) for p in out.rglob("*"))
    with pytest.raises(OutputError, match="synth did not write"):
        write_package(B, out, force=force, compile_check=False)
    assert sorted(str(p.relative_to(out)) for p in out.rglob("*")) == before


def test_home_like_folder_is_refused_even_with_force(tmp_path, capsys):
    home = tmp_path / "home"
    (home / ".ssh").mkdir(parents=True)
    (home / ".ssh" / "id_ed25519").write_text("key")
    (home / "thesis.tex").write_text("tex")
    assert main(["--plant", str(PAPER), "--out", str(home), "--force"]) == 2
    err = capsys.readouterr().err
    assert ".ssh/id_ed25519" in err and "thesis.tex" in err and len(err.strip().splitlines()) == 1
    assert (home / ".ssh" / "id_ed25519").read_text() == "key" and (home / "thesis.tex").read_text() == "tex"


def test_build_products_and_edits(tmp_path):
    out = _generated(tmp_path)
    for rel in ("build/pic/paper_agent1.o", "build/libpaper.so", "build/.lock", "__pycache__/paper.cpython-311.pyc"):
        (out / rel).parent.mkdir(parents=True, exist_ok=True)
        (out / rel).write_bytes(b"built")
    write_package(A, out, compile_check=False)      # synth's own products: replaced
    assert _content(out) == A.files and not (out / "build").exists()
    (out / "paper_agent1.c").write_text("// my edit\n")
    with pytest.raises(OutputError, match="paper_agent1.c changed since synth wrote it \\(its sha256"):
        write_package(A, out, compile_check=False)
    write_package(A, out, force=True, compile_check=False)
    assert _content(out) == A.files


def test_a_symlinked_out_is_refused(tmp_path):
    real = _generated(tmp_path)
    link = tmp_path / "link"
    link.symlink_to(real)
    with pytest.raises(OutputError, match="symbolic link"):
        write_package(B, link, force=True, compile_check=False)
    assert _content(real) == A.files


def test_results_folders(tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    check_out(empty)                                   # an empty folder is fine
    res = tmp_path / "res"
    res.mkdir()
    (res / "summary.json").write_text(json.dumps({"cases": {"nominal": {}}}))
    for name in ("nominal.npz", "nominal.csv", "nominal_filter.png", "nominal_controller.png"):
        (res / name).write_bytes(b"x")
    check_out(res)
    assert is_own_results(res)
    (res / "analysis.ipynb").write_text("{}")
    with pytest.raises(OutputError, match="analysis.ipynb"):
        check_out(res)
    assert not is_own_results(res)
    other = tmp_path / "other"
    other.mkdir()
    (other / "data.csv").write_text("1")
    with pytest.raises(OutputError, match="no summary.json"):
        check_out(other)


def test_report_out_refuses_a_foreign_file(tmp_path, capsys):
    target = tmp_path / "notes.md"
    target.write_text("my notes")
    assert main(["report", "--plant", str(PAPER), "--out", str(target)]) == 2
    assert "--force" in capsys.readouterr().err
    assert target.read_text() == "my notes"
    assert main(["report", "--plant", str(PAPER), "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_report_out_replaces_its_own_report_and_force(tmp_path):
    from synth.analysis import write_report
    from synth.analysis.report import is_own_report
    from synth.spec import load_spec
    design = load_spec(PAPER).at_order(None)
    target = tmp_path / "r.md"
    write_report(design, target, samples=5)
    assert is_own_report(target)
    write_report(design, target, samples=5)            # an earlier report: replaced
    other = tmp_path / "other.md"
    other.write_text("mine")
    write_report(design, other, force=True, samples=5)
    assert is_own_report(other)
