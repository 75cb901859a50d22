"""`deploy-test --out` never takes a user's folder for its own: only the files its summary.json
names (the summary and each process's two logs) are its, so a user's other file in a folder
with a deploy-test summary.json is never deleted: the folder is refused before any work."""

from __future__ import annotations

import json
from pathlib import Path

from synth.cli import main
from synth.nodes import deploy

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
SUMMARY = {"transport": "cyclonedds, loopback", "mode": "lock-step",
           "agents": {f"agent{i}": {} for i in range(1, 5)}}


def _folder(tmp_path: Path, extra: dict[str, str]) -> Path:
    out = tmp_path / "dep"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps(SUMMARY))
    for p in ("plant", "agent1", "agent2", "agent3", "agent4"):
        for s in ("out", "err"):
            (out / f"{p}_{s}.log").write_text("")
    for name, text in extra.items():
        (out / name).write_text(text)
    return out


def test_a_previous_runs_folder_is_its_own(tmp_path):
    assert deploy._is_own(_folder(tmp_path, {}))
    assert deploy._is_own(tmp_path / "dep" / ".." / "dep")


def test_a_users_log_beside_a_deploy_summary_is_not_its_own(tmp_path, capsys):
    out = _folder(tmp_path, {"notes.log": "mine", "agent9_out.log": "mine too"})
    assert not deploy._is_own(out)
    code = main(["deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", "4e-5",
                 "--horizon", "0.02", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "did not write" in err[0], err
    assert (out / "notes.log").read_text() == "mine" and (out / "agent9_out.log").read_text() == "mine too"


def test_a_summary_of_another_command_is_not_its_own(tmp_path):
    out = tmp_path / "sim"
    out.mkdir()
    (out / "summary.json").write_text(json.dumps({"cases": {}}))
    (out / "run.log").write_text("mine")
    assert not deploy._is_own(out)
