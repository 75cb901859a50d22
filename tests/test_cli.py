"""The command line: defaults and exit codes not covered elsewhere."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from synth.cli import main

SPECS = Path(__file__).resolve().parents[1] / "specs"


@pytest.mark.slow
def test_simulate_writes_results_to_the_default_folder(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    rc = main(["simulate", "--plant", str(SPECS / "paper.yaml"), "--case", "case1", "--quiet"])
    out, err = capsys.readouterr()
    assert rc == 0, err
    folder = tmp_path / "results" / "paper"
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["cases"]["case1"]["ok"] is True
    assert (folder / "case1_controller.png").stat().st_size > 10_000
    assert "case1" in out


def test_generate_is_the_default_command(tmp_path, capsys):
    out = tmp_path / "pkg"
    rc = main(["--plant", str(SPECS / "bench_chain.yaml"), "--order", "2", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["order"] == 2


def test_missing_order_for_a_generic_spec_exits_2(tmp_path, capsys):
    rc = main(["--plant", str(SPECS / "bench_chain.yaml"), "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err
    assert rc == 2 and "--order" in err and not (tmp_path / "x").exists()
