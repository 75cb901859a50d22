"""Issue 9, section 1: the filter input nu_i in the proof's form (default) or eq. (7) as printed.

The proof of Theorem 1 (eqs. 9 and 12) uses nu_i = -(c_i/rho) M_i O_i with M_i = 1/(1 - zeta^2)
and O_i = ln((1+zeta)/(1-zeta)); eq. (7) prints O_i / M_i. ``filter_law: printed`` reproduces
the print, and everything synth writes about the law says that Theorem 1 does not cover it.
specs/counterexample_filter.yaml is a network on which the printed form leaves the funnel.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import casadi as ca
import pytest

import synth
from synth.analysis import render_report
from synth.emit.package import render
from synth.errors import SpecError
from synth.evaluate import evaluate
from synth.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
COUNTER = ROOT / "specs" / "counterexample_filter.yaml"
# Agent 1 of the paper hears agent 3: z = 0.1, z' = 0.1, zbar = z' + 2 z = 0.3.
POINT = {"t": 0.3, "x": [0.9, 0.2], "yhat": [0.5, 0.4], "neighbors": {"3": [0.4, 0.3]},
         "theta_hat": [0.1], "chi": 0.2}
NOT_COVERED = "Theorem 1 does not cover this choice"


def with_law(path: Path, form: str | None) -> synth.PlantSpec:
    """The spec at ``path``, with ``filter_law: form`` appended (None: the key left out)."""
    text = path.read_text(encoding="utf-8")
    if form is not None:
        text += f"filter_law: {form}\n"
    return synth.loads_spec(text, path.name)


def hand_nu(zbar: float, rho: float, c: float, form: str) -> float:
    zf = zbar / rho
    O, M = math.log((1 + zf) / (1 - zf)), 1 / (1 - zf ** 2)
    return -(c / rho) * (M * O if form == "proof" else O / M)


def test_default_is_the_proofs_form():
    assert synth.load_spec(PAPER).at_order().filter_law == "proof"
    assert with_law(PAPER, "proof").at_order().filter_law == "proof"
    assert with_law(PAPER, "printed").at_order().filter_law == "printed"


@pytest.mark.parametrize("value", ["Printed", "eq7", "1", "[proof]", "''"])
def test_a_bad_filter_law_names_the_field_and_line(value):
    text = PAPER.read_text(encoding="utf-8")
    line = text.count("\n") + 1
    with pytest.raises(SpecError) as info:
        synth.loads_spec(text + f"filter_law: {value}\n", "paper.yaml")
    msg = str(info.value)
    assert "filter_law" in msg and f":{line}" in msg and "'proof'" in msg and "'printed'" in msg
    assert "\n" not in msg


def test_cli_refuses_a_bad_filter_law_with_exit_2(tmp_path, capsys):
    from synth.cli import main
    spec = tmp_path / "paper.yaml"
    spec.write_text(PAPER.read_text(encoding="utf-8") + "filter_law: both\n")
    assert main(["report", "--plant", str(spec), "--out", str(tmp_path / "r.md")]) == 2
    assert "filter_law" in capsys.readouterr().err


@pytest.mark.parametrize("form", ["proof", "printed"])
@pytest.mark.parametrize("backend", ["casadi", "sympy", "c"])
def test_every_backend_evaluates_the_chosen_form(form, backend):
    """The CasADi derivation, the independent SymPy law and the generated C agree with a hand
    computation of the chosen form, and differ from the other form."""
    rec = evaluate(with_law(PAPER, form), 1, POINT, backend=backend)
    rho = 1.97 * math.exp(-0.3) + 0.03
    assert rec["zeta_filter"] == pytest.approx(0.3 / rho, rel=1e-12)
    other = "printed" if form == "proof" else "proof"
    assert rec["nu"] == pytest.approx(hand_nu(0.3, rho, 4.0, form), rel=1e-12)
    assert rec["nu"] != pytest.approx(hand_nu(0.3, rho, 4.0, other), rel=1e-3)


def test_the_forms_part_at_the_funnel_edge():
    """Near the edge the proof's form grows without bound; the printed one tends to 0."""
    law = {f: synth.derive(with_law(PAPER, f)) for f in ("proof", "printed")}
    rho = 2.0                                       # rho(0)
    nus = {f: [] for f in law}
    for zf in (0.9, 0.99, 0.999):
        for f, dl in law.items():                   # agent 3 is pinned: z = yhat - sin t
            nu = float(dl.agents[2].filter(0.0, [zf * rho / 2, 1.0], ca.DM.zeros(0, 1))[0])
            nus[f].append(abs(nu))
    assert nus["proof"][0] < nus["proof"][1] < nus["proof"][2] and nus["proof"][2] > 1e3
    assert nus["printed"][0] > nus["printed"][1] > nus["printed"][2] and nus["printed"][2] < 0.1


