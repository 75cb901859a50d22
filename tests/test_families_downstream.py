"""A law without a Nussbaum gain (no chi in its C state), and one with controller states of its
own (command-filtered: w in its C state), through every simulation path: the continuous loop's
fast C right-hand side, the sampled loop and a networked sampled run."""

from __future__ import annotations

from pathlib import Path

import pytest

from synth.simulate import simulate

SPEC = Path(__file__).resolve().parent / "data" / "families_n3.yaml"   # law: tuning-functions


@pytest.mark.parametrize("law", ["tuning-functions", "command-filtered"])
@pytest.mark.parametrize("options", [
    {},
    {"sample_period": 1e-3},
    {"sample_period": 1e-3, "sampled_loop": "python"},
    {"sample_period": 1e-3, "network": {"delay": 1.0e-4, "seed": 2}},
])
def test_a_chi_free_law_runs_in_every_loop(options, law, tmp_path):
    spec = tmp_path / "fam3.yaml"
    spec.write_text(SPEC.read_text().replace("law: tuning-functions", f"law: {law}", 1))
    r = simulate(spec, case="all", horizon=0.05, quiet=True, figures=False, **options)
    assert r.cases and all(c.failure is None for c in r.cases)
    for c in r.cases:
        assert all(a.peak_chi == 0.0 for a in c.summary)          # no Nussbaum state: chi stays 0
        assert all(0 < a.peak_u < float("inf") for a in c.summary)
