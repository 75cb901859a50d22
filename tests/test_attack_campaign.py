"""A campaign with draws.noise and a network is refused up front (every sample used to run as an
error), and a campaign where samples ended in an error does not exit 0 ("0/1 held")."""

from __future__ import annotations

from pathlib import Path

import pytest

import synth.campaign as campaign
from synth import cli
from synth.campaign import load_config
from synth.campaign.run import plan
from synth.errors import SpecError

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
BASE = "samples: 1\nseed: 3\nhorizon: 0.02\nbackend: c\ncases: [case2]\n"


def _config(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "c.yaml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("extra,where", [
    ("draws:\n  sample_period: 4.0e-5\n  noise: {sigma: 0.01}\n  network: {delay: 1.0e-4}\n", "draws.network"),
    ("draws:\n  sample_period: 4.0e-5\n  noise: {sigma: 0.01}\nsweep:\n  parameters:\n    network.delay: [0, 1.0e-4]\n",
     "sweep.parameters.network.delay")])
def test_noise_with_a_network_is_refused_before_any_sample(tmp_path, capsys, extra, where):
    cfg_path = _config(tmp_path, BASE + extra)
    with pytest.raises(SpecError, match="draws.noise") as info:
        plan(PAPER, load_config(cfg_path))
    assert where in str(info.value)
    out = tmp_path / "out"
    code = cli.main(["campaign", "--plant", str(PAPER), "--config", str(cfg_path), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "draws.noise" in err[0], err
    assert not out.exists()


def test_noise_alone_still_plans(tmp_path):
    cfg = load_config(_config(tmp_path, BASE + "draws:\n  sample_period: 4.0e-5\n  noise: {sigma: 0.01}\n"))
    assert len(list(plan(PAPER, cfg).draws)) == 1


def test_a_campaign_whose_samples_errored_does_not_exit_0(tmp_path, monkeypatch, capsys):
    class Ran:
        out, lost = tmp_path, 0
    # The report's format: a sample that could not run is an error, counted apart from failures.
    summary = {"samples": 1, "held": 0, "failed": 0, "errors": 1, "error_messages": ["refused"],
               "hold_rate": None, "wilson95": [0.0, 1.0], "failures": {}}
    monkeypatch.setattr(campaign, "run_campaign", lambda *a, **k: Ran())
    monkeypatch.setattr(campaign, "write_report", lambda out: summary)
    cfg_path = _config(tmp_path, BASE + "draws:\n  sample_period: 4.0e-5\n")
    code = cli.main(["campaign", "--plant", str(PAPER), "--config", str(cfg_path), "--quiet"])
    captured = capsys.readouterr()
    assert code == 1 and "1 sample could not run" in captured.out
    assert "1 sample of the campaign could not run: refused" in captured.err
    summary.update(failed=1, errors=0, error_messages=[], hold_rate=0.0,
                   failures={"funnel left": 1})          # a sample that ran and failed is a result
    assert cli.main(["campaign", "--plant", str(PAPER), "--config", str(cfg_path), "--quiet"]) == 0
