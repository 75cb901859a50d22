"""What `synth simulate` says and keeps: a verdict per case, and the other cases' results.

A stop at the solver's step cap with every ratio below 1 decides nothing: it is "undecided
(step limit)", not a broken bound. A run of one case into a folder that holds another case's
results keeps them.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import synth
from synth.errors import OutputError
from synth.pil import pil
from synth.simulate import simulate
from synth.simulate.records import (
    VERDICT_BROKEN,
    VERDICT_OK,
    VERDICT_STEP_LIMIT,
    AgentSummary,
    CaseResult,
    Failure,
    SolverStats,
)
from synth.simulate.results import format_result, write_results

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.fixture(scope="module")
def design():
    return synth.load_spec(PAPER).at_order()


@pytest.fixture(scope="module")
def law(design):
    return synth.derive(design)


def _case(failure, ratio):
    a = AgentSummary("a1", ratio, 0.1, 0.1, 0.1, 1.0, 0.1, 0.01)
    return CaseResult("c", "c", SolverStats("Radau", 0, 0, 0, 30, 0.0), failure, None, (a,))  # type: ignore[arg-type]


def test_the_verdicts():
    limit = Failure("step limit", "a1", 1.0, "zeta_track = eps/beta_2", "stopped after 30 solver steps")
    assert _case(None, 0.5).verdict == VERDICT_OK
    assert _case(limit, 0.5).verdict == VERDICT_STEP_LIMIT == "undecided (step limit)"
    assert _case(limit, 1.2).verdict == VERDICT_BROKEN            # broken before the cap was reached
    assert _case(None, 1.2).verdict == VERDICT_BROKEN
    assert _case(Failure("funnel left", "a1", 1.0, None, "left"), 0.5).verdict == VERDICT_BROKEN


def test_a_step_limit_stop_is_undecided_not_broken(tmp_path, design, law):
    out = tmp_path / "res"
    r = simulate(design, case="case1", law=law, quiet=True, backend="casadi", max_steps=30, out=out, figures=False)
    assert r.cases[0].failure.kind == "step limit" and r.exit_status == 1
    text = format_result(r)
    assert "case1 (casadi): undecided (step limit);" in text and "BROKEN" not in text
    assert "stopped after 30 solver steps" in text
    c = json.loads((out / "summary.json").read_text())["cases"]["case1"]
    assert c["verdict"] == "undecided (step limit)" and c["ok"] is False
    ratios = [v for a in c["agents"].values() for k, v in a.items() if k.endswith(("rho", "beta1", "beta2", "beta"))]
    assert len(ratios) == 16 and max(ratios) < 1


def _run(design, law, case, out, **kw):
    return simulate(design, case=case, law=law, quiet=True, backend="casadi", horizon=0.05, out=out,
                    figures=False, **kw)


def test_a_run_of_one_case_keeps_the_other_cases_results(tmp_path, design, law):
    out = tmp_path / "res"
    _run(design, law, "case1", out)
    before = (out / "case1.npz").read_bytes(), (out / "case1.csv").read_bytes()
    entry1 = json.loads((out / "summary.json").read_text())["cases"]["case1"]
    r = _run(design, law, "case2", out)
    assert r.kept == ("case1",) and "kept 1 case of an earlier run: case1" in format_result(r)
    assert {p.name for p in out.iterdir()} == {"case1.npz", "case1.csv", "case2.npz", "case2.csv", "summary.json"}
    assert ((out / "case1.npz").read_bytes(), (out / "case1.csv").read_bytes()) == before
    s = json.loads((out / "summary.json").read_text())
    assert list(s["cases"]) == ["case1", "case2"] and s["cases"]["case1"] == entry1
    assert s["ok"] is (entry1["ok"] and s["cases"]["case2"]["ok"])
    # rerunning case1 replaces it and keeps case2; nothing is left beside the folder
    entry2 = s["cases"]["case2"]
    r = _run(design, law, "case1", out, max_steps=5)
    s = json.loads((out / "summary.json").read_text())
    assert r.kept == ("case2",) and list(s["cases"]) == ["case1", "case2"]
    assert s["cases"]["case1"]["verdict"] == "undecided (step limit)" and s["cases"]["case2"] == entry2
    assert s["ok"] is False
    assert sorted(p.name for p in tmp_path.iterdir()) == [".res.synth-lock", "res"]


def test_other_cases_of_another_kind_of_run_are_refused_not_dropped(tmp_path, design, law):
    out = tmp_path / "res"
    _run(design, law, "case1", out)
    before = sorted((p.name, p.read_bytes()) for p in out.iterdir())
    with pytest.raises(OutputError, match=r"1 case \(case1\) of a run with another sample period; .*--case all"):
        _run(design, law, "case2", out, sample_period=0.01)
    assert sorted((p.name, p.read_bytes()) for p in out.iterdir()) == before
    # all of the previous run's cases redone: nothing to keep, so the new run replaces it
    r = _run(design, law, "all", out, sample_period=0.01)
    assert r.kept == () and json.loads((out / "summary.json").read_text())["sample_period"] == 0.01


def test_a_case_name_that_is_not_plain_is_refused(tmp_path, design, law):
    out = tmp_path / "res"
    _run(design, law, "case1", out)
    s = json.loads((out / "summary.json").read_text())
    s["cases"]["../../victim"] = s["cases"]["case1"]
    (out / "summary.json").write_text(json.dumps(s))
    with pytest.raises(OutputError, match="not a plain name"):
        _run(design, law, "case2", out)
    assert not (tmp_path.parent / "victim.npz").exists()


def test_the_pil_block_keeps_its_other_cases_too(tmp_path, design, law):
    out = tmp_path / "res"
    pil = {"target": "qemu", "precision": "float", "sample_period": 0.01, "agents_on_target": ["agent1"]}
    for case in ("case1", "case2"):
        r = _run(design, law, case, None)
        write_results(r, out, figures=False, extra={"pil": {**pil, "cases": {case: {"simulated_s": 0.05}}}})
    s = json.loads((out / "summary.json").read_text())
    assert list(s["cases"]) == list(s["pil"]["cases"]) == ["case1", "case2"]
    r = _run(design, law, "case1", None)
    with pytest.raises(OutputError, match="another PIL set-up"):
        write_results(r, out, figures=False, extra={"pil": {**pil, "precision": "double", "cases": {}}})
    with pytest.raises(OutputError, match="another PIL set-up"):       # a plain simulate beside PIL results
        _run(design, law, "case1", out)


@pytest.mark.skipif(shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None,
                    reason="arm-none-eabi-gcc or qemu-system-arm not on PATH")
def test_pil_refuses_up_front_beside_another_set_ups_cases(tmp_path, design, law, monkeypatch):
    import synth.pil.session as session
    out = tmp_path / "res"
    _run(design, law, "case1", out)                   # plain simulate results
    monkeypatch.setattr(session, "build_image", lambda *a, **k: pytest.fail("built before the refusal"))
    with pytest.raises(OutputError, match="PIL set-up"):
        pil(design, 1e-3, case="case2", horizon=0.01, out=out)


def test_results_that_do_not_record_their_spec_are_not_mixed_in(tmp_path, design, law):
    out = tmp_path / "res"
    _run(design, law, "case1", out)
    s = json.loads((out / "summary.json").read_text())
    del s["spec_digest"]
    (out / "summary.json").write_text(json.dumps(s))
    with pytest.raises(OutputError, match="another spec, which its summary.json does not record"):
        _run(design, law, "case2", out)
