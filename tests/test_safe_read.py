"""Every file synth reads is read with a bounded read: pipes and devices refused before open()
can block, at most the cap read (so /dev/zero and a 1 GiB sparse file cost nothing), and JSON
nested 200000 deep refused with one line instead of a RecursionError."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from synth.cli import main
from synth.errors import SpecError
from synth.safe_read import loads_json, read_capped, read_json

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
SCRIPT = Path(sys.executable).parent / "synth"
DEEP = b"[" * 200_000 + b"]" * 200_000
GiB = 1 << 30

# Runs synth under an address-space limit (so a regression that slurps /dev/zero fails with a
# MemoryError instead of eating the machine's memory) and prints its peak RSS (kB) last on stdout.
_MEASURE = """
import resource, subprocess, sys
def limit():
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
r = subprocess.run(sys.argv[1:], preexec_fn=limit, capture_output=True, text=True, timeout=120)
sys.stderr.write(r.stderr)
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
sys.exit(r.returncode)
"""


def _synth(*args: str | Path, cwd: Path | None = None) -> tuple[int, str, int]:
    """Exit code, stderr and peak RSS (kB) of one synth run, within a 60 s deadline (past it the
    run, blocked say in open() on a pipe, is killed with its process group: nothing outlives it)."""
    proc = subprocess.Popen([sys.executable, "-c", _MEASURE, str(SCRIPT), *map(str, args)], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return proc.returncode, err, int(out.split()[-1])


def _sparse(path: Path, size: int = GiB) -> Path:
    with open(path, "wb") as fh:
        fh.truncate(size)
    return path


def _one_line(err: str) -> bool:
    return err.count("\n") == 1 and "Traceback" not in err


# ----------------------------------------------------------------------------- the reader itself

def test_a_regular_file_is_read_and_one_past_the_cap_refused(tmp_path):
    p = tmp_path / "f"
    p.write_bytes(b"x" * 100)
    assert read_capped(p, 100) == b"x" * 100
    with pytest.raises(SpecError, match="larger than 99 bytes"):
        read_capped(p, 99)


def test_a_folder_a_pipe_a_device_and_a_missing_file_are_refused(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for path, kind in ((tmp_path, "a folder"), (fifo, "a named pipe"), (Path("/dev/null"), "a character device"),
                       (tmp_path / "none", "No such file")):
        with pytest.raises(SpecError, match=kind) as info:
            read_capped(path, 10, field="--plant")
        assert str(path) in str(info.value) and "--plant" in str(info.value)


def test_a_pipe_swapped_in_after_the_stat_cannot_block(tmp_path, monkeypatch):
    """The fstat on the descriptor (opened O_NONBLOCK) catches what the stat did not."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    real = os.stat
    monkeypatch.setattr(os, "stat", lambda p, *a, **k: real(ROOT / "README.md") if p == fifo else real(p, *a, **k))
    done = []
    t = threading.Thread(target=lambda: done.append(pytest.raises(SpecError, read_capped, fifo, 10)), daemon=True)
    t.start()
    t.join(60)
    assert done and "named pipe" in str(done[0].value)


def test_json_nested_deeper_than_the_limit_is_one_error():
    with pytest.raises(SpecError, match="nested deeper than 8 levels"):
        loads_json(DEEP, max_depth=8, path="x.json")
    with pytest.raises(SpecError, match="nested deeper than 2 levels"):
        loads_json(b'{"a": [[1]]}', max_depth=2, path="x.json")
    assert loads_json(b'{"a": [[1]]}', max_depth=3, path="x.json") == {"a": [[1]]}
    with pytest.raises(SpecError, match="not valid JSON"):
        loads_json(b"1" * 5000, max_depth=3, path="x.json")        # past int's 4300 digits


def test_a_sparse_gigabyte_is_refused_by_its_size_without_reading(tmp_path, monkeypatch):
    p = _sparse(tmp_path / "big.json")
    monkeypatch.setattr(os, "read", lambda *a: pytest.fail("a file past the cap was read"))
    with pytest.raises(SpecError, match=f"larger than {1 << 20} bytes"):
        read_json(p, max_bytes=1 << 20, max_depth=4)


# ----------------------------------------------------------------------------- pipes as inputs

@pytest.fixture
def fifo(tmp_path):
    p = tmp_path / "in.fifo"
    os.mkfifo(p)
    return p


@pytest.mark.parametrize("args", [
    lambda f, d: ["--plant", f, "--out", d / "pkg"],
    lambda f, d: ["campaign", "--plant", PAPER, "--config", f, "--out", d / "c", "--quiet"],
    lambda f, d: ["eval", "--plant", PAPER, "--agent", "1", "--at", f],
    lambda f, d: ["--plant", PAPER, "--out", d / "pkg", "--sample-period-result", f],
], ids=["plant", "config", "at", "sample-period-result"])
def test_a_named_pipe_is_refused_at_once(fifo, tmp_path, args):
    """open() on a pipe blocked until a writer came, forever; now one line and exit 2."""
    rc, err, _ = _synth(*args(fifo, tmp_path))
    assert rc == 2 and "named pipe" in err and str(fifo) in err and _one_line(err), err


