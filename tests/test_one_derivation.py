"""A run derives the law once (issue 8): `synth simulate` through the generated C, `synth eval
--backend c` and `synth --plant` each call the derivation exactly once.

Every derivation starts with the size budget's check (synth.law.budget.check), so counting its
calls counts derivations, including one hidden in a cache or a backend.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from synth.cli import main
from synth.law import budget

PAPER = Path(__file__).resolve().parents[1] / "specs" / "paper.yaml"


@pytest.fixture
def derivations(monkeypatch):
    calls = []
    real = budget.check

    def counting(*args, **kwargs):
        calls.append(args)
        return real(*args, **kwargs)

    monkeypatch.setattr(budget, "check", counting)
    return calls


@pytest.mark.slow
def test_simulate_through_the_c_derives_once(tmp_path, derivations, capsys):
    rc = main(["simulate", "--plant", str(PAPER), "--case", "case1", "--quiet", "--horizon", "0.01",
               "--out", str(tmp_path / "r")]) if _has_horizon_flag() else _simulate_api(tmp_path)
    assert rc in (0, 1)
    assert len(derivations) == 1


def test_eval_with_the_c_backend_derives_once(tmp_path, derivations, capsys):
    point = tmp_path / "p.json"
    point.write_text(json.dumps({"t": 0.3, "x": [0.9, 0.2], "yhat": [0.5, 0.4], "neighbors": {"3": [0.4, 0.3]},
                                 "theta_hat": [0.1], "chi": 0.2}))
    assert main(["eval", "--plant", str(PAPER), "--agent", "1", "--at", str(point), "--backend", "c"]) == 0
    assert len(derivations) == 1


@pytest.mark.slow
def test_generate_derives_once(tmp_path, derivations, capsys):
    assert main(["--plant", str(PAPER), "--out", str(tmp_path / "g")]) == 0
    assert len(derivations) == 1


def test_the_counter_sees_a_second_derivation(derivations):
    import synth
    synth.derive(PAPER)
    synth.derive(PAPER)
    assert len(derivations) == 2


def _has_horizon_flag() -> bool:
    from synth.cli import _parser
    sub = next(a for a in _parser()._actions if a.dest == "command")
    return any("--horizon" in act.option_strings for act in sub.choices["simulate"]._actions)


def _simulate_api(tmp_path: Path) -> int:
    from synth.simulate import simulate
    return simulate(PAPER, case="case1", quiet=True, horizon=0.01, out=tmp_path / "r").exit_status
