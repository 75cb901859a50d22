"""``--mcap`` (issue 26, item 3): a run's record as MCAP, read back with the mcap package.

The simulate record is compared with the NPZ of the same run array by array, sample by sample,
bit for bit (a non-finite value is left out of its message and read back as NaN); the file is
the same bytes for the same run; every message is valid against its channel's JSON Schema, and
every schema is of the shape Foxglove's JSON Schema reader takes (an object root, one type per
field). deploy-test and pil write their own records (slow: processes and QEMU).
"""

from __future__ import annotations

import json
import math
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap")

from mcap.reader import make_reader  # noqa: E402

from synth.cli import main  # noqa: E402
from synth.mcap_log import read_mcap, record_signals, signal, write_mcap  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
# The types Foxglove's parseJsonSchema maps to a field (packages/mcap-support): one string each.
FOXGLOVE_TYPES = {"number", "integer", "boolean", "string"}
# a channel of each kind: per agent scalar and vector, common number and boolean
SOME = ["/agent1/u", "/agent3/x", "/agent2/thhat", "/beta", "/on_grid"]


def _simulate(out: Path) -> int:
    return main(["simulate", "--plant", str(PAPER), "--case", "case2", "--horizon", "0.05", "--out", str(out),
                 "--no-figures", "--quiet", "--mcap"])


@pytest.fixture(scope="module")
def case2(tmp_path_factory) -> Path:
    """`synth simulate --plant specs/paper.yaml --case case2 --mcap`, 0.05 s."""
    out = tmp_path_factory.mktemp("sim") / "paper"
    assert _simulate(out) == 0
    return out


