"""FMUs without a sample period (``synth --plant P --fmu`` alone): each doStep(h) of the master
is one sample of the package's step() with Ts = h.

The issue's exact command, ``synth --plant specs/paper.yaml --fmu --out DIR``, gives four FMI 3
FMUs that fmpy validates clean and that step; one FMU in each FMI version steps as step() with
Ts = h to the bit, for two different h, and refuses a step size that is not a positive finite
number. (The fixed-step FMUs and fmu-test are tests/test_fmu.py's; a file of its own so that the
two files' builds run in parallel workers.)
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from synth.cli import main

fmpy = pytest.importorskip("fmpy")

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
TS = 4e-5
AGENTS = ("agent1", "agent2", "agent3", "agent4")


@pytest.fixture(scope="module")
def law():
    from synth.law.backstepping import derive
    from synth.spec.model import as_design, load_spec
    return derive(as_design(load_spec(PAPER), None))


def _model_description(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.fixture(scope="module")
def variable(law, tmp_path_factory):
    """FMUs without a sample period: FMI 3, the four of the issue's exact command (folder); FMI 2,
    agent1's alone (one build: the suite's budget). version -> path of agent1's FMU."""
    from synth.emit.fmu.build import build_fmu
    from synth.emit.package import render
    folder = tmp_path_factory.mktemp("variable") / "paper"
    assert main(["--plant", str(PAPER), "--fmu", "--out", str(folder)]) == 0
    fmu2 = render(law, "double", fmu={"fmi": 2, "sample_period": None}).fmus[0]
    path2 = tmp_path_factory.mktemp("variable2") / fmu2.name
    path2.write_bytes(build_fmu(fmu2))
    return {3: folder / "paper_agent1.fmu", 2: path2}


def test_the_exact_command_writes_four_fmus_that_take_the_masters_step(variable, tmp_path):
    """`synth --plant specs/paper.yaml --fmu --out DIR`: four FMI 3 FMUs, fmpy validate clean, no
    Ts parameter nor fixed step (the master's step is the period), each one loads and steps."""
    from fmpy.validation import validate_fmu

    from synth.fmu.slave import load_slave
    folder = variable[3].parent
    assert sorted(p.name for p in folder.glob("*.fmu")) == [f"paper_{a}.fmu" for a in AGENTS]
    assert json.loads((folder / "manifest.json").read_text())["fmu"]["sample_period"] is None
    for agent in AGENTS:
        path = folder / f"paper_{agent}.fmu"
        assert validate_fmu(str(path)) == [], agent
        md = _model_description(path)
        cs = md.find("CoSimulation")
        assert cs.get("canHandleVariableCommunicationStepSize") == "true" and cs.get("fixedInternalStepSize") is None
        assert md.find("DefaultExperiment").get("stepSize") is None
        assert "Ts" not in {v.get("name") for v in md.find("ModelVariables")}
        s = load_slave(path, tmp_path / agent, 3)
        try:
            s.initialize({"yhat1_start": 0.5})
            s.set({"x1": 0.9, "x2": 0.2})
            s.do_step(0.0, TS)
            s.do_step(TS, 2.5 * TS)
            assert s.status() == 0 and all(np.isfinite(s.get(["u", *s.state_names])))
        finally:
            s.close()


@pytest.mark.parametrize("version", [3, 2])
def test_a_variable_step_fmu_steps_as_the_packages_step_with_ts_h(law, variable, version, tmp_path):
    """doStep(t, h) is step(t, Ts = h), to the bit, for two different h in a row (u read before
    each step); a zero, negative, NaN or infinite h is refused with an error and changes nothing."""
    from synth.fmu.slave import load_slave
    from synth.simulate.adapters.c_runtime import CBackend
    if version == 2:
        from fmpy.validation import validate_fmu
        assert validate_fmu(str(variable[2])) == []
        assert _model_description(variable[2]).find("CoSimulation").get(
            "canHandleVariableCommunicationStepSize") == "true"
    s = load_slave(variable[version], tmp_path / "unzip", version)
    be = CBackend(law)
    x, nbr = np.array([0.9, 0.2]), np.array([0.4, 0.5])
    yhat, th, chi = np.array([1.0, 0.6]), np.array([0.3]), 0.2
    names = ["yhat1", "yhat2", "theta_hat1", "chi"]
    try:
        s.initialize({"yhat1_start": 1.0, "yhat2_start": 0.6, "theta_hat1_start": 0.3, "chi_start": 0.2})
        s.set({"x1": x[0], "x2": x[1], "agent3_yhat1": nbr[0], "agent3_yhat2": nbr[1]})
        t = 0.0
        for h in (TS, 2.5 * TS):
            u = s.get(["u"])[0]
            st, r = be.step(0, t, h, x, nbr, yhat, th, chi)
            assert st == 0 and s.status() == 0 and u == r.control.u and u != 0.0
            s.do_step(t, h)
            after = s.get(names)
            assert after == [*r.yhat, *r.theta_hat[:1], r.chi]
            yhat, th, chi, t = np.array(after[:2]), np.array(after[2:3]), after[3], t + h
        for bad in (0.0, -TS, float("nan"), float("inf")):
            with pytest.raises(Exception, match="doStep|Error|error"):
                s.do_step(t, bad)
            assert s.get(names) == after and np.isfinite(s.get(["u"])[0])
    finally:
        s.close()
