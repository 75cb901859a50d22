"""Campaigns that sweep the tracking-law family (``sweep.parameters.law``): the config's checks,
the refusal of a family the spec cannot serve, and the family carried into the store and the replay."""

from __future__ import annotations

from pathlib import Path

import pytest

from synth import families
from synth.campaign import load_config, run_campaign, write_report
from synth.campaign.config import parse_config
from synth.campaign.draws import apply_design, design_points
from synth.campaign.stored import parameters
from synth.cli import main
from synth.errors import SpecError
from synth.spec.model import load_spec
from synth.spec.yamlio import loads_yaml

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"                       # no gain: on any agent
KNOWN_GAIN = ROOT / "specs" / "compare" / "ppc-known-gain.yaml"   # every agent has gain:

SWEEP = "samples: 1\nseed: 3\nhorizon: 0.05\ncases: [case1]\nsweep:\n  parameters:\n    law: {laws}\n"


def _parse(text: str):
    return parse_config(loads_yaml(text.encode(), "c.yaml"), "c.yaml")


def _cfg(tmp: Path, text: str) -> Path:
    p = tmp / "c.yaml"
    p.write_text(text)
    return p


def test_law_is_a_sweep_parameter_over_family_names():
    cfg = _parse(SWEEP.format(laws="[paper, nussbaum]"))
    assert [p["law"] for p in design_points(cfg)] == ["paper", "nussbaum"]
    own = {"family": "low-complexity", "direction": -1}
    assert apply_design({"law": own, "agents": []}, {"law": "nussbaum"})["law"] == "nussbaum"
    # The spec's own parameters stay for the family it names; a spec without law: is the paper's.
    assert apply_design({"law": own, "agents": []}, {"law": "low-complexity"})["law"] == own
    assert "law" not in apply_design({"agents": []}, {"law": "paper"})


@pytest.mark.parametrize(("laws", "words"), [
    ("[paper, no-such-law]", ["'no-such-law' is not a law family", ", ".join(families.names())]),
    ("[1]", ["is not a law family"]),
    ("[paper, paper]", ["lists a value twice"]),
])
def test_a_bad_law_list_names_the_field(laws, words):
    with pytest.raises(SpecError) as exc:
        _parse(SWEEP.format(laws=laws))
    assert exc.value.field == "sweep.parameters.law" and exc.value.line == 7
    assert all(w in str(exc.value) for w in words) and "\n" not in str(exc.value)


def test_a_random_sweep_takes_laws_from_a_list_only():
    text = "samples: 1\nseed: 1\nhorizon: 1\nsweep:\n  mode: random\n  parameters:\n    law: {low: 1, high: 2}\n"
    with pytest.raises(SpecError, match="list of law family names"):
        _parse(text)
    cfg = _parse("samples: 1\nseed: 1\nhorizon: 1\nsweep:\n  mode: random\n  points: 4\n  parameters:\n"
                 "    law: [paper, nussbaum]\n")
    assert {p["law"] for p in design_points(cfg)} <= {"paper", "nussbaum"}


def test_a_family_that_needs_the_known_gain_is_refused_on_a_spec_without_it(tmp_path, capsys):
    cfg = _cfg(tmp_path, SWEEP.format(laws="[paper, tuning-functions]"))
    out = tmp_path / "out"
    assert main(["campaign", "--plant", str(PAPER), "--config", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert "tuning-functions" in err and "agents[0] (agent1).gain is missing" in err
    assert "sweep.parameters.law" in err and not out.exists()


def test_the_swept_law_is_stored_and_replayed(tmp_path):
    cfg = load_config(_cfg(tmp_path, SWEEP.format(laws="[paper, ppc-known-gain]")))
    out = tmp_path / "out"
    run = run_campaign(KNOWN_GAIN, cfg, out, workers=1, quiet=True)
    assert run.ran == run.total == 2
    summary = write_report(out)
    per = summary["per_design"]
    assert {d["parameters"]["law"] for d in per} == {"paper", "ppc-known-gain"}
    assert (out / "per_design.png").is_file()          # a column per law (tests/test_campaign_figures.py)
    assert (out / "worst_per_design.png").is_file()    # a row per law
    # Each sample's replay spec is a valid spec under its own law.
    replays = sorted((out / "replay").glob("*.yaml"))
    assert replays and {load_spec(p).law for p in replays} <= {"paper", "ppc-known-gain"}


def test_a_stored_law_must_be_text():
    bad = lambda msg, fld: SpecError(msg, field=fld)
    assert parameters({"law": "nussbaum"}, bad, "designs.params") == {"law": "nussbaum"}
    with pytest.raises(SpecError, match="not the name of a law family"):
        parameters({"law": 3.0}, bad, "designs.params")