@pytest.fixture(scope="module")
def raw(case2):
    """The file read with the mcap package: (summary, metadata, [(schema id, topic, message)]) of
    the channels of :data:`SOME` (the whole file: test_simulate_mcap_reads_back_equal_to_the_npz)."""
    with open(case2 / "case2.mcap", "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        meta = {r.name: r.metadata for r in reader.iter_metadata()}
        msgs = [(s.id, c.topic, m) for s, c, m in reader.iter_messages(topics=SOME, log_time_order=False)
                if s is not None]
    assert summary is not None
    return summary, meta, msgs


def _expected_topics(npz) -> dict[str, tuple[str, np.ndarray]]:
    """topic -> (NPZ key, the (T, k) columns it must hold), from the NPZ alone."""
    agents = [str(a) for a in npz["agents"]]
    T = len(npz["t"])
    out = {}
    for key in npz.files:
        a = npz[key]
        if key in ("t", "agents"):
            continue
        if a.shape == (T,):
            out[f"/{key}"] = (key, a[:, None])
        else:
            for i, nm in enumerate(agents):
                out[f"/{nm}/{key}"] = (key, a[:, i].reshape(T, -1))
    return out


def test_simulate_mcap_reads_back_equal_to_the_npz(case2):
    npz = np.load(case2 / "case2.npz")
    got = read_mcap(case2 / "case2.mcap")
    expected = _expected_topics(npz)
    assert set(got) == set(expected)              # one channel per agent and array, none more
    for topic, (key, cols) in expected.items():
        t, fields = got[topic]
        assert np.array_equal(t, npz["t"]), topic     # every sample, its exact time
        names = [key] if npz[key].ndim == 1 or npz[key].ndim == 2 and topic.count("/") == 2 else \
            [f"{key}{k + 1}" for k in range(cols.shape[1])]
        assert list(fields) == names, topic
        for k, f in enumerate(names):
            assert fields[f].dtype == cols.dtype or cols.dtype.kind == "f", (topic, f)
            assert np.array_equal(fields[f], cols[:, k], equal_nan=True), (topic, f)


def test_log_times_are_the_simulated_times_in_nanoseconds(case2, raw):
    t = np.load(case2 / "case2.npz")["t"]
    summary, meta, msgs = raw
    assert summary.statistics is not None and summary.statistics.message_start_time == 0
    assert summary.statistics.message_end_time == round(t[-1] * 1e9)
    stamps = [(m.sequence, m.log_time, m.publish_time) for _s, topic, m in msgs if topic == "/agent1/u"]
    assert [k for k, _l, _p in stamps] == list(range(len(t)))
    assert all(lt == pt == round(t[k] * 1e9) for k, lt, pt in stamps)
    assert meta["synth"]["command"] == "simulate" and meta["synth"]["case"] == "case2"
    assert meta["synth"]["design"] == "paper"
    # what the record is, and nothing of when it was written
    assert set(meta) == {"synth"} and set(meta["synth"]) == {"command", "design", "spec_digest", "sample_period",
                                                             "case", "backend"}


def test_the_file_is_the_same_bytes_for_the_same_record(case2, raw, tmp_path):
    # Rewritten from the run's NPZ (with the file's own metadata): the same bytes, so the same run
    # (whose NPZ is the same) writes the same file. No wall-clock time, no set order, in it.
    npz = np.load(case2 / "case2.npz")
    arrays = {k: npz[k] for k in npz.files}
    again = write_mcap(tmp_path / "again.mcap", record_signals([str(a) for a in arrays["agents"]], arrays),
                       metadata=raw[1]["synth"])
    assert again.read_bytes() == (case2 / "case2.mcap").read_bytes()


def test_every_message_is_valid_against_a_schema_foxglove_reads(raw):
    import jsonschema
    summary, _meta, msgs = raw
    schemas = {sid: json.loads(s.data) for sid, s in summary.schemas.items()}
    for sid, s in schemas.items():
        assert summary.schemas[sid].encoding == "jsonschema"
        assert s["type"] == "object" and s["properties"]["t"]["type"] == "number"
        assert all(isinstance(p["type"], str) and p["type"] in FOXGLOVE_TYPES for p in s["properties"].values())
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    check = {sid: jsonschema.validators.validator_for(s)(s) for sid, s in schemas.items()}
    for sid, _topic, m in msgs:
        check[sid].validate(json.loads(m.data))
    assert {topic for _s, topic, _m in msgs} == set(SOME)


def test_a_non_finite_value_is_left_out_and_read_back_as_nan(tmp_path):
    t = np.array([0.0, 0.1, 0.2])
    th = np.array([[[1.0, np.nan], [2.0, 3.0]]] * 3)        # agent a has 1 parameter of the widest 2
    u = np.array([[np.nan, 1.0], [np.inf, 2.0], [1e-300, -0.0]])
    signals = record_signals(["a", "b"], {"t": t, "thhat": th, "u": u, "ok": np.array([True, False, True])})
    signals.append(signal("/a/status", "status", t[:2], np.array([0, 7])))
    path = write_mcap(tmp_path / "r.mcap", signals, metadata={"case": "x"})
    got = read_mcap(path)
    assert list(got["/a/thhat"][1]) == ["thhat1"] and list(got["/b/thhat"][1]) == ["thhat1", "thhat2"]
    ua = got["/a/u"][1]["u"]
    assert math.isnan(ua[0]) and math.isnan(ua[1]) and ua[2] == 1e-300     # NaN and inf: left out
    assert np.array_equal(got["/b/u"][1]["u"], u[:, 1]) and math.copysign(1, got["/b/u"][1]["u"][2]) == -1
    assert got["/ok"][1]["ok"].tolist() == [True, False, True]
    assert got["/a/status"][1]["status"].tolist() == [0, 7] and got["/a/status"][0].tolist() == [0.0, 0.1]
    with open(path, "rb") as fh:
        raw = [m.data for _s, c, m in make_reader(fh).iter_messages(topics=["/a/u"])]
    assert raw[0] == b'{"t":0.0}' and b"null" not in b"".join(raw) and b"Infinity" not in b"".join(raw)


def test_mcap_without_the_package_is_one_line_and_writes_nothing(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "mcap.writer", None)          # import mcap.writer fails
    rc = _simulate(tmp_path / "o")
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err and "pip install 'synth[mcap]'" in err, err
    assert not (tmp_path / "o").exists()


def test_deploy_test_mcap_needs_an_out_folder(capsys):
    rc = main(["deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", "4e-5",
               "--horizon", "0.002", "--mcap"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err and "'--out'" in err and "--mcap" in err, err


@pytest.mark.slow
def test_deploy_test_mcap_holds_what_the_processes_logged(tmp_path):
    from synth.emit.build import compiler
    from tests.test_dds_nodes import _have_dds
    if compiler() is None or not _have_dds():
        pytest.skip("Cyclone DDS is not installed")
    out = tmp_path / "dep"
    rc = main(["deploy-test", "--plant", str(PAPER), "--case", "case2", "--sample-period", "4e-5",
               "--horizon", "0.002", "--out", str(out), "--mcap"])
    assert rc == 0
    got = read_mcap(out / "case2.mcap")
    Ts = 4e-5
    for nm in ("agent1", "agent2", "agent3", "agent4"):
        rows = [line.split() for line in (out / f"{nm}_out.log").read_text().splitlines() if line[:1].isdigit()]
        assert len(rows) == 50
        t, f = got[f"/{nm}/u"]
        assert np.array_equal(f["u"], [float.fromhex(r[2]) for r in rows]) and np.array_equal(t, Ts * np.arange(50))
        assert got[f"/{nm}/status"][1]["status"].tolist() == [int(r[1]) for r in rows]
        t, f = got[f"/{nm}/yhat_d"]               # the state after sample k, at t_{k+1}, after its initial value
        assert len(t) == 51 and t[1] == Ts and np.array_equal(f["yhat_d2"][1:], [float.fromhex(r[4]) for r in rows])
        assert np.array_equal(got[f"/{nm}/thhat"][1]["thhat1"][1:], [float.fromhex(r[5]) for r in rows])
    plant = [line.split() for line in (out / "plant_out.log").read_text().splitlines() if line[:1].isdigit()]
    assert np.array_equal(got["/agent4/x"][1]["x2"][1:], [float.fromhex(r[8]) for r in plant])
    assert got["/agent1/x"][1]["x1"][0] == 2.0               # the spec's x0


@pytest.mark.slow
def test_pil_mcap_is_the_pil_runs_record(tmp_path):
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("qemu-system-arm") is None:
        pytest.skip("the PIL tools are not installed")
    out = tmp_path / "pil"
    rc = main(["pil", "--plant", str(PAPER), "--case", "case1", "--sample-period", "2e-5", "--horizon", "0.001",
               "--out", str(out), "--quiet", "--mcap"])
    assert rc == 0
    npz = np.load(out / "case1.npz")
    got = read_mcap(out / "case1.mcap")
    assert np.array_equal(got["/agent2/u"][1]["u"], npz["u"][:, 1]) and np.array_equal(got["/agent2/u"][0], npz["t"])
    with open(out / "case1.mcap", "rb") as fh:
        meta = {r.name: r.metadata for r in make_reader(fh).iter_metadata()}
    assert meta["synth"]["command"] == "pil"
