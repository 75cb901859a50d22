"""Campaigns over the event trigger: sweeps of network.trigger.*, the packets stored per sample, the
packets-against-held map and table, and the refusals (one line each)."""

from __future__ import annotations

import io
import json
import shutil
import sqlite3
from pathlib import Path

import matplotlib.pyplot as plt
import pytest
import yaml

from synth.campaign import load_config, run_campaign, write_report
from synth.campaign.packet_report import packets_figure, packets_markdown
from synth.campaign.store import Store
from synth.cli import main
from synth.errors import SpecError

ROOT = Path(__file__).resolve().parents[1]
TRIGGERED = ROOT / "specs" / "paper_triggered.yaml"
PAPER = ROOT / "specs" / "paper.yaml"
TS = 3.978e-5
HORIZON = 0.02
BASE = f"samples: 1\nseed: 5\nhorizon: {HORIZON}\nbackend: c\ncases: [case2]\ndraws:\n  sample_period: {TS}\n"
GRID = BASE + "sweep:\n  mode: grid\n  parameters:\n    network.trigger.sigma: [0.001, 0.005]\n" \
              "    network.trigger.dwell: [0, 1.0e-3]\n"


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """The 2 x 2 grid of sigma by dwell, one sample of 0.02 s each (every sample the spec's own
    case 2: no draws), run once for the module."""
    tmp = tmp_path_factory.mktemp("trigcamp")
    cfg = load_config(_write(tmp / "c.yaml", GRID))
    run = run_campaign(TRIGGERED, cfg, tmp / "out", workers=1, quiet=True)
    summary = write_report(run.out)
    store = Store(run.out)
    try:
        rows = {(r.params["network"]["trigger"]["sigma"], r.params["network"]["trigger"]["dwell"]): r
                for r in store.rows()}
    finally:
        store.close()
    return run.out, summary, rows


def test_a_trigger_campaign_stores_the_packet_fractions_and_draws_the_map(campaign):
    out, summary, rows = campaign
    assert set(rows) == {(0.001, 0.0), (0.001, 1e-3), (0.005, 0.0), (0.005, 1e-3)}
    assert all(r.held and 0 < r.packet_fraction < 1 for r in rows.values())
    # The swept values reached the runs: a larger sigma sends fewer packets, and a dwell that
    # binds spaces them out (at sigma 0.001 the rule alone sends 0.64 ms apart).
    assert rows[(0.005, 0.0)].packet_fraction < rows[(0.001, 0.0)].packet_fraction
    assert rows[(0.001, 1e-3)].packet_fraction < rows[(0.001, 0.0)].packet_fraction
    assert rows[(0.001, 0.0)].min_interval < 1e-3 <= rows[(0.001, 1e-3)].min_interval + TS / 2
    per = {(d["parameters"]["network.trigger.sigma"], d["parameters"]["network.trigger.dwell"]): d
           for d in summary["per_design"]}
    assert all(per[k]["packet_fraction"] == rows[k].packet_fraction and per[k]["hold_rate"] == 1 for k in rows)
    assert (out / "packets_map.png").stat().st_size > 1000
    md = (out / "packets.md").read_text()
    assert "(packets_map.png)" in md
    table = [ln for ln in md.splitlines() if ln.startswith("| ") and ln[2].isdigit()]
    assert len(table) == 4 and all("| 1/1 | 1.00 |" in ln for ln in table)
    assert f"| {100 * rows[(0.001, 0.0)].packet_fraction:.3g} % |" in table[0]
    # Deterministic: the map and the table drawn again from the summary are the same bytes.
    assert packets_markdown(summary["per_design"], HORIZON, "paper_triggered.yaml") == md
    drawn: dict[str, bytes] = {}

    def save(fig, name):
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
        plt.close(fig)
        drawn[name] = buf.getvalue()

    packets_figure(summary["per_design"], save, plt)
    assert drawn == {"packets_map.png": (out / "packets_map.png").read_bytes()}


