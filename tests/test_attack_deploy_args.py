"""Tracebacks found by the attack run, each now one line with exit 2 (or a proper warning line):
`deploy-test --sample-period 5e-324` (OverflowError), `--sample-period 10` (a reshape ValueError
once the host's run had stopped at its first sample), and a raw Python StepLimitWarning (file,
line and source of the warn call) from compare."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from synth import cli
from synth.simulate.integrator import StepLimitWarning
from tests.test_dds_nodes import needs_dds

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.mark.parametrize("period,horizon", [("5e-324", "0.02"), ("1e-300", "0.02"), ("30", "20")])
def test_deploy_test_refuses_a_period_simulate_refuses_in_one_line(capsys, period, horizon):
    code = cli.main(["deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", period,
                     "--horizon", horizon])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "--sample-period" in err[0], err


@needs_dds
@pytest.mark.slow
def test_deploy_test_at_a_period_whose_first_step_fails_reports_it(capsys):
    code = cli.main(["deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", "10",
                     "--horizon", "20", "--timeout", "120"])
    out = capsys.readouterr().out
    assert code == 1 and "the host's run stopped" in out, out


def test_a_warning_during_a_command_is_one_synth_line(monkeypatch, capsys):
    def noisy(args):
        warnings.warn("case2: the step size suggests 3e+07 steps", StepLimitWarning, stacklevel=2)
        return 0
    monkeypatch.setitem(cli.HANDLERS, "compare", noisy)
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        assert cli.main(["compare", str(PAPER)]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["synth: warning: case2: the step size suggests 3e+07 steps"], err
