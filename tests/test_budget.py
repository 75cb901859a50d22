"""Issue 7 item 4: the size of the law is predicted before deriving, and past the budget
every command that derives refuses (exit 2, the prediction in the message) unless
--allow-large is given."""

from __future__ import annotations

from pathlib import Path

import pytest

import synth
from synth.cli import main
from synth.errors import BudgetError
from synth.law import backstepping, budget, sympy_law
from synth.law.backstepping import operation_count
from synth.spec.model import load_spec

SPECS = Path(__file__).resolve().parents[1] / "specs"
CHAIN = str(SPECS / "bench_chain.yaml")
PAPER = str(SPECS / "paper.yaml")


@pytest.mark.parametrize("spec,order", [(CHAIN, 3), (CHAIN, 5), (CHAIN, 6), (PAPER, None)])
def test_prediction_matches_the_derived_operation_count(spec, order):
    law = synth.derive(load_spec(spec), order=order)
    kernels = {a.control_raw.name(): a for a in law.agents}
    measured = sum(operation_count(a.control_raw, "ubar") for a in kernels.values())
    cost = budget.predict(law.n, [a.d for a in kernels.values()])
    assert cost.kernels == len(kernels)
    assert 0.8 < cost.operations / measured < 1.25, (cost.operations, measured)


def test_prediction_grows_about_threefold_per_order():
    ops = [budget.predict(n, [2]).operations for n in range(1, 13)]
    assert all(2.9 < b / a < 3.3 for a, b in zip(ops, ops[1:]))


def _simulated_chain(folder: Path) -> str:
    """bench_chain with a simulation section valid at n = 12 (the filter starts on y0 = sin t)."""
    yhat0 = [0, 1, 0, -1] * 3
    text = Path(CHAIN).read_text() + (
        "simulation:\n  agents:\n    chain: {theta: [0.5, 0.5], x0: [%s], yhat0: [%s]}\n"  # noqa: UP031
        "  cases:\n    case1: {chain: '-1'}\n" % (", ".join(["0"] * 12), ", ".join(map(str, yhat0))))
    path = folder / "chain_sim.yaml"
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("argv", [
    ["--plant", CHAIN, "--order", "11"],
    ["generate", "--plant", CHAIN, "--order", "12"],
    ["report", "--plant", CHAIN, "--order", "12"],
    ["simulate", "--plant", "SIMULATED", "--order", "12", "--quiet"],
])
def test_large_orders_are_refused_fast_with_the_prediction(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    argv = [_simulated_chain(tmp_path.parent) if a == "SIMULATED" else a for a in argv]
    # Refused before deriving (n = 12 takes minutes): the derivation is never entered. (A wall
    # time would say the same, but a loaded machine can outlast any bound that a derivation meets.)
    for mod, name in ((backstepping, "_control_functions"), (backstepping, "_filter_function"),
                      (sympy_law, "_agent_law")):
        monkeypatch.setattr(mod, name, lambda *a, _n=name, **k: pytest.fail(f"{_n} was called: derived anyway"))
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.count("\n") == 1 and "field 'order'" in err and "predicted" in err and "operations" in err
    assert "GB of compiler memory" in err and "--allow-large" in err
    assert list(tmp_path.iterdir()) == []


def test_eval_respects_the_budget(tmp_path, capsys):
    point = tmp_path / "p.json"
    point.write_text("{}")
    rc = main(["eval", "--plant", CHAIN, "--order", "12", "--agent", "1", "--at", str(point)])
    assert rc == 2 and "predicted" in capsys.readouterr().err


def test_allow_large_goes_on(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(budget, "DEFAULT_BUDGET_OPS", 100)     # bench_chain at n = 3 is ~250
    out = tmp_path / "pkg"
    assert main(["--plant", CHAIN, "--order", "3", "--out", str(out)]) == 2
    assert "predicted" in capsys.readouterr().err and not out.exists()
    assert main(["--plant", CHAIN, "--order", "3", "--out", str(out), "--allow-large"]) == 0
    assert (out / "manifest.json").exists()
    # The override is scoped to that call.
    with pytest.raises(BudgetError):
        budget.check(3, [2])
    with budget.allow_large():
        assert budget.check(3, [2]).operations > 100
