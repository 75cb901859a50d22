"""The command line's messages: a mistyped command or option gets a suggestion, a pipe closed
early ends quietly, and --help points to where a format is documented."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from synth.cli import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "specs" / "paper.yaml")


@pytest.mark.parametrize("argv, want", [
    (["simulat", "--plant", PAPER], "unknown command 'simulat' (did you mean 'simulate'?)"),
    (["simulate", "--plant", PAPER, "--sampleperiod", "0.01"], "did you mean '--sample-period'?"),
    (["--plant", PAPER, "--ordr", "2"], "did you mean '--order'?"),
    (["compare", PAPER, "--sample-period-serch"], "did you mean '--sample-period-search'?"),
])
def test_a_mistyped_command_or_option_gets_did_you_mean(argv, want, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert want in err and len(err.strip().splitlines()) == 1, err


def test_an_option_far_from_every_known_one_gets_no_guess(capsys):
    with pytest.raises(SystemExit) as info:
        main(["bounds", "--plant", PAPER, "--zzzzzz"])
    err = capsys.readouterr().err
    assert info.value.code == 2 and "unrecognized arguments: --zzzzzz" in err and "did you mean" not in err


@pytest.mark.parametrize("argv", [["bounds", "--plant", PAPER], ["schema"]])
def test_a_reader_that_closes_the_pipe_ends_the_command_quietly(argv):
    """`synth bounds | head -1`: no BrokenPipeError traceback, the shell's status of SIGPIPE."""
    synth = Path(sys.executable).with_name("synth")     # the installed entry point, as a user runs it
    p = subprocess.Popen([str(synth), *argv], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, cwd=ROOT)
    assert p.stdout is not None
    p.stdout.close()                    # the reader is gone before the first line
    _, err = p.communicate(timeout=300)
    assert err.decode() == "" and p.returncode in (0, 141), (p.returncode, err.decode())


def test_eval_help_says_where_the_point_format_is_documented(capsys):
    with pytest.raises(SystemExit):
        main(["eval", "--help"])
    out = capsys.readouterr().out
    assert "docs/cli.md" in out and "README" not in out
    assert "the paragraph on `synth eval`" in out
    doc = (ROOT / "docs" / "cli.md").read_text()
    assert "`synth eval` prints" in doc and '"neighbors"' in doc


# ----------------------------------------------------------------------------- the validators' suggestions

CAMPAIGN = "samples: 2\nseed: 1\nhorizon: 1.0\n"


@pytest.mark.parametrize("extra, field, want", [
    ("sampels: 3\n", "sampels", "did you mean 'samples'?"),
    ("draws: {thetta: {dist: uniform, spread: 0.1}}\n", "draws.thetta", "did you mean 'theta'?"),
    ("sweep: {parameters: {beta2.pinff: [0.03, 0.1]}}\n", "sweep.parameters.beta2.pinff", "did you mean 'beta2.pinf'?"),
    ("sweep: {parameters: {law: [paper, low-complexty]}}\n", "sweep.parameters.law", "did you mean 'low-complexity'?"),
])
def test_a_campaign_key_gets_the_spec_validators_suggestion(extra, field, want):
    from synth.campaign.config import parse_config
    from synth.errors import SpecError
    from synth.spec.yamlio import loads_yaml
    with pytest.raises(SpecError) as info:
        parse_config(loads_yaml((CAMPAIGN + extra).encode(), "c.yaml"), "c.yaml")
    assert info.value.field == field and want in str(info.value), str(info.value)


@pytest.mark.parametrize("law, field, want", [
    ("{family: low-complexity, directon: -1}", "law.directon", "did you mean 'direction'?"),
    ("{family: low-complexity, funels: [{p0: 2.4, pinf: 0.1}]}", "law.funels", "did you mean 'funnels'?"),
    ("{famly: low-complexity}", "law.famly", "did you mean 'family'?"),
    ("low-complexty", "law", "did you mean 'low-complexity'?"),
])
def test_a_law_mapping_key_gets_the_spec_validators_suggestion(law, field, want):
    import synth
    from synth.errors import SpecError
    text = (ROOT / "specs" / "paper.yaml").read_text()
    assert "\nlaw:" not in text
    with pytest.raises(SpecError) as info:
        synth.loads_spec(text + f"\nlaw: {law}\n", "p.yaml")
    assert info.value.field == field and want in str(info.value), str(info.value)


@pytest.mark.parametrize("text, want", [
    ("delay: -1\n", ":1, field 'network.delay'"),
    ("delay: [1\n", ":2: malformed YAML"),
    (None, "cannot read the network file"),
])
def test_the_network_file_is_named_as_the_network_file(tmp_path, text, want):
    import synth
    from synth.errors import SpecError
    from synth.spec.network import load_network
    f = tmp_path / "net.yaml"
    if text is not None:
        f.write_text(text)
    with pytest.raises(SpecError) as info:
        load_network(f, synth.load_spec(PAPER).at_order())
    msg = str(info.value)
    assert msg.startswith(f"the network file {f}") and want in msg and "spec" not in msg, msg


# ----------------------------------------------------------------------------- progress bars in logs

def test_a_progress_bar_writes_no_carriage_returns_into_a_log(tmp_path):
    """stderr is a pipe (a log, CI): no bar redrawn with \\r; the run's own lines still come."""
    synth = Path(sys.executable).with_name("synth")
    p = subprocess.run([str(synth), "simulate", "--plant", PAPER, "--case", "case1", "--horizon", "0.5",
                        "--no-figures", "--out", str(tmp_path / "r")], capture_output=True, timeout=600, cwd=ROOT)
    assert p.returncode == 0, p.stderr.decode()
    assert b"\r" not in p.stderr and b"case1" in p.stdout, p.stderr.decode()


def test_every_progress_bar_of_synth_is_drawn_on_a_terminal_only():
    import re
    calls = [(f.relative_to(ROOT), m.group(0)) for f in sorted((ROOT / "synth").rglob("*.py"))
             for m in re.finditer(r"\btqdm\((?:[^()]|\([^()]*\))*\)", f.read_text())]
    assert len(calls) >= 7
    bad = [c for c in calls if "disable=disabled(" not in c[1]]
    assert not bad, bad
