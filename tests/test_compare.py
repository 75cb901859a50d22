"""synth compare: the specs' checks, the rows and their keys, the paper row against synth simulate,
the overlays, and the atomic output folder."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from synth import cli
from synth.compare import compare, metrics, target
from synth.compare.specs import first_difference

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "specs" / "compare"
HORIZON = 0.4        # short: the rows' keys and the agreement with simulate do not need 20 s
KEYS = {"law", "case", "held", "peak_u", "rms_u", "tv_u", "worst_eps_ratio", "worst_zbar_ratio", "ise",
        "settle_s", "ops", "text_bytes", "pil_instructions", "safe_ts"}


def _copy(tmp: Path, name: str, edit=None, as_name: str | None = None) -> Path:
    text = (STUDY / f"{name}.yaml").read_text()
    if edit is not None:
        text = edit(text)
    p = tmp / (as_name or f"{name}.yaml")
    p.write_text(text)
    return p


def _refused(capsys, argv) -> str:
    assert cli.main(["compare", *map(str, argv), "--host-only", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "out"
    r = compare([STUDY / "ppc-known-gain.yaml", STUDY / "paper.yaml"], case="case1", out=out, horizon=HORIZON,
                on_target=False)
    return r, out


def test_the_shipped_study_is_one_plant_under_every_family():
    from synth import families
    from synth.compare.specs import load_compared
    specs = load_compared(sorted(STUDY.glob("*.yaml")))
    assert {s.law for s in specs} <= set(families.names())
    assert {"paper", "tuning-functions", "nussbaum", "ppc-known-gain", "low-complexity"} <= {s.law for s in specs}


@pytest.mark.parametrize("limit", [100, 1000])
def test_the_limit_study_is_the_shipped_study_with_u_max_and_every_allowed_strategy(limit):
    # specs/compare/limits/u<L>/ (docs/compare.md, "Under an actuator limit"): each file is its
    # family's specs/compare/ file with u_max: L and law: changed, nothing else; and every strategy
    # docs/saturation.md allows is there once.
    from synth.compare.specs import first_difference as diff
    from synth.compare.specs import load_compared
    from synth.spec.yamlio import load_yaml
    folder = STUDY / "limits" / f"u{limit}"
    specs = load_compared(sorted(folder.glob("*.yaml")))
    allowed = {"paper": ["auxiliary", "smooth"], "nussbaum": ["auxiliary", "smooth"],
               "tuning-functions": ["auxiliary"], "ppc-known-gain": ["auxiliary"],
               "command-filtered": ["auxiliary"], "low-complexity": []}
    want = sorted(x for f, ss in allowed.items() for x in [f, *(f"{f}+{s}" for s in ss)])
    assert sorted(s.law for s in specs) == want
    for path in folder.glob("*.yaml"):
        data = load_yaml(path)[0]
        family = data["law"] if isinstance(data["law"], str) else data["law"]["family"]
        base = load_yaml(STUDY / f"{family}.yaml")[0]
        assert data.pop("u_max") == limit
        for k in ("law", "name", "description"):
            data.pop(k)
            base.pop(k)
        assert diff(base, data) is None, path.name


def test_a_spec_that_differs_in_the_plant_is_refused_naming_file_and_field(tmp_path, capsys):
    a = _copy(tmp_path, "paper")
    b = _copy(tmp_path, "nussbaum", lambda t: t.replace("c: [2, 2]", "c: [3, 3]"))
    err = _refused(capsys, [a, b])
    assert "nussbaum.yaml" in err and "make agents[1].c[0] the same as there" in err


def test_a_different_simulation_section_is_refused(tmp_path, capsys):
    a = _copy(tmp_path, "paper")
    b = _copy(tmp_path, "nussbaum", lambda t: t.replace("horizon: 20", "horizon: 10"))
    err = _refused(capsys, [a, b])
    assert "nussbaum.yaml" in err and "simulation.horizon" in err


def test_the_same_law_twice_and_the_same_file_twice_are_refused(tmp_path, capsys):
    a = _copy(tmp_path, "paper")
    b = _copy(tmp_path, "paper", as_name="paper_again.yaml")
    err = _refused(capsys, [a, b])
    assert "paper_again.yaml" in err and "law: paper" in err and "one spec per law family" in err
    err = _refused(capsys, [a, a])
    assert "given twice" in err


def test_name_description_law_and_gain_may_differ():
    assert first_difference({"name": 1, "agents": [{"c": 1}]}, {"name": 1, "agents": [{"c": 1.0}]}) is None
    assert first_difference({"agents": [{"c": 1}]}, {"agents": [{"c": 2}]}) == "agents[0].c"
    assert first_difference({"a": True}, {"a": 1}) == "a"
    assert first_difference({"a": 1}, {"a": 1, "b": 2}) == "b"


def test_rows_keys_and_order(run):
    r, out = run
    doc = json.loads((out / "compare.json").read_text())
    assert doc == json.loads(json.dumps(r.doc))
    assert [(row["law"], row["case"]) for row in doc["rows"]] == [("paper", "case1"), ("ppc-known-gain", "case1")]
    for row in doc["rows"]:
        assert KEYS <= set(row)
        assert row["held"] is True and row["ops"] > 0
        assert row["text_bytes"] is None and "text_bytes" in row["notes"]
    assert "/" not in json.dumps([s["file"] for s in doc["specs"]])
    assert str(out.parent) not in (out / "compare.json").read_text()      # no absolute paths
    md = (out / "compare.md").read_text()
    assert "| paper | case1 | yes |" in md and "| ppc-known-gain | case1 | yes |" in md


def test_the_paper_rows_peak_u_is_synth_simulates(run, tmp_path):
    r, _ = run
    sim_out = tmp_path / "sim"
    assert cli.main(["simulate", "--plant", str(STUDY / "paper.yaml"), "--case", "case1", "--horizon",
                     str(HORIZON), "--out", str(sim_out), "--quiet", "--no-figures"]) == 0
    summary = json.loads((sim_out / "summary.json").read_text())
    want = max(a["peak_u"] for a in summary["cases"]["case1"]["agents"].values())
    got = next(row["peak_u"] for row in r.doc["rows"] if row["law"] == "paper")
    assert got == pytest.approx(want, rel=1e-6)


def test_the_overlay_is_written(run):
    _, out = run
    png = out / "overlay_case1.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert sorted(p.name for p in out.iterdir()) == ["compare.json", "compare.md", "overlay_case1.png"]


@pytest.mark.parametrize("exc", [RuntimeError("disk on fire"), KeyboardInterrupt()])
def test_nothing_is_left_when_writing_fails_or_is_interrupted(tmp_path, monkeypatch, exc):
    import synth.compare.overlay as overlay

    def boom(*a, **k):
        raise exc
    monkeypatch.setattr(overlay, "overlay_figure", boom)
    out = tmp_path / "out"
    with pytest.raises(type(exc)):
        compare([STUDY / "paper.yaml"], case="case1", out=out, horizon=0.05, on_target=False)
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if "synth-new" in p.name or "synth-old" in p.name] == []


def test_a_folder_with_foreign_files_is_refused_before_any_work(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    err = _refused(capsys, [STUDY / "paper.yaml", "--out", out])
    assert "did not write" in err and (out / "mine.txt").read_text() == "keep me"


def test_an_earlier_comparison_is_replaced(run, tmp_path):
    _, first = run
    out = tmp_path / "out"
    shutil.copytree(first, out)
    compare([STUDY / "paper.yaml"], case="case1", out=out, horizon=0.05, on_target=False)
    assert [row["law"] for row in json.loads((out / "compare.json").read_text())["rows"]] == ["paper"]


def test_settle_time_and_rms():
    t = np.linspace(0.0, 4.0, 401)
    eps = np.where(t < 1.0, 0.5, 0.01)
    assert metrics.settle_time(t, eps, 0.03) == pytest.approx(1.0)
    assert metrics.settle_time(t, np.full_like(t, 0.5), 0.03) is None
    assert metrics.settle_time(t, np.zeros_like(t), 0.03) == 0.0
    assert metrics.rms(t, np.sin(2 * np.pi * t)) == pytest.approx(np.sqrt(0.5), rel=1e-3)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
                    reason="needs arm-none-eabi-gcc and qemu-system-arm")
def test_text_bytes_and_instructions_on_the_cortex_m4():
    from synth.law.backstepping import derive
    from synth.spec.model import as_design
    law = derive(as_design(STUDY / "ppc-known-gain.yaml"))
    text, why = target.text_bytes(law)
    assert why is None and 500 < text < 100_000
    ins, why = target.pil_instructions(law, "case1", None)
    assert why is None and 100 < ins < 1_000_000


def test_the_firmware_figures_are_null_with_a_reason_without_the_tools(monkeypatch):
    from synth.law.backstepping import derive
    from synth.spec.model import as_design
    monkeypatch.setattr(target.shutil, "which", lambda tool: None)
    law = derive(as_design(STUDY / "ppc-known-gain.yaml"))
    assert target.text_bytes(law) == (None, "arm-none-eabi-gcc not found")
    assert target.pil_instructions(law, "case1", None)[0] is None


def test_the_same_specs_give_the_same_compare_json(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        compare([STUDY / "tuning-functions.yaml"], case="case1", out=out, horizon=0.05, on_target=False)
    assert (a / "compare.json").read_bytes() == (b / "compare.json").read_bytes()
    assert (a / "compare.md").read_bytes() == (b / "compare.md").read_bytes()


def test_the_cli_prints_the_table_and_searches_the_sample_period(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["compare", str(STUDY / "ppc-known-gain.yaml"), "--case", "case1", "--horizon", "0.1",
                     "--host-only", "--sample-period-search", "--out", str(out), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "| ppc-known-gain | case1 | yes |" in printed and "safe Ts" in printed
    row = json.loads((out / "compare.json").read_text())["rows"][0]
    assert 0 < row["safe_ts"] <= 0.1


@pytest.mark.slow
def test_the_shipped_study_over_the_full_horizon(tmp_path):
    """The command of the docs on case 1 (host only): a row per spec, and the paper row's peak |u|
    (3.5e10, the Nussbaum search) is synth simulate's to 1e-6."""
    specs = sorted(STUDY.glob("*.yaml"))
    out = tmp_path / "out"
    assert cli.main(["compare", *map(str, specs), "--case", "case1", "--out", str(out), "--host-only",
                     "--quiet"]) == 0
    doc = json.loads((out / "compare.json").read_text())
    assert len(doc["rows"]) == len(specs) and doc["horizon"] == 20.0
    sim = tmp_path / "sim"
    cli.main(["simulate", "--plant", str(STUDY / "paper.yaml"), "--case", "case1", "--out", str(sim), "--quiet",
              "--no-figures"])
    summary = json.loads((sim / "summary.json").read_text())
    want = max(a["peak_u"] for a in summary["cases"]["case1"]["agents"].values())
    paper = next(r for r in doc["rows"] if r["law"] == "paper")
    assert want > 1e9 and paper["peak_u"] == pytest.approx(want, rel=1e-6) and paper["held"]


@pytest.mark.slow
def test_a_sigint_mid_run_exits_130_and_writes_nothing(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time
    script = Path(sys.executable).parent / "synth"
    if not script.exists():
        pytest.skip("the synth console script is not installed")
    proc = subprocess.Popen([str(script), "compare", *map(str, sorted(STUDY.glob("*.yaml"))), "--out", "out",
                             "--host-only", "--quiet"], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(4.0)                    # in the derivations or the first simulations (the run takes minutes)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (proc.returncode, err) == (130, "synth: interrupted\n")
    assert [n for n in os.listdir(tmp_path) if not n.endswith(".synth-lock")] == []


def test_operations_count_every_computed_output_and_no_unused_input():
    """ops must not shrink as a law gains state inputs its outputs leave unread (the
    subtracting counter gave command-filtered's u 2 operations)."""
    import casadi as ca

    from synth.law.backstepping import operations
    x, w = ca.SX.sym("x"), ca.SX.sym("w", 9)
    f = ca.Function("f", [x, w], [x * x + 1, ca.sin(x)], ["x", "w"], ["u", "v"])
    assert operations(f, ("u",)) == 3              # x*x, the constant 1, the sum
    assert operations(f, ("u", "v")) == 4