# ----------------------------------------------------------------------------- endless and huge files

def test_dev_zero_as_the_sample_period_result_reads_nothing(tmp_path):
    """It grew to 5.3 GB and then printed a MemoryError traceback."""
    rc, err, rss = _synth("--plant", PAPER, "--out", tmp_path / "pkg", "--sample-period-result", "/dev/zero")
    assert rc == 2 and "character device" in err and _one_line(err), err
    assert rss < 400_000 and not (tmp_path / "pkg").exists()


def test_a_sparse_gigabyte_sample_period_result_reads_nothing(tmp_path):
    """A 1 GiB sparse file peaked at 1.09 GB."""
    res = _sparse(tmp_path / "sp.json")
    rc, err, rss = _synth("--plant", PAPER, "--out", tmp_path / "pkg", "--sample-period-result", res)
    assert rss < 400_000
    assert rc == 2 and "larger than" in err and _one_line(err), err


def test_a_sparse_gigabyte_summary_json_under_simulate_out(tmp_path):
    """It was read whole, at 2.2 GB, to decide whether the folder held synth's results."""
    out = tmp_path / "res"
    out.mkdir()
    _sparse(out / "summary.json")
    rc, err, rss = _synth("simulate", "--plant", PAPER, "--out", out, "--quiet", "--horizon", "0.01")
    assert rc == 2 and "summary.json" in err and _one_line(err), err
    assert rss < 400_000 and sorted(os.listdir(out)) == ["summary.json"]


def test_a_sparse_gigabyte_manifest_on_regenerate(tmp_path):
    out = tmp_path / "pkg"
    out.mkdir()
    _sparse(out / "manifest.json")
    rc, err, rss = _synth("--plant", PAPER, "--out", out, "--force")
    assert rc == 2 and "manifest.json" in err and _one_line(err), err
    assert rss < 600_000 and sorted(os.listdir(out)) == ["manifest.json"]


# ----------------------------------------------------------------------------- deep JSON

def test_deep_json_as_the_sample_period_result(tmp_path, capsys):
    res = tmp_path / "sp.json"
    res.write_bytes(DEEP)
    rc = main(["--plant", str(PAPER), "--out", str(tmp_path / "pkg"), "--sample-period-result", str(res)])
    err = capsys.readouterr().err
    assert rc == 2 and "nested deeper" in err and "--sample-period-result" in err and _one_line(err), err


@pytest.mark.parametrize("force", [False, True])
def test_a_deep_manifest_on_regenerate_is_a_foreign_file(tmp_path, capsys, force):
    out = tmp_path / "pkg"
    out.mkdir()
    (out / "manifest.json").write_bytes(b'{"generated_by": "generated by synth", "name": "paper", "files": '
                                        + DEEP + b"}")
    rc = main(["--plant", str(PAPER), "--out", str(out)] + (["--force"] if force else []))
    err = capsys.readouterr().err
    assert rc == 2 and "manifest.json" in err and _one_line(err), err
    assert sorted(os.listdir(out)) == ["manifest.json"]


def test_a_deep_summary_json_under_simulate_out(tmp_path, capsys):
    out = tmp_path / "res"
    out.mkdir()
    (out / "summary.json").write_bytes(b'{"cases": ' + DEEP + b"}")
    rc = main(["simulate", "--plant", str(PAPER), "--out", str(out), "--quiet", "--horizon", "0.01"])
    err = capsys.readouterr().err
    assert rc == 2 and "summary.json" in err and _one_line(err), err


def test_a_deep_yaml_spec_is_one_line(tmp_path, capsys):
    p = tmp_path / "deep.yaml"
    p.write_bytes(b"name: " + b"[" * 100_000 + b"]" * 100_000 + b"\n")
    rc = main(["--plant", str(p), "--out", str(tmp_path / "pkg")])
    err = capsys.readouterr().err
    assert rc == 2 and "nests too deeply" in err and _one_line(err), err


def test_a_deep_point_json_is_one_line(tmp_path, capsys):
    p = tmp_path / "pt.json"
    p.write_bytes(DEEP)
    rc = main(["eval", "--plant", str(PAPER), "--agent", "1", "--at", str(p)])
    err = capsys.readouterr().err
    assert rc == 2 and "nested" in err and _one_line(err), err


def test_the_wrapper_loader_bounds_its_manifest(tmp_path):
    from synth.emit.backends.python.loader import load_wrapper
    from synth.errors import GenerationError
    (tmp_path / "manifest.json").write_bytes(DEEP)
    with pytest.raises(GenerationError, match="not a folder generated by synth"):
        load_wrapper(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "../evil"}))
    with pytest.raises(GenerationError, match="not a C identifier"):
        load_wrapper(tmp_path)
