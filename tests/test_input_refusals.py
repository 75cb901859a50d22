"""Refusals that blamed the wrong thing or gave a traceback: `synth init` on folders it cannot
write, arguments init accepted and then failed on, a reference blamed on `leader`, and negative
numbers in exponent form that argparse took for options."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from synth.cli import main
from synth.errors import SpecError
from synth.spec import starter
from synth.spec.model import loads_spec
from synth.spec.starter import starter_spec
from synth.spec.yamlio import MAX_BYTES

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
INPUT = ROOT / "tests" / "data" / "paper_input.yaml"


def _one_line(err: str) -> bool:
    return err.count("\n") == 1 and "Traceback" not in err


# ----------------------------------------------------------------------------- synth init and the file system

@pytest.mark.parametrize("force", [False, True])
def test_init_onto_a_folder_of_that_name(tmp_path, monkeypatch, capsys, force):
    """--force gave IsADirectoryError from os.replace."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.yaml").mkdir()
    rc = main(["init", "mine"] + (["--force"] if force else []))
    err = capsys.readouterr().err
    assert rc == 2 and "mine.yaml is a folder" in err and _one_line(err), err
    assert sorted(os.listdir(tmp_path)) == ["mine.yaml"] and (tmp_path / "mine.yaml").is_dir()


def test_init_where_nothing_can_be_written(monkeypatch, capsys):
    """/proc takes no new files: FileNotFoundError from mkstemp."""
    if not os.path.isdir("/proc/self"):
        pytest.skip("no /proc")
    monkeypatch.chdir("/proc")
    rc = main(["init", "mine"])
    err = capsys.readouterr().err
    assert rc == 2 and "cannot write /proc/mine.yaml" in err and _one_line(err), err


def test_init_in_a_folder_without_write_permission(tmp_path, monkeypatch, capsys):
    """As a user (root ignores the mode, so the refusal is simulated as the kernel gives it)."""
    monkeypatch.chdir(tmp_path)

    real_open = os.open

    def refused(path, *a, **k):         # the temporary file beside mine.yaml is refused
        if ".mine.yaml." in str(path):
            raise PermissionError(13, "Permission denied")
        return real_open(path, *a, **k)
    monkeypatch.setattr(os, "open", refused)
    rc = main(["init", "mine"])
    err = capsys.readouterr().err
    assert rc == 2 and "Permission denied" in err and "folder you can write to" in err and _one_line(err), err


def test_init_whose_write_fails_midway_leaves_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)

    def full(*a, **k):
        raise OSError(28, "No space left on device")
    monkeypatch.setattr(os, "replace", full)
    rc = main(["init", "mine"])
    err = capsys.readouterr().err
    assert rc == 2 and "No space left on device" in err and _one_line(err), err
    assert os.listdir(tmp_path) == []


def test_init_in_a_removed_folder(tmp_path, monkeypatch, capsys):
    gone = tmp_path / "gone"
    gone.mkdir()
    monkeypatch.chdir(gone)
    gone.rmdir()
    rc = main(["init", "mine"])
    err = capsys.readouterr().err
    assert rc == 2 and "current folder" in err and _one_line(err), err


# ----------------------------------------------------------------------------- init's own checks

def test_init_too_many_agents_for_a_spec_file_says_how_many_fit(tmp_path, monkeypatch, capsys):
    """--agents 5000 passed init's check, then failed with "spec is larger than 1000000 bytes"."""
    monkeypatch.chdir(tmp_path)
    rc = main(["init", "big", "--agents", "5000"])
    err = capsys.readouterr().err
    assert rc == 2 and "field '--agents'" in err and "give at most" in err and _one_line(err), err
    most = int(err.rsplit("give at most", 1)[1].split()[0])
    # The validator of a 1500-agent spec takes half a minute; the size is what is checked here.
    monkeypatch.setattr(starter, "loads_spec", lambda text, name: type("S", (), {"at_order": lambda s, n: s})())
    assert len(starter_spec("big", agents=most, order=2).encode()) <= MAX_BYTES
    with pytest.raises(SpecError, match="--agents"):
        starter_spec("big", agents=most + 1, order=2)
    assert os.listdir(tmp_path) == []


def test_init_a_name_that_makes_an_unusable_file_name(tmp_path, monkeypatch, capsys):
    """`init _` was refused under --plant, about the file name init chose itself."""
    monkeypatch.chdir(tmp_path)
    for name in ("_", "_plant"):
        rc = main(["init", name])
        err = capsys.readouterr().err
        assert rc == 2 and "field 'NAME'" in err and "--plant" not in err and _one_line(err), err
    assert os.listdir(tmp_path) == []


