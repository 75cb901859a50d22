"""FMI co-simulation FMUs (synth --plant P --fmu [--fmi 3|2]) and synth fmu-test.

The paper's FMUs are built once per module in both versions (one derivation): fmpy's validator
finds nothing in them, every one loads and steps under fmpy, and an agent's FMU computes what
the package's own step() computes, to the bit, and something else for another input. fmu-test
runs the closed loop through them against the host's sampled run on a tiny horizon.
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


@pytest.fixture(scope="module")
def packages(law, tmp_path_factory):
    """The paper's package with its four FMUs, FMI 3 and FMI 2: version -> folder."""
    from synth.emit.package import generate
    out = {}
    for version in (3, 2):
        folder = tmp_path_factory.mktemp(f"fmi{version}") / "paper"
        generate(law, folder, compile_check=False, fmu={"fmi": version, "sample_period": TS})
        out[version] = folder
    return out


def _model_description(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


@pytest.mark.parametrize("version", [3, 2])
def test_the_papers_fmus_validate_clean_and_name_every_variable(packages, version):
    from fmpy.validation import validate_fmu
    folder = packages[version]
    fmus = sorted(p.name for p in folder.glob("*.fmu"))
    assert fmus == [f"paper_{a}.fmu" for a in AGENTS]
    for name in fmus:
        assert validate_fmu(str(folder / name)) == [], name
    md = _model_description(folder / "paper_agent1.fmu")
    assert md.get("fmiVersion") == f"{version}.0"
    names = {v.get("name"): v.get("causality") for v in md.find("ModelVariables")}
    # agent1 hears agent3 and is not pinned: its plant state, agent3's filter states in, u and its state out
    assert {k: names.get(k) for k in ("x1", "x2", "agent3_yhat1", "agent3_yhat2", "Ts", "u", "yhat1", "yhat2",
                                      "theta_hat1", "chi", "status")} == {
        "x1": "input", "x2": "input", "agent3_yhat1": "input", "agent3_yhat2": "input", "Ts": "parameter",
        "u": "output", "yhat1": "output", "yhat2": "output", "theta_hat1": "output", "chi": "output",
        "status": "output"}
    assert not any(k.startswith("y0_") for k in names)            # leader: sin(t) is inside the C
    cs = md.find("CoSimulation")
    assert cs.get("canHandleVariableCommunicationStepSize") == "false"
    assert float(md.find("DefaultExperiment").get("stepSize")) == TS
    if version == 3:
        assert float(cs.get("fixedInternalStepSize")) == TS
    with zipfile.ZipFile(folder / "paper_agent1.fmu") as z:
        platform = "x86_64-linux" if version == 3 else "linux64"
        assert f"binaries/{platform}/paper_agent1.so" in z.namelist()
        sources = {f"sources/paper_agent1_fmi{version}.c", "sources/paper_agent1.c", "sources/paper.h"}
        assert sources <= set(z.namelist())


def test_the_fmus_are_synths_own_files_and_recorded_in_the_manifest(packages):
    from synth.emit.ownership import classify
    folder = packages[3]
    assert classify(folder) == ([], [])             # regenerating the folder replaces them
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["fmu"] == {"fmi": 3, "sample_period": TS, "files": [f"paper_{a}.fmu" for a in AGENTS]}
    (folder / "paper_other.fmu").write_bytes(b"mine")    # a name the manifest does not list is foreign
    try:
        assert classify(folder)[0] == ["paper_other.fmu"]
    finally:
        (folder / "paper_other.fmu").unlink()


def test_the_same_spec_gives_a_byte_identical_fmu(law, packages):
    from synth.emit.fmu.build import build_fmu
    from synth.emit.package import render
    again = render(law, "double", fmu={"fmi": 3, "sample_period": TS}).fmus[0]
    assert again.name == "paper_agent1.fmu"
    assert build_fmu(again) == (packages[3] / "paper_agent1.fmu").read_bytes()
    with zipfile.ZipFile(packages[3] / "paper_agent1.fmu") as z:
        infos = z.infolist()
    assert [i.filename for i in infos] == sorted(i.filename for i in infos)
    assert {i.date_time for i in infos} == {(1980, 1, 1, 0, 0, 0)}


@pytest.mark.parametrize("version", [3, 2])
def test_an_fmu_steps_as_the_packages_step_and_follows_its_input(law, packages, version, tmp_path):
    """agent1's FMU under fmpy against the package's own step() through the C backend: the same u
    and state to the bit; another x1 gives another u (the FMU reads its input)."""
    from synth.fmu.slave import load_slave
    from synth.simulate.adapters.c_runtime import CBackend
    s = load_slave(packages[version] / "paper_agent1.fmu", tmp_path / "unzip", version)
    be = CBackend(law)
    x, nbr, yhat, th, chi = np.array([0.9, 0.2]), np.array([0.4, 0.5]), np.array([1.0, 0.6]), [0.3], 0.2
    try:
        s.initialize({"yhat1_start": 1.0, "yhat2_start": 0.6, "theta_hat1_start": 0.3, "chi_start": 0.2})
        s.set({"x1": x[0], "x2": x[1], "agent3_yhat1": nbr[0], "agent3_yhat2": nbr[1]})
        u0 = s.get(["u"])[0]
        st, r = be.step(0, 0.0, TS, x, nbr, yhat, np.array(th), chi)
        assert st == 0 and s.status() == 0 and u0 == r.control.u and u0 != 0.0
        s.set({"x1": x[0] + 1e-3})
        assert s.get(["u"])[0] != u0
        s.set({"x1": x[0]})
        s.do_step(0.0, TS)
        assert s.get(["yhat1", "yhat2", "theta_hat1", "chi"]) == [*r.yhat, *r.theta_hat[:1], r.chi]
        with pytest.raises(Exception, match="doStep|Error|error"):
            s.do_step(TS, 1.5 * TS)                 # the controller runs at Ts: half a sample is refused
    finally:
        s.close()


@pytest.mark.parametrize("version", [3, 2])
def test_fmu_test_agrees_with_the_host_to_the_bit(version, tmp_path, capsys):
    out = tmp_path / "run"
    rc = main(["fmu-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", str(TS), "--horizon", "0.002",
               "--fmi", str(version), "--out", str(out), *(["--mcap"] if version == 3 else [])])
    text = capsys.readouterr().out
    assert rc == 0, text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["agree"] and summary["samples"] == 50 and summary["fmi"] == f"{version}.0"
    assert summary["max_du"] <= 1e-12 and set(summary["agents"]) == set(AGENTS)
    assert all(a["samples"] == 50 and a["max_dstate"] == 0.0 and a["max_dx"] == 0.0
               for a in summary["agents"].values())
    assert sorted(p.name for p in out.glob("*.fmu")) == [f"paper_{a}.fmu" for a in AGENTS]
    assert "agrees with the host's sampled run" in text
    if version == 3:
        _the_mcap_is_the_sampled_runs(out / "case2.mcap", tmp_path / "host")
        # the folder with its MCAP is fmu-test's own: a second run may replace it
        assert main(["fmu-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", str(TS),
                     "--horizon", "0.0002", "--out", str(out)]) == 0
        assert not (out / "case2.mcap").exists()


def _the_mcap_is_the_sampled_runs(path, host) -> None:
    """fmu-test --mcap: the FMUs' u and x over time equal the host's own sampled record."""
    from synth.mcap_log import read_mcap
    assert main(["simulate", "--plant", str(PAPER), "--case", "case2", "--sample-period", str(TS), "--horizon",
                 "0.002", "--quiet", "--no-figures", "--out", str(host)]) == 0
    rec = np.load(host / "case2.npz")
    got = read_mcap(path)
    names = [str(a) for a in rec["agents"]]
    for i, a in enumerate(names):
        t, f = got[f"/{a}/u"]
        assert len(t) == 50 and np.array_equal(t, rec["t"][:50]) and np.array_equal(f["u"], rec["u"][:50, i])
        t, f = got[f"/{a}/x"]
        assert np.array_equal(t, rec["t"][:51]) and np.array_equal(f["x1"], rec["x"][:51, i, 0])
        assert set(got[f"/{a}/state"][1]) >= {"yhat1", "yhat2", "chi"}


@pytest.mark.parametrize(("args", "words"), [
    (["--fmu", "--fmi", "4", "--sample-period", "1e-4"], "--fmi"),
    (["--fmi", "2"], "add --fmu"),
    (["--sample-period", "1e-4"], "add --fmu"),
    (["--fmu", "--sample-period", "-1"], "positive"),
    (["--fmu", "--sample-period", "1e-4", "--precision", "float"], "precision float"),
], ids=["fmi-4", "fmi-without-fmu", "period-without-fmu", "negative-period", "float"])
def test_bad_fmu_options_are_refused_in_one_line(args, words, tmp_path, capsys):
    rc = main(["--plant", str(PAPER), "--out", str(tmp_path / "o"), *args])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and words in err, err
    assert not (tmp_path / "o").exists()


def test_fmu_test_refuses_a_bad_version_and_a_foreign_folder(tmp_path, capsys):
    base = ["fmu-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", str(TS), "--horizon", "0.002"]
    assert main([*base, "--fmi", "1", "--out", str(tmp_path / "o")]) == 2
    assert "--fmi" in capsys.readouterr().err
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep")
    assert main([*base, "--out", str(foreign)]) == 2
    err = capsys.readouterr().err
    assert "did not write" in err and len(err.strip().splitlines()) == 1
    assert (foreign / "notes.txt").read_text() == "keep"
