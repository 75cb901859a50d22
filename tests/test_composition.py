"""The composition matrix (synth.compose), walked on a small spec.

Every cell of the table is a test: a refused pair must be refused up front in one line naming
the command and the feature, exit 2, before any derivation; an applied pair must run with the
feature applied (a network changes the run, a u_max bounds u, `leader: input` fed sin(t) is
`leader: sin(t)`); an n/a pair must be one the command has no way to take, or one it runs
unchanged. The heavy commands (PIL, DDS, campaigns, compare, the period search) are slow.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from synth import compose
from synth.cli import _parser, main
from synth.emit.build import compiler
from synth.errors import SynthError

SMALL = Path(__file__).resolve().parent / "data" / "compose_small.yaml"
U_MAX = 5.0
NETWORK = "  network: {seed: 3, delay: 0.002, loss: 0.5}\n"
TRIGGER = "  network: {trigger: {rule: fixed, threshold: 1.0e-3}}\n"     # an event trigger, nothing else
POINT = {"t": 0.3, "x": [0.4, 0.1], "yhat": [0.2, 0.9], "neighbors": {"1": [0.1, 0.9]},
         "theta_hat": [0.1], "chi": 0.2}
# the heavy rows: a derivation and a build or a process per cell
SLOW_ROWS = {"generate", "node-dds", "sample-period", "pil", "compare", "tune", "campaign", "campaign-sampled",
             "deploy-test", "api-control", "fmu", "fmu-test"}
# the CLI command of each row (None: the Python API)
CLI = {"generate": "generate", "node-dds": "generate", "report": "report", "eval": "eval", "bounds": "bounds",
       "simulate": "simulate", "simulate-sampled": "simulate", "sample-period": "sample-period", "pil": "pil",
       "compare": "compare", "tune": "tune", "campaign": "campaign", "campaign-sampled": "campaign",
       "deploy-test": "deploy-test", "api-control": None, "fmu": "generate", "fmu-test": "fmu-test"}


def spec(tmp_path: Path, *, law: str | None = None, leader_input: bool = False, u_max: float | None = None,
         network: bool = False, trigger: bool = False, name: str = "spec") -> Path:
    text = SMALL.read_text()
    if law is not None:
        text = text.replace("order: 2\n", f"order: 2\nlaw: {law}\n", 1)
    if u_max is not None:
        text = text.replace("order: 2\n", f"order: 2\nu_max: {u_max}\n", 1)
    if leader_input:
        text = text.replace("leader: sin(t)\n", "leader: input\n", 1)
        text = text.replace("  horizon: 0.5\n", "  horizon: 0.5\n  reference: sin(t)\n", 1)
    if network:
        text = text.replace("  horizon: 0.5\n", "  horizon: 0.5\n" + NETWORK, 1)
    if trigger:
        text = text.replace("  horizon: 0.5\n", "  horizon: 0.5\n" + TRIGGER, 1)
    p = tmp_path / f"{name}.yaml"
    p.write_text(text)
    return p


def spec_for(tmp_path: Path, feature: str, **kw) -> Path:
    """The small spec with ``feature`` (a spec feature; the others leave it as it is)."""
    if feature.startswith("law:"):
        kw["law"] = feature[4:]
    elif feature == "leader-input":
        kw["leader_input"] = True
    elif feature == "u_max":
        kw["u_max"] = U_MAX
    elif feature == "network":
        kw["network"] = True
    elif feature == "trigger":
        kw["trigger"] = True
    return spec(tmp_path, **kw)


def _campaign_file(tmp_path: Path, *, sampled: bool, noise: bool = False) -> Path:
    draws = {**({"sample_period": 0.001} if sampled else {}), **({"noise": {"sigma": 0.001}} if noise else {})}
    p = tmp_path / "campaign.yaml"
    p.write_text(json.dumps({"samples": 1, "seed": 1, "horizon": 0.2, **({"draws": draws} if draws else {})}))
    return p


def argv(command: str, path: Path, tmp_path: Path, feature: str) -> list[str]:
    """The command line of ``command`` on spec ``path`` with ``feature`` (precision, noise)."""
    prec = ["--precision", feature] if feature in ("double", "float") else (["--ros2"] if feature == "ros2" else [])
    out = str(tmp_path / "out")
    if command == "generate":
        return ["--plant", str(path), "--out", out, *prec]
    if command == "node-dds":
        return ["--plant", str(path), "--node", "dds", "--out", out, *prec]
    if command == "report":
        return ["report", "--plant", str(path), "--out", str(tmp_path / "r.md")]
    if command == "eval":
        at = tmp_path / "point.json"
        at.write_text(json.dumps(POINT))
        return ["eval", "--plant", str(path), "--agent", "2", "--at", str(at)]
    if command == "bounds":
        return ["bounds", "--plant", str(path)]
    if command in ("simulate", "simulate-sampled"):
        ts = ["--sample-period", "0.001"] if command == "simulate-sampled" else []
        return ["simulate", "--plant", str(path), "--out", out, "--no-figures", "--quiet", *ts]
    if command == "sample-period":
        return ["sample-period", "--plant", str(path), "--quiet", "--max-simulations", "3", "--horizon", "0.2",
                *prec]
    if command == "pil":
        return ["pil", "--plant", str(path), "--sample-period", "0.01", "--horizon", "0.05", "--quiet", *prec]
    if command == "compare":
        return ["compare", str(path), "--host-only", "--quiet", "--out", out]
    if command == "tune":
        return ["tune", "--plant", str(path), "--trials", "2", "--workers", "1", "--seed", "1", "--horizon", "0.2",
                "--out", out]
    if command in ("campaign", "campaign-sampled"):
        cfg = _campaign_file(tmp_path, sampled=command == "campaign-sampled", noise=feature == "noise")
        return ["campaign", "--plant", str(path), "--config", str(cfg), "--out", out, "--workers", "1", "--quiet"]
    if command == "deploy-test":
        return ["deploy-test", "--plant", str(path), "--case", "nominal", "--sample-period", "0.001",
                "--horizon", "0.02", *(["--ros2"] if feature == "ros2" else [])]
    if command == "fmu":
        return ["--plant", str(path), "--fmu", "--sample-period", "0.001", "--out", out, *prec,
                *(["--node", "dds"] if feature == "ros2" else [])]
    if command == "fmu-test":
        return ["fmu-test", "--plant", str(path), "--case", "nominal", "--sample-period", "0.001",
                "--horizon", "0.02", "--out", out]
    raise AssertionError(command)


def argv_with(command: str, path: Path, tmp_path: Path, feature: str) -> list[str]:
    """:func:`argv`, and ``--mcap`` (with the --out it writes into) for the feature ``mcap``."""
    args = argv(command, path, tmp_path, feature)
    if feature != "mcap":
        return args
    out = [] if "--out" in args else ["--out", str(tmp_path / "out")]
    return [*args, "--mcap", *out]


def run(command: str, path: Path, tmp_path: Path, feature: str, capsys) -> tuple[int, str, str]:
    """Run one cell; (exit code, stdout, stderr). Noise and the Python API go through the library."""
    if command == "api-control" or (feature == "noise" and command.startswith("simulate")):
        try:
            if command == "api-control":
                pytest.importorskip("control")
                from synth.control import closed_loop
                closed_loop(path, "nominal")
            else:
                from synth.simulate import simulate
                simulate(path, quiet=True, figures=False, measurement_noise=lambda t, x: x,
                         sample_period=0.001 if command == "simulate-sampled" else None)
        except SynthError as exc:
            return 2, "", f"synth: error: {exc}\n"
        return 0, "", ""
    rc = main(argv_with(command, path, tmp_path, feature))
    out, err = capsys.readouterr()
    return rc, out, err


# The heavy rows' applied cells one by one take about half an hour: the suite runs each heavy row
# once with all its applied features together (test_a_heavy_row_runs_with_its_features_at_once),
# and SYNTH_MATRIX=full walks them cell by cell.
FULL = os.environ.get("SYNTH_MATRIX") == "full"
ONE_BY_ONE = pytest.mark.skipif(not FULL, reason="a heavy row cell by cell: SYNTH_MATRIX=full (the suite runs "
                                "the row once with its features together)")


def _cells(kind: str) -> list:
    out = []
    for command, row in compose.matrix():
        for feature, c in row:
            if c.kind != kind:
                continue
            marks = [pytest.mark.slow, ONE_BY_ONE] if command in SLOW_ROWS else (
                [pytest.mark.slow] if feature.startswith("law:") and command not in ("simulate", "eval") else [])
            out.append(pytest.param(command, feature, marks=marks, id=f"{command}-{feature}"))
    return out


def test_the_table_has_every_command_and_every_feature():
    from synth import families
    feats = compose.features()
    assert {f"law:{n}" for n in families.names()} <= set(feats)
    assert {"network", "leader-expression", "leader-input", "noise", "u_max", "double", "float", "mcap"} <= set(feats)
    spec_commands = {c for c in CLI.values() if c is not None}
    # every command of the CLI that reads a spec has a row (init and schema read none)
    assert spec_commands | {"init", "schema"} == set(__import__("synth.cli").cli.COMMANDS)
    for command, row in compose.matrix():
        assert [f for f, _ in row] == list(feats)
        for f, c in row:
            assert c.kind in (compose.APPLIED, compose.REFUSED, compose.NA)
            assert c.kind == compose.APPLIED or c.note, (command, f)


def no_derivation(monkeypatch) -> None:
    """Every module's derive() fails the test: a refusal must come before the derivation. Every
    module of synth is imported first, so that none binds the stand-in by a later import."""
    import importlib
    import pkgutil
    import sys

    import synth
    from synth.law.backstepping import derive as real
    for info in pkgutil.walk_packages(synth.__path__, "synth."):
        try:
            importlib.import_module(info.name)
        except ImportError:            # an optional dependency (python-control, dask)
            pass

    def derive(*a, **k):
        raise AssertionError("derived before the composition check")
    for name, mod in list(sys.modules.items()):
        if name.startswith("synth") and getattr(mod, "derive", None) is real:
            monkeypatch.setattr(mod, "derive", derive)


# Refused pairs: one line naming both, exit 2, before any derivation (so none of these is slow).
def _refused_cells() -> list:
    return [pytest.param(c, f, id=f"{c}-{f}") for c, row in compose.matrix() for f, x in row
            if x.kind == compose.REFUSED]


@pytest.mark.parametrize(("command", "feature"), _refused_cells())
def test_a_refused_pair_is_one_line_naming_both(command, feature, tmp_path, capsys, monkeypatch):
    no_derivation(monkeypatch)
    path = spec_for(tmp_path, feature)
    rc, out, err = run(command, path, tmp_path, feature, capsys)
    assert rc == 2, (out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    label, field = compose.features()[feature]
    assert compose.COMMANDS[command].split(" (")[0].split(" with ")[0] in lines[0], lines[0]
    assert label in lines[0] or field in lines[0], lines[0]


def test_noise_and_a_network_do_not_combine_up_front(tmp_path, monkeypatch):
    from synth.simulate import simulate
    no_derivation(monkeypatch)
    with pytest.raises(SynthError, match="measurement noise is not modelled in a networked run"):
        simulate(spec(tmp_path, network=True), sample_period=0.001, quiet=True, figures=False,
                 measurement_noise=lambda t, x: x)


def test_a_campaign_with_noise_and_a_drawn_network_is_refused_naming_both(tmp_path, capsys):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(json.dumps({"samples": 1, "seed": 1, "horizon": 0.2, "draws": {
        "sample_period": 0.001, "noise": {"sigma": 0.001}, "network": {"delay": 0.001}}}))
    rc = main(["campaign", "--plant", str(spec(tmp_path)), "--config", str(cfg), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "noise" in err and "network" in err


# n/a pairs: a spec feature the command runs unchanged, or an option the command does not have.
def _na_cells() -> list:
    out = []
    for command, row in compose.matrix():
        for f, c in row:
            if c.kind == compose.NA:
                slow = command in SLOW_ROWS and f in ("network", "trigger")
                out.append(pytest.param(command, f, id=f"{command}-{f}", marks=[pytest.mark.slow] if slow else []))
    return out


def _options(command: str | None) -> set[str]:
    top = _parser()
    sub = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    p = sub.choices[command] if command is not None else top
    return {s for a in p._actions for s in a.option_strings}


@pytest.mark.parametrize(("command", "feature"), _na_cells())
def test_an_na_pair_is_one_the_command_cannot_take_or_runs_unchanged(command, feature, tmp_path, capsys):
    if feature in ("double", "float"):
        assert "--precision" not in _options(CLI[command]) if CLI[command] else True
    elif feature == "noise":
        assert not any("noise" in o for o in _options(CLI[command])) if CLI[command] else True
    elif feature == "mcap":
        assert "--mcap" not in _options(CLI[command]) if CLI[command] else True
    elif feature == "ros2":
        assert "--ros2" not in _options(CLI[command]) if CLI[command] else True
    else:
        assert feature in ("network", "trigger"), "only a network is a spec feature a command may leave alone"
        if command == "node-dds" and not shutil.which("make"):
            pytest.skip("make is missing")
        rc, out, err = run(command, spec_for(tmp_path, feature), tmp_path, feature, capsys)
        assert rc == 0, err


# Applied pairs: the feature runs and shows in the result.
def _applied(command: str, feature: str, tmp_path: Path, capsys) -> tuple[int, str, str]:
    if command in ("node-dds", "deploy-test"):
        from tests.test_dds_nodes import _have_dds
        if compiler() is None or not _have_dds():
            pytest.skip("Cyclone DDS is not installed")
    if command in ("pil",) or (command == "compare"):
        from synth.pil.build import ARM_CC, QEMU
        if command == "pil" and not (shutil.which(ARM_CC) and shutil.which(QEMU)):
            pytest.skip("the PIL tools are not installed")
    return run(command, spec_for(tmp_path, feature), tmp_path, feature, capsys)


@pytest.mark.parametrize(("command", "feature"), _cells(compose.APPLIED))
def test_an_applied_pair_runs_with_the_feature(command, feature, tmp_path, capsys):
    rc, out, err = _applied(command, feature, tmp_path, capsys)
    assert rc in (0, 1), err                  # 1: a bound broken, which is a result
    assert "Traceback" not in err
    if command == "sample-period" and feature == "network":
        assert "networked: delay 0.002 s, loss 50 %, seed 3" in out, out
    if command.startswith("simulate") and feature != "noise":
        summary = json.loads((tmp_path / "out" / "summary.json").read_text())
        case = summary["cases"]["nominal"]
        if feature == "u_max":
            assert all(a["peak_u"] <= U_MAX for a in case["agents"].values()), case["agents"]
        if feature == "network":
            assert "networked: delay 0.002 s, loss 50 %, seed 3" in out
            assert "network" in case
        if feature == "trigger":                # the trigger decided: fewer packets than periods on an edge
            edges = case["network"]["edges"]
            assert any(e.get("periodic") and e["sent"] < e["periodic"] for e in edges), edges
    if feature == "mcap":                   # the record, beside the NPZ (tests/test_mcap.py reads it)
        assert (tmp_path / "out" / "nominal.mcap").stat().st_size > 0


# A heavy row's spec features tried together, and the law family with its own controller states.
TOGETHER = ("leader-input", "u_max", "network", "law:command-filtered")


@pytest.mark.slow
@pytest.mark.parametrize("command", sorted(SLOW_ROWS))
def test_a_heavy_row_runs_with_its_features_at_once(command, tmp_path, capsys):
    feats = [f for f in TOGETHER if compose.cell(command, f).kind == compose.APPLIED]
    precision = "float" if compose.cell(command, "float").kind == compose.APPLIED else "double"
    if command in ("node-dds", "deploy-test"):
        from tests.test_dds_nodes import _have_dds
        if compiler() is None or not _have_dds():
            pytest.skip("Cyclone DDS is not installed")
    if command == "pil":
        from synth.pil.build import ARM_CC, QEMU
        if not (shutil.which(ARM_CC) and shutil.which(QEMU)):
            pytest.skip("the PIL tools are not installed")
    if command == "api-control":
        pytest.importorskip("control")
    path = spec(tmp_path, law="command-filtered" if "law:command-filtered" in feats else None,
                leader_input="leader-input" in feats, u_max=U_MAX if "u_max" in feats else None,
                network="network" in feats)
    rc, out, err = run(command, path, tmp_path, precision, capsys)
    assert rc in (0, 1), err
    assert "Traceback" not in err
    if "network" in feats and command == "sample-period":
        assert "networked: delay 0.002 s, loss 50 %, seed 3" in out, out
    if command == "deploy-test":
        # leader: input on DDS: the reference travels on comp_leader from the plant process, and the
        # lock-step run is the host's to the last bit (a node fed no reference would differ: y0' = 1 at t = 0)
        assert "leader-input" in feats and rc == 0 and "agrees with the host's sampled run" in out, out
        assert all(" max |du| 0  rel 0 " in line for line in out.splitlines() if " samples  max |du|" in line), out
    if command == "fmu-test":
        # leader: input into the FMUs' y0 inputs, the host's own bits: the FMUs are the host's run exactly
        assert "leader-input" in feats and rc == 0 and "agrees with the host's sampled run (max |du| = 0," in out, out


@pytest.fixture(scope="module")
def sampled_runs(tmp_path_factory):
    """The small spec sampled at 1 ms, without and with the network, through the library."""
    from synth.simulate import simulate
    tmp = tmp_path_factory.mktemp("runs")
    plain = simulate(spec(tmp), sample_period=0.001, quiet=True, figures=False)
    net = simulate(spec(tmp, network=True, name="net"), sample_period=0.001, quiet=True, figures=False)
    return plain, net


def test_the_network_changes_the_sampled_run(sampled_runs):
    plain, net = sampled_runs
    u0, u1 = (r.cases[0].trajectory.signals["u"] for r in (plain, net))
    n = min(len(u0), len(u1))
    assert not np.allclose(u0[:n], u1[:n]), "the network was not applied"
    assert plain.cases[0].network is None and net.cases[0].network["model"].startswith("delay 0.002 s")


def test_leader_input_fed_the_leaders_expression_is_that_leader(tmp_path):
    from synth.simulate import simulate
    # Radau for both: the compiled loop does not take a reference input (synth.simulate.cvode_c)
    a = simulate(spec(tmp_path), quiet=True, figures=False, method="Radau")
    b = simulate(spec(tmp_path, leader_input=True, name="input"), quiet=True, figures=False, method="Radau")
    ua, ub = (r.cases[0].trajectory.signals["u"] for r in (a, b))
    assert ua.shape == ub.shape and np.allclose(ua, ub, rtol=1e-6, atol=1e-9)


def test_a_network_file_under_a_continuous_run_names_the_option(tmp_path, capsys):
    net = tmp_path / "net.yaml"
    net.write_text("delay: 0.001\n")
    rc = main(["simulate", "--plant", str(spec(tmp_path)), "--network", str(net), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2 and "'--network'" in err and "--sample-period" in err and len(err.strip().splitlines()) == 1


def test_the_docs_table_is_the_composition_table():
    import importlib.util
    root = Path(__file__).resolve().parents[1]
    s = importlib.util.spec_from_file_location("synth_reference", root / "docs" / "_ext" / "synth_reference.py")
    assert s is not None and s.loader is not None
    ref = importlib.util.module_from_spec(s)
    s.loader.exec_module(ref)
    text = ref.composition_rst()
    for command, row in compose.matrix():
        assert compose.COMMANDS[command].replace("_", "\\_") in text
        for f, c in row:
            if c.note:
                assert c.note.split(";")[0].replace("_", "\\_").replace("*", "\\*")[:40] in text, (command, f)
    assert "_generated/composition.rst" in (root / "docs" / "composition.md").read_text()
    assert "\ncomposition\n" in (root / "docs" / "index.md").read_text()


@pytest.mark.slow
def test_one_controller_block_leaves_the_network_to_the_caller(tmp_path):
    pytest.importorskip("control")
    from synth.control import closed_loop, controller
    path = spec(tmp_path, network=True)
    block = controller(path, "agent2")              # one agent: the network lies between blocks
    assert block.ninputs == 4 and block.noutputs > 0
    with pytest.raises(SynthError, match="synth.control .* does not combine with a network"):
        closed_loop(path, "nominal")
