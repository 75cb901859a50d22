"""A sampled run (host or PIL) never passes its horizon, and each PIL case reports its own wall time.

At --horizon 0.05 --sample-period 3.7e-3 the sample count was round(13.5) = 14: 0.0518 s simulated.
It is now the whole periods that fit (13, 0.0481 s), with an exact multiple kept whole.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import synth
from synth.cli import main
from synth.simulate import simulate
from synth.simulate.options import sample_count

PAPER = Path(__file__).resolve().parents[1] / "specs" / "paper.yaml"


def test_sample_count_fits_in_the_horizon():
    assert sample_count(3.7e-3, 0.05) == 13
    assert sample_count(2e-5, 0.02) == 1000            # 0.02 / 2e-5 is 999.9999999999999 in floating point
    assert sample_count(0.1, 0.3) == 3 and sample_count(0.3, 0.3) == 1 and sample_count(0.2, 0.3) == 1
    for ts in (1e-4, 3e-4, 7e-3, 0.013):
        assert sample_count(ts, 1.0) * ts <= 1.0 * (1 + 1e-9) < (sample_count(ts, 1.0) + 1) * ts


def test_the_host_sampled_run_stops_at_the_last_sample_inside_the_horizon(tmp_path):
    design = synth.load_spec(PAPER).at_order()
    law = synth.derive(design)
    r = simulate(design, case="case1", law=law, quiet=True, backend="casadi", horizon=0.05, sample_period=3.7e-3,
                 out=tmp_path / "res", figures=False)
    c = r.cases[0]
    assert c.failure is None and c.stats.steps == 13
    assert c.trajectory.t[-1] == pytest.approx(13 * 3.7e-3) and c.trajectory.t[-1] <= 0.05
    assert json.loads((tmp_path / "res" / "summary.json").read_text())["cases"]["case1"]["t_end"] <= 0.05


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not on PATH")
def test_pil_stays_in_the_horizon_and_times_each_case(tmp_path, capsys):
    out = tmp_path / "pil"
    rc = main(["pil", "--plant", str(PAPER), "--case", "all", "--sample-period", "3.7e-3", "--horizon", "0.05",
               "--out", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert rc == 0, text
    b = json.loads((out / "summary.json").read_text())["pil"]
    for name in ("case1", "case2"):
        c = b["cases"][name]
        assert c["agreement"]["samples_compared"] == 13
        assert c["simulated_s"] == pytest.approx(13 * 3.7e-3) and c["simulated_s"] <= 0.05
        assert 0 < c["wall_s"]["pil"] < b["wall_s"]["pil"] and 0 < c["wall_s"]["host"] <= b["wall_s"]["host"]
        line = next(ln for ln in text.splitlines() if ln.startswith(f"{name}: "))
        assert f"PIL wall {c['wall_s']['pil']:.3g} s for 0.0481 s simulated" in line
    assert sum(c["wall_s"]["pil"] for c in b["cases"].values()) <= b["wall_s"]["pil"]
