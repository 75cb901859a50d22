"""The command line explains itself: --version, and every option's help says what it does
and its default."""

from __future__ import annotations

import argparse
import inspect
import tomllib
from pathlib import Path

import pytest

import synth
from synth import cli
from synth.simulate import simulate
from synth.simulate.options import DEFAULT_TOLERANCES, SCIPY_TOLERANCES

ROOT = Path(__file__).resolve().parents[1]


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    version = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]["version"]
    assert capsys.readouterr().out.strip() == f"synth {version}" == f"synth {synth.__version__}"


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def help_problems(parser: argparse.ArgumentParser) -> list[str]:
    """Options without help, and optional options taking a value whose help names no default."""
    problems = []
    for command, sub in _subparsers(parser).items():
        for action in sub._actions:
            if not action.option_strings or isinstance(action, argparse._HelpAction):
                continue
            name = f"{command} {action.option_strings[-1]}"
            if not action.help:
                problems.append(f"{name}: no help")
            elif action.nargs != 0 and not action.required and "default" not in action.help:
                problems.append(f"{name}: the help does not say the default")
    return problems


def test_every_option_says_what_it_does_and_its_default():
    assert help_problems(cli._parser()) == []


def test_the_help_check_can_fail():
    top = argparse.ArgumentParser()
    sub = top.add_subparsers()
    s = sub.add_parser("simulate")
    s.add_argument("--rtol", type=float, default=None)
    s.add_argument("--case", default="all", help="the case to run")
    assert help_problems(top) == ["simulate --rtol: no help", "simulate --case: the help does not say the default"]


@pytest.mark.parametrize("index, option", [(0, "rtol"), (1, "atol")])
def test_tolerance_help_quotes_simulates_default(index, option):
    """The CLI leaves the tolerances to simulate() (None: each integrator's own); its help must
    quote the integrators' defaults."""
    assert inspect.signature(simulate).parameters[option].default is None
    cvode, radau = DEFAULT_TOLERANCES["CVODE"][index], SCIPY_TOLERANCES[index]
    sub = _subparsers(cli._parser())["simulate"]
    action = next(a for a in sub._actions if f"--{option}" in a.option_strings)
    assert f"(default: {cvode} for cvode, {radau} for radau)" in action.help


@pytest.mark.parametrize("command, option, default", [
    ("simulate", "--case", "all"), ("simulate", "--integrator", "auto"), ("generate", "--precision", "double"),
    ("eval", "--backend", "casadi")])
def test_choice_help_quotes_the_parsers_default(command, option, default):
    sub = _subparsers(cli._parser())[command]
    action = next(a for a in sub._actions if option in a.option_strings)
    assert action.default == default and f"(default: {default})" in action.help


def test_license_is_an_spdx_string():
    """A license table makes setuptools print dozens of deprecation lines on every install."""
    data = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    assert data["project"]["license"] == "MIT"
    assert any(r.replace(" ", "").startswith("setuptools>=77") for r in data["build-system"]["requires"])