def test_the_stored_fraction_is_the_simulate_summary_of_that_point(campaign, tmp_path):
    _out, _summary, rows = campaign
    text = TRIGGERED.read_text()
    text = text.replace("  horizon: 20\n", f"  horizon: {HORIZON}\n")
    text = text.replace("trigger: {rule: relative, sigma: 0.02, floor: 1.0e-4}",
                        "trigger: {rule: relative, sigma: 0.001, floor: 1.0e-4, dwell: 1.0e-3}")
    assert "dwell: 1.0e-3" in text and f"horizon: {HORIZON}" in text
    spec = _write(tmp_path / "point.yaml", text)
    res = tmp_path / "res"
    assert main(["simulate", "--plant", str(spec), "--case", "case2", "--sample-period", repr(TS),
                 "--out", str(res), "--quiet", "--no-figures"]) == 0
    edges = json.loads((res / "summary.json").read_text())["cases"]["case2"]["network"]["edges"]
    trig = [e for e in edges if "periodic" in e]
    assert len(trig) == 3
    row = rows[(0.001, 1e-3)]
    assert row.packet_fraction == sum(e["sent"] for e in trig) / sum(e["periodic"] for e in trig)
    assert row.min_interval == min(e["min_interval"] for e in trig)


def test_the_replay_spec_carries_the_swept_trigger(campaign):
    out, summary, _rows = campaign
    w = summary["worst"]["eps_over_beta2"]
    spec = yaml.safe_load((out / "replay" / f"point{w['point']}_sample{w['sample']}.yaml").read_text())
    params = summary["per_design"][w["point"]]["parameters"]
    trig = spec["simulation"]["network"]["trigger"]
    assert trig == {"rule": "relative", "sigma": params["network.trigger.sigma"], "floor": 1e-4,
                    "dwell": params["network.trigger.dwell"]}


@pytest.mark.parametrize(("spec", "sweep", "field", "words"), [
    (TRIGGERED, "network.trigger.sigm: [0.1]", "sweep.parameters.network.trigger.sigm", "network.trigger.sigma"),
    (TRIGGERED, "network.trigger.dwell: [-1]", "sweep.parameters.network.trigger.dwell", ">= 0"),
    (PAPER, "network.trigger.sigma: [0.1]", "sweep.parameters.network.trigger.sigma", "triggers no edge"),
    (TRIGGERED, "network.trigger.threshold: [0.1]", "sweep.parameters.network.trigger.threshold",
     "uses rule relative"),
    (TRIGGERED, "network.trigger.floor: [0, 1.0e-4]", "sweep.parameters.network.trigger.floor", "Zeno"),
])
def test_a_bad_trigger_sweep_is_one_line(tmp_path, capsys, spec, sweep, field, words):
    cfg = _write(tmp_path / "c.yaml", BASE + f"sweep:\n  parameters:\n    {sweep}\n")
    out = tmp_path / "out"
    assert main(["campaign", "--plant", str(spec), "--config", str(cfg), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and field in err and words in err, err
    assert not out.exists() or not any(out.iterdir())       # refused before anything was stored


def test_a_store_of_the_format_before_the_packets_is_refused_in_one_line(campaign, tmp_path, capsys):
    out, _summary, _rows = campaign
    old = tmp_path / "old"
    shutil.copytree(out, old)
    db = sqlite3.connect(old / "campaign.sqlite")
    for col in ("packet_fraction", "min_interval"):
        db.execute(f"ALTER TABLE samples DROP COLUMN {col}")
    db.execute("UPDATE meta SET value = 'synth campaign store 3' WHERE key = 'format'")
    db.commit()
    db.close()
    with pytest.raises(SpecError, match="format 3, without the packet columns"):
        write_report(old)
    cfg = _write(tmp_path / "c.yaml", GRID)
    assert main(["campaign", "--plant", str(TRIGGERED), "--config", str(cfg), "--out", str(old), "--resume",
                 "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "older synth (format 3" in err
