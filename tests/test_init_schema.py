"""`synth init` writes a spec that validates and simulates; `synth schema` describes the same
spec language as the validator, and both shipped specs and every starter pass it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from synth import cli
from synth.errors import OutputError, SpecError
from synth.simulate import simulate
from synth.spec.fields import SECTIONS
from synth.spec.model import load_spec, loads_spec
from synth.spec.schema import spec_schema
from synth.spec.starter import STARTER_MAX_ORDER, TOPOLOGIES, starter_spec, write_starter

jsonschema = pytest.importorskip("jsonschema")

ROOT = Path(__file__).resolve().parents[1]
SPECS = sorted((ROOT / "specs").glob("*.yaml"))


def _as_json(text: str):
    # what an editor validates: the YAML read as JSON (integer keys such as phi's 1: become "1")
    return json.loads(json.dumps(yaml.safe_load(text)))


@pytest.fixture(scope="module")
def validator():
    schema = spec_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("path", SPECS, ids=[p.stem for p in SPECS])
def test_shipped_specs_validate(validator, path: Path) -> None:
    validator.validate(_as_json(path.read_text()))


@pytest.mark.parametrize("topology", TOPOLOGIES)
@pytest.mark.parametrize("agents,order", [(1, 1), (3, 2), (5, 3)])
def test_starters_validate_both_ways(validator, topology: str, agents: int, order: int) -> None:
    text = starter_spec("starter", agents=agents, order=order, topology=topology)
    validator.validate(_as_json(text))
    design = loads_spec(text, "starter.yaml").at_order(None)
    assert design.N == agents and design.n == order


def test_schema_refuses_what_the_validator_refuses(validator) -> None:
    data = _as_json((ROOT / "specs" / "paper.yaml").read_text())
    data["agents"][0]["gama"] = 1           # a typo the validator also refuses
    assert not validator.is_valid(data)
    del data["agents"][0]["gama"]
    del data["performance"]                 # a required key
    assert not validator.is_valid(data)


def test_schema_keys_are_the_validators() -> None:
    # every section of the table the validator checks against appears in the schema, with its keys
    schema = spec_schema()

    def objects(node):
        if isinstance(node, dict):
            if node.get("type") == "object" and "required" in node:
                yield frozenset(node["properties"]), frozenset(node["required"])
            for v in node.values():
                yield from objects(v)
        elif isinstance(node, list):
            for v in node:
                yield from objects(v)

    found = set(objects(schema))
    for name, (required, optional) in SECTIONS.items():
        assert (required | optional, required) in found, name


def test_validator_uses_the_table(monkeypatch) -> None:
    # a key removed from the table is refused by the validator: the two share it
    import synth.spec.fields as fields
    req, opt = SECTIONS["simulation"]
    monkeypatch.setitem(fields.SECTIONS, "simulation", (req, opt - {"horizon"}))
    with pytest.raises(SpecError, match="simulation.horizon"):
        load_spec(ROOT / "specs" / "paper.yaml").at_order(None)


def test_cli_schema_prints_it(capsys) -> None:
    assert cli.main(["schema"]) == 0
    assert json.loads(capsys.readouterr().out) == spec_schema()


@pytest.mark.slow
def test_cli_init_writes_a_spec_that_simulates(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert cli.main(["init", "mine", "--agents", "2", "--order", "2", "--topology", "star"]) == 0
    path = tmp_path / "mine.yaml"
    assert "# " in path.read_text()             # commented for the newcomer
    assert cli.main(["simulate", "--plant", "mine.yaml", "--quiet", "--horizon", "3",
                     "--out", str(tmp_path / "res")]) == 0
    summary = json.loads((tmp_path / "res" / "summary.json").read_text())
    assert summary["ok"] and summary["design"] and all(c["ok"] for c in summary["cases"].values())
    # a second init refuses to replace the file
    assert cli.main(["init", "mine"]) == 2
    assert "--force" in capsys.readouterr().err


# Orders, agent counts and graphs a newcomer tries first: each starter simulates its whole horizon
# and keeps every funnel (measured for n = 1..6, N = 2, 3, 5 and every topology: docs/integration.md). Orders 5
# and 6 run the gentler numbers; order 6 on 2 agents is its cheapest measured case (about 20 s).
@pytest.mark.parametrize("order,agents,topology", [(3, 3, "chain"), (4, 3, "ring"), (1, 5, "star"),
                                                   (5, 3, "ring"), (6, 2, "chain")])
@pytest.mark.slow
def test_starter_simulates_and_keeps_every_funnel(order: int, agents: int, topology: str) -> None:
    text = starter_spec("starter", agents=agents, order=order, topology=topology)
    design = loads_spec(text, "starter.yaml").at_order(None)
    result = simulate(design, quiet=True)
    (case,) = result.cases
    assert case.failure is None, case.failure.message
    assert case.trajectory.t[-1] == pytest.approx(design.simulation.horizon)
    for a in case.summary:
        worst = max(a.zbar_over_rho, a.delta_over_beta1, a.eps_over_beta2, a.e_over_beta)
        assert worst < 1, (a.agent, worst)
    assert result.exit_status == 0


def test_init_refuses_orders_it_cannot_simulate(tmp_path: Path, monkeypatch, capsys) -> None:
    # order 7 is a valid spec order, but init writes no starter for it: init says so, writes nothing
    monkeypatch.chdir(tmp_path)
    assert cli.main(["init", "high", "--order", str(STARTER_MAX_ORDER + 1)]) == 2
    err = capsys.readouterr().err
    assert f"up to order {STARTER_MAX_ORDER}" in err and "--order" in err
    assert list(tmp_path.iterdir()) == []
    assert cli.main(["init", "high", "--order", str(STARTER_MAX_ORDER)]) == 0


def test_init_refuses_bad_arguments(tmp_path: Path) -> None:
    with pytest.raises(SpecError, match="NAME"):
        write_starter("1bad", tmp_path)
    with pytest.raises(SpecError, match="--agents"):
        write_starter("ok", tmp_path, agents=0)
    with pytest.raises(SpecError, match="--order"):
        write_starter("ok", tmp_path, order=99)
    with pytest.raises(SpecError, match="name"):
        write_starter("int", tmp_path)              # a C keyword: the validator's own check
    write_starter("ok", tmp_path)
    with pytest.raises(OutputError, match="--force"):
        write_starter("ok", tmp_path)
    write_starter("ok", tmp_path, force=True, agents=4)
    assert load_spec(tmp_path / "ok.yaml").at_order(None).N == 4
    assert [p.name for p in tmp_path.iterdir()] == ["ok.yaml"]     # no temporary file left