# ----------------------------------------------------------------------------- the blamed field

def test_a_bad_reference_is_blamed_on_simulation_reference():
    text = INPUT.read_text().replace("reference: sin(t)", "reference: log(t)")
    with pytest.raises(SpecError) as info:
        loads_spec(text).at_order()
    assert info.value.field == "simulation.reference", str(info.value)
    line = next(i for i, s in enumerate(text.splitlines(), 1) if "reference: log(t)" in s)
    assert info.value.line == line
    # a bad expression leader is still the leader's
    with pytest.raises(SpecError) as info:
        loads_spec(PAPER.read_text().replace("leader: sin(t)", "leader: log(t)")).at_order()
    assert info.value.field == "leader"


@pytest.mark.parametrize("argv, field", [
    (["simulate", "--plant", str(PAPER), "--sample-period", "-1e-3", "--quiet"], "--sample-period"),
    (["sample-period", "--plant", str(PAPER), "--min-period", "-1e-6", "--quiet"], "--min-period"),
    (["sample-period", "--plant", str(PAPER), "--min-period", "-inf", "--quiet"], "--min-period"),
    (["pil", "--plant", str(PAPER), "--sample-period", "-2E-4"], "--sample-period"),
])
def test_a_negative_number_in_exponent_form_reaches_the_command(tmp_path, capsys, argv, field):
    """argparse said "expected one argument": -1e-3 looked like an option to it."""
    rc = main(argv + ["--out", str(tmp_path / "o")] if argv[0] != "sample-period" else argv)
    err = capsys.readouterr().err
    assert rc == 2 and f"field '{field}'" in err and "positive" in err and _one_line(err), err
    assert "expected one argument" not in err and not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- the attack replay (outside the project)

@pytest.mark.parametrize("argv", [
    ["simulate", "--plant", str(PAPER), "--rtol", "x"],
    ["eval", "--plant", str(PAPER), "--agent", "1", "--at", "p.json", "--backend", "fortran"],
    ["init"],
    ["--plant", str(PAPER), "--precision", "half"],
])
def test_a_mistyped_option_is_one_line(capsys, argv):
    """argparse printed its usage block above the error: four lines for one refusal."""
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2 and _one_line(err) and "error: " in err and "--help" in err, err


@pytest.mark.parametrize("argv", [
    ["--plant", str(PAPER)],
    ["simulate", "--plant", str(PAPER), "--quiet", "--no-figures"],
    ["deploy-test", "--plant", str(PAPER), "--case", "case1", "--sample-period", "1e-3", "--horizon", "0.01"],
])
def test_an_out_name_too_long_for_the_file_system(tmp_path, monkeypatch, capsys, argv):
    """A 300-character --out was an OSError traceback (File name too long) from the first stat."""
    monkeypatch.chdir(tmp_path)
    rc = main(argv + ["--out", "x" * 300])
    err = capsys.readouterr().err
    assert rc == 2 and "File name too long" in err and "--out" in err and _one_line(err), err
    assert os.listdir(tmp_path) == []


def test_init_onto_a_dangling_link_of_that_name(tmp_path, monkeypatch, capsys):
    """exists() is False for a dangling link: init replaced the user's link without --force."""
    monkeypatch.chdir(tmp_path)
    os.symlink(tmp_path / "elsewhere.yaml", tmp_path / "mine.yaml")
    rc = main(["init", "mine"])
    err = capsys.readouterr().err
    assert rc == 2 and "mine.yaml exists (a symbolic link)" in err and _one_line(err), err
    assert os.path.islink(tmp_path / "mine.yaml") and not (tmp_path / "elsewhere.yaml").exists()


@pytest.mark.parametrize("rtol", ["1e-300", "1e-15", "1", "10"])
def test_a_relative_tolerance_the_solver_cannot_use(tmp_path, capsys, rtol):
    """--rtol 1e-300 ran at SciPy's 2.2e-14 and printed SciPy's UserWarning; 10 asked for nothing."""
    rc = main(["simulate", "--plant", str(PAPER), "--rtol", rtol, "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "field '--rtol'" in err and "machine epsilon" in err and _one_line(err), err
    assert not (tmp_path / "o").exists()


def test_a_horizon_past_a_specs_own_cap(tmp_path, capsys):
    """--horizon 1e300 (the spec refuses simulation.horizon past 1e12) ran 60 s to the step limit."""
    rc = main(["simulate", "--plant", str(PAPER), "--horizon", "1e300", "--quiet", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "field 'horizon'" in err and "at most 1e+12" in err and _one_line(err), err
    assert not (tmp_path / "o").exists()
