"""Every file synth writes takes its mode from the umask, as an ordinary write does: `synth init`
and `synth report` once wrote 0600 (tempfile.mkstemp's mode) where all other output was 0644."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from synth import cli
from synth.atomic import replace_file

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(params=[0o022, 0o027, 0o002])
def umask(request):
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_replace_file_honours_the_umask(tmp_path: Path, umask: int) -> None:
    path = tmp_path / "f.txt"
    replace_file(path, "one\n")
    assert _mode(path) == 0o666 & ~umask
    replace_file(path, "two\n")                    # replacing an existing file: the same mode
    assert (path.read_text(), _mode(path)) == ("two\n", 0o666 & ~umask)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]   # no temporary left behind


def test_replace_file_leaves_nothing_when_the_write_fails(tmp_path: Path) -> None:
    path = tmp_path / "f.txt"
    path.write_text("old\n")
    with pytest.raises(UnicodeEncodeError):
        replace_file(path, "\udcff")               # a lone surrogate cannot be encoded
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.txt"]


def test_init_and_report_files_have_the_umask_mode(tmp_path: Path, monkeypatch, umask: int) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.main(["init", "mine", "--agents", "2", "--order", "2"]) == 0
    assert _mode(tmp_path / "mine.yaml") == 0o666 & ~umask
    out = tmp_path / "r.md"
    assert cli.main(["report", "--plant", str(ROOT / "specs" / "bench_chain.yaml"), "--order", "2",
                     "--out", str(out)]) == 0
    assert _mode(out) == 0o666 & ~umask


def test_simulation_results_have_the_umask_modes(tmp_path: Path, umask: int) -> None:
    import synth
    from synth.simulate import simulate
    from synth.simulate.results import write_results
    design = synth.load_spec(ROOT / "specs" / "paper.yaml").at_order()
    r = simulate(design, case="case1", quiet=True, horizon=0.01)
    out = tmp_path / "res"
    write_results(r, out, figures=False)
    assert _mode(out) == 0o777 & ~umask               # was 0755 whatever the umask
    files = list(out.iterdir())
    assert files and all(_mode(p) == 0o666 & ~umask for p in files), {p.name: oct(_mode(p)) for p in files}