@pytest.mark.parametrize("form", ["proof", "printed"])
def test_header_manifest_and_report_state_the_form(form):
    law = synth.derive(with_law(PAPER, form))
    pkg = render(law)
    header = pkg.files["paper.h"]
    assert f"Filter law: {form}." in header
    assert (NOT_COVERED in header) == (form == "printed")
    assert pkg.manifest["filter_law"] == form
    assert json.loads(pkg.files["manifest.json"])["filter_law"] == form
    report = render_report(with_law(PAPER, form), samples=4)
    assert f"**Filter law: {form}.**" in report
    assert (NOT_COVERED in report) == (form == "printed")


def test_counterexample_spec_has_the_required_shape():
    """At least 5 agents, a directed cycle among the followers, non-unit weights, two pinned."""
    d = synth.load_spec(COUNTER).at_order()
    assert d.N >= 5 and d.filter_law == "proof"
    pinned = {a.index for a in d.agents if a.b > 0}
    assert len(pinned) == 2
    weights = [w for a in d.agents for _, w in a.neighbors] + [a.b for a in d.agents if a.b]
    assert any(w != 1 for w in weights)
    hears = {a.index: {j for j, _ in a.neighbors} for a in d.agents}
    followers = set(hears) - pinned

    def on_cycle(start: int) -> bool:               # a path start -> ... -> start among followers
        seen, stack = set(), [j for j in hears[start] if j in followers]
        while stack:
            v = stack.pop()
            if v == start:
                return True
            if v not in seen:
                seen.add(v)
                stack.extend(j for j in hears[v] if j in followers)
        return False
    assert any(on_cycle(i) for i in followers)


def test_counterexample_printed_form_leaves_the_funnel_proof_form_holds():
    """The same network, initial states and gains: the printed eq. (7) lets a follower on the
    cycle leave its filter funnel in finite time; the proof's form keeps every |zbar|/rho < 1
    over the whole horizon."""
    proof = simulate(COUNTER, backend="casadi", quiet=True)
    (pc,) = proof.cases
    assert pc.failure is None and proof.ok
    assert pc.trajectory.t[-1] == pytest.approx(10.0)
    assert max(a.zbar_over_rho for a in pc.summary) < 0.9

    printed = simulate(with_law(COUNTER, "printed"), backend="casadi", quiet=True)
    (qc,) = printed.cases
    assert not printed.ok and printed.exit_status == 1
    assert qc.failure is not None and qc.failure.kind == "funnel left"
    assert qc.failure.signal is not None and qc.failure.signal.startswith("zeta_filter")
    assert qc.failure.agent == "agent3"             # on the cycle agent2 -> agent3 -> agent4
    assert 0 < qc.failure.time < 1.0                # finite time, well before the horizon
    # It started well inside: |zbar(0)|/rho(0) <= 0.55 for every agent (agent3: 2.75 / 5).
    law = synth.derive(with_law(COUNTER, "printed"))
    d = law.design
    yhat0 = [s.yhat0 for s in d.simulation.agents]
    for a in law.agents:
        nbr = [v for j in a.neighbors for v in yhat0[j]]
        zf0 = float(a.filter(0.0, list(yhat0[a.index]), ca.DM(nbr) if nbr else ca.DM.zeros(0, 1))[2])
        assert abs(zf0) <= 0.55 + 1e-12, a.name
