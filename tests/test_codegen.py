"""The generated C against the CasADi law, and the guarantees of synth.emit's writer.

* The C computes the derived law: at 1000 seeded points per agent inside the funnels
  (|zeta| < 0.95), double matches CasADi to 1e-12 relative; float to the bound below.
* The output folder: byte-identical regeneration, no absolute paths or timestamps, the
  banner in every file, refusal of foreign and edited files, --force, and a failed run
  (bad spec, template error, failing compile) that leaves the previous output intact.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import jinja2
import numpy as np
import pytest
from codegen_points import random_points
from test_float_precision import BOUND_SCALED_MAX

import synth
from synth import emit
from synth.emit.backends.python.loader import load_wrapper
from synth.errors import GenerationError, OutputError, SpecError

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
CHAIN = ROOT / "specs" / "bench_chain.yaml"
POINTS = 1000
# float C against the double CasADi law at |zeta| <= 0.9, inputs rounded to float for both:
# the scaled error |f - d| / max(|d|, 1) of u, nu, theta_hat_dot and chi_dot is held to the
# bounds of tests/test_float_precision.py (twice its measured max); the other outputs to twice
# their measured max here (the diagnostics and e, alpha below 1e-6). The proof's filter M O
# (the default) makes nu, and through it ubar, u and chi_dot, up to 5.3 / 0.19 = 27 times larger
# at |zeta| = 0.9 than the printed O/M did: measured here u 9.5e-5, chi_dot 9.5e-5, ubar 3.3e-5
# (printed form: ubar 1.3e-5, the others within BOUND_SCALED_MAX), so those are held to twice that.
FLOAT_SCALED_MAX = {**BOUND_SCALED_MAX, "u": 2e-4, "chi_dot": 2e-4, "ubar": 7e-5, "zbar": 2e-6,
                    "zeta_filter": 2e-6, "e": 2e-6, "alpha": 2e-6, "zeta_track": 2e-6}


def _flat(v) -> np.ndarray:
    return np.asarray(v, dtype=float).ravel()


def _compare(design, module, rtol, atol, zeta_max, seed):
    law = synth.derive(design)
    for a in law.agents:
        agent = module.AGENTS[a.index]
        for t, yhat, y_nbr, x, th, chi in random_points(design, a, POINTS, seed + a.index, zeta_max):
            f = agent.filter(t, yhat, y_nbr)
            ref_f = [float(v) for v in a.filter(t, yhat, y_nbr)]
            c = agent.control(t, x, yhat, th, chi, f)
            # The reference gets the reference nu: errors do not feed through.
            ref_c = a.control(t, x, yhat, th, chi, ref_f[0])
            got = np.concatenate([[f.nu, f.zbar, f.zeta_filter, c.u, c.ubar, c.chi_dot], c.theta_hat_dot,
                                  c.e, c.alpha, [c.zeta_track]])
            want = np.concatenate([ref_f, *[_flat(ref_c[k]) for k in range(7)]])
            np.testing.assert_allclose(got, want, rtol=rtol, atol=atol,
                                       err_msg=f"{design.name} agent {a.name} at t={t}")


@pytest.fixture(scope="module")
def paper_double(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_double") / "paper"
    emit.generate(PAPER, out=out)
    return load_wrapper(out)


@pytest.mark.slow
def test_paper_double_matches_casadi(paper_double):
    _compare(synth.load_spec(PAPER).at_order(None), paper_double, 1e-12, 0.0, 0.95, seed=10)


@pytest.mark.parametrize("order", [1, 3])
def test_chain_double_matches_casadi(tmp_path, order):
    design = synth.load_spec(CHAIN).at_order(order)
    emit.generate(design, out=tmp_path / "chain")
    _compare(design, load_wrapper(tmp_path / "chain"), 1e-12, 0.0, 0.95, seed=20 + order)


@pytest.mark.slow
def test_paper_float_matches_casadi_to_measured_bound(tmp_path):
    design = synth.load_spec(PAPER).at_order(None)
    r = emit.generate(design, out=tmp_path / "paper_f", precision="float")
    module = load_wrapper(r.out_dir)
    assert module.PRECISION == "float"
    f32 = lambda v: np.asarray(v, dtype=np.float32).astype(float)  # noqa: E731
    law = synth.derive(design)
    worst = dict.fromkeys(FLOAT_SCALED_MAX, 0.0)
    for a in law.agents:
        agent = module.AGENTS[a.index]
        for point in random_points(design, a, POINTS, 30 + a.index, 0.9):
            t, yhat, y_nbr, x, th, chi = (f32(v) for v in point)
            t, chi = float(t), float(chi)
            f = agent.filter(t, yhat, y_nbr)
            ref_f = [float(v) for v in a.filter(t, yhat, y_nbr)]
            c = agent.control(t, x, yhat, th, chi, f)
            ref_c = dict(zip(("u", "ubar", "chi_dot", "theta_hat_dot", "e", "alpha", "zeta_track"),
                             a.control(t, x, yhat, th, chi, ref_f[0])))
            pairs = {"nu": (f.nu, ref_f[0]), "zbar": (f.zbar, ref_f[1]), "zeta_filter": (f.zeta_filter, ref_f[2]),
                     **{k: (getattr(c, k), ref_c[k]) for k in ref_c}}
            for k, (got, want) in pairs.items():
                got, want = _flat(got), _flat(want)
                err = np.abs(got - want) / np.maximum(np.abs(want), 1.0)
                worst[k] = max(worst[k], float(err.max()) if err.size else 0.0)
    for k, bound in FLOAT_SCALED_MAX.items():
        assert worst[k] <= bound, (k, worst[k], bound)
    assert worst["u"] > 1e-9                 # computed in float, not silently in double


def test_float_source_is_single_precision_throughout(tmp_path):
    r = emit.generate(CHAIN, order=3, out=tmp_path / "c", precision="float")
    c = (r.out_dir / "bench_chain_chain.c").read_text() + (r.out_dir / "bench_chain_sim.c").read_text()
    assert "double" not in c and "double" not in (r.out_dir / "bench_chain.h").read_text()
    # every floating literal carries the f suffix, every math call is the float variant
    assert not re.findall(r"(?<![\w.])\d+\.\d*(?:e[+-]?\d+)?(?![\w.f])", c)
    assert not re.findall(r"\b(sin|cos|exp|log|sqrt|fabs|pow)\(", c)
    assert "sinf(" in c and "expf(" in c and "logf(" in c


def test_one_translation_unit_per_agent_with_its_own_static_kernels():
    package = emit.render(synth.derive(PAPER))
    agents = [f"agent{i}" for i in range(1, 5)]
    assert sorted(package.c_files) == sorted([f"paper_{a}.c" for a in agents] + ["paper_sim.c", "paper_status.c"])
    filters = set()
    for a in agents:
        c = package.files[f"paper_{a}.c"]
        # each file holds exactly its agent's filter and control kernel, static
        filters |= set(re.findall(r"^static int (paper_k_filter_k\d+)\(", c, re.M))
        assert len(re.findall(r"^static int paper_k_filter_k\d+\(", c, re.M)) == 1
        assert len(re.findall(r"^static int paper_k_control_k\d+\(", c, re.M)) == 1
        exported = re.findall(r"^(?:paper_status |int |const char \*)(\w+)\(", c, re.M)
        assert sorted(exported) == sorted(f"paper_{a}_{f}" for f in ("filter", "control", "step", "trigger"))
        assert re.findall(r"#include <([^>]+)>", c) == ["math.h", "stddef.h", "stdint.h"]
        assert "malloc" not in c and "casadi_" not in c.replace("paper_casadi_", "")
        assert not re.search(r"\bint\s+(k|len|d|y_nbr_len|status)\b", c), "an integer that is not int32_t"
    # agents 1, 2 and 4 share one filter kernel (same in-weights, not pinned); 3 is pinned
    assert len(filters) == 2
    sim = package.files["paper_sim.c"]
    assert re.findall(r"^(?:paper_status |const char \*)(\w+)\(", sim, re.M) == ["paper_network_eval"]
    assert "_k_" not in sim                  # no kernel: the network file only calls the agents
    assert re.findall(r"^const char \*(\w+)\(", package.files["paper_status.c"], re.M) == ["paper_status_name"]
    header = package.files["paper.h"]
    assert re.search(r"typedef enum \{\s*PAPER_OK = 0,", header) and "} paper_status;" in header
    assert "#define PAPER_OK" not in header


def test_kernels_have_no_null_pointer_tests_and_read_no_empty_input():
    """The API passes every argument, so CasADi's `arg[i] ? ... : 0` / `if (res[i]!=0)` are gone;
    agent 3 hears no agent and passes y_nbr (an empty input) as NULL, never read."""
    files = emit.render(synth.derive(PAPER)).files
    bodies = []
    for i in range(1, 5):
        c = files[f"paper_agent{i}.c"]
        kernels = c[:c.index("API layer")]
        assert re.search(r"arg\[\d+\]\[\d+\]", kernels) and re.search(r"res\[\d+\]\[\d+\]=", kernels)
        assert "?" not in kernels and "!=0" not in kernels
        bodies += re.findall(r"^static int paper_k_filter_k\d+\(.*?^}", kernels, re.M | re.S)
        assert ("arg[2] = NULL;" in c) == (i == 3)
        assert re.search(r"\b0\);|= 0;\s*/\* y_nbr", c) is None   # null pointers are spelt NULL
    assert len(bodies) == 4 and sum("arg[2]" in b for b in bodies) == 3
    assert "agent3_filter(t, state[2].yhat, NULL," in files["paper_sim.c"]


def test_sparse_kernel_outputs_are_refused():
    """The API relies on the kernel writing every entry of every output."""
    import casadi as ca

    from synth.emit.backends.c.config import precision
    from synth.emit.backends.c.kernels import print_kernels
    x = ca.SX.sym("x", 2)
    f = ca.Function("control_k0", [x], [ca.vertcat(x[0], ca.SX(1, 1))])
    assert not f.sparsity_out(0).is_dense()
    with pytest.raises(GenerationError, match="not dense"):
        print_kernels([f], "p", precision("double"))


# ----------------------------------------------------------------------------- the folder

def test_every_file_carries_the_banner_and_no_machine_data(tmp_path):
    r = emit.generate(PAPER, out=tmp_path / "p")
    for name in r.files:
        text = (r.out_dir / name).read_text()
        first = text.split("\n", 1)[0] if name != "manifest.json" else json.loads(text)["generated_by"]
        assert "generated by synth from paper.yaml; do not edit" in first, name
        assert str(tmp_path) not in text and str(ROOT) not in text, name
        assert not re.search(r"20\d\d-\d\d-\d\d", text), name
    manifest = json.loads((r.out_dir / "manifest.json").read_text())
    assert manifest["order"] == 2 and manifest["precision"] == "double"
    assert manifest["spec_digest"] == synth.load_spec(PAPER).digest
    assert set(manifest["files"]) == set(r.files) - {"manifest.json"}
    assert manifest["sizes"]["n_agents"] == 4


def test_regeneration_is_byte_identical(tmp_path):
    a = emit.generate(PAPER, out=tmp_path / "a", compile_check=False)
    b = emit.generate(PAPER, out=tmp_path / "elsewhere" / "b", compile_check=False)
    for name in a.files:
        assert (a.out_dir / name).read_bytes() == (b.out_dir / name).read_bytes(), name
    emit.generate(PAPER, out=tmp_path / "a", compile_check=False)   # over its own output: no force
    assert emit.render(synth.derive(PAPER)).files == emit.render(synth.derive(PAPER)).files


def test_default_output_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    r = emit.generate(PAPER, compile_check=False)
    assert r.out_dir == Path("generated") / "paper" and (tmp_path / "generated/paper/paper.h").exists()


def test_refuses_foreign_files_and_edits_without_force(tmp_path):
    out = tmp_path / "p"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(OutputError, match="did not write"):
        emit.generate(PAPER, out=out, compile_check=False)
    assert (out / "notes.txt").read_text() == "mine"
    (out / "notes.txt").unlink()
    emit.generate(PAPER, out=out, compile_check=False)            # empty folder: fine
    (out / "build").mkdir()                                       # build products are not foreign
    (out / "build" / "libpaper.so").write_bytes(b"\0")
    emit.generate(PAPER, out=out, compile_check=False)
    (out / "extra.c").write_text("int x;\n")
    with pytest.raises(OutputError, match="extra.c"):
        emit.generate(PAPER, out=out, compile_check=False)
    (out / "extra.c").unlink()
    edited = (out / "paper.h").read_text() + "/* tuned */\n"
    (out / "paper.h").write_text(edited)
    with pytest.raises(OutputError, match="paper.h changed"):
        emit.generate(PAPER, out=out, compile_check=False)
    assert (out / "paper.h").read_text() == edited
    emit.generate(PAPER, out=out, force=True, compile_check=False)
    assert "tuned" not in (out / "paper.h").read_text()


def test_refuses_a_file_the_current_folder_or_a_repository(tmp_path, monkeypatch):
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="not a folder"):
        emit.generate(PAPER, out=tmp_path / "f", force=True, compile_check=False)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputError, match="current folder"):
        emit.generate(PAPER, out=".", force=True, compile_check=False)
    (tmp_path / "repo" / ".git").mkdir(parents=True)
    with pytest.raises(OutputError, match="repository"):
        emit.generate(PAPER, out=tmp_path / "repo", force=True, compile_check=False)


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _no_leftovers(parent: Path) -> None:
    # The lock file beside the target stays (it carries the journal); staging folders must not.
    assert not [p for p in parent.iterdir() if p.name.startswith(".") and "synth-" in p.name
                and not p.name.endswith(".synth-lock")]


def test_failed_runs_leave_the_previous_output_intact(tmp_path, monkeypatch):
    out = tmp_path / "p"
    emit.generate(PAPER, out=out, compile_check=False)
    before = _snapshot(out)

    bad = tmp_path / "bad.yaml"
    bad.write_text(PAPER.read_text().replace("lambda: 2", "lambda: 0.5"))   # lambda <= iota
    with pytest.raises(SpecError):
        emit.generate(bad, out=out, force=True)
    assert _snapshot(out) == before

    broken = jinja2.Environment(loader=jinja2.DictLoader({}), undefined=jinja2.StrictUndefined)
    monkeypatch.setattr(emit.package, "_environment", lambda: broken)
    with pytest.raises(GenerationError, match="template"):
        emit.generate(PAPER, out=out, force=True)
    monkeypatch.undo()
    assert _snapshot(out) == before

    strict = jinja2.Environment(loader=jinja2.DictLoader({"c/header.h.j2": "{{ no_such_value }}"}),
                                undefined=jinja2.StrictUndefined)
    real_env = emit.package._environment()
    monkeypatch.setattr(emit.package, "_environment", lambda: jinja2.Environment(
        loader=jinja2.ChoiceLoader([strict.loader, real_env.loader]), undefined=jinja2.StrictUndefined))
    with pytest.raises(GenerationError, match="no_such_value"):
        emit.generate(PAPER, out=out, force=True)
    monkeypatch.undo()
    assert _snapshot(out) == before

    # A compiler that rejects everything: the compile check runs before the rename.
    monkeypatch.setenv("CC", "false")
    with pytest.raises(GenerationError, match="does not compile"):
        emit.generate(CHAIN, order=2, out=out, force=True)
    assert _snapshot(out) == before
    _no_leftovers(tmp_path)


def test_bad_precision_and_order_are_refused_before_writing(tmp_path):
    with pytest.raises(GenerationError, match="precision"):
        emit.generate(PAPER, out=tmp_path / "p", precision="half")
    with pytest.raises(SpecError):
        emit.generate(PAPER, order=3, out=tmp_path / "p")
    assert not (tmp_path / "p").exists()


@pytest.mark.parametrize("name", ["sim", "status"])
def test_agent_names_that_collide_with_the_plant_files_are_refused(tmp_path, name):
    spec = tmp_path / "clash.yaml"
    spec.write_text(PAPER.read_text().replace("agent4", name))
    with pytest.raises(GenerationError, match=f"paper_{name}.c would belong to both agent '{name}' and the plant"):
        emit.render(synth.derive(spec))


def test_colliding_agent_names_are_refused(tmp_path):
    text = PAPER.read_text().replace("name: agent4", "name: AGENT1").replace("agent4", "AGENT1")
    spec = tmp_path / "clash.yaml"
    spec.write_text(text)
    with pytest.raises(GenerationError, match="PAPER_AGENT1"):
        emit.generate(spec, out=tmp_path / "p")
    assert not (tmp_path / "p").exists()


def test_generated_makefile_builds_both_libraries(tmp_path):
    from synth.emit.build import make
    r = emit.generate(CHAIN, order=2, out=tmp_path / "c")
    make(r.out_dir, "all")
    assert (r.out_dir / "build" / "libbench_chain.so").exists()
    assert (r.out_dir / "build" / "libbench_chain.a").exists()
    make(r.out_dir, "clean")
    assert not (r.out_dir / "build").exists()


def test_a_non_editable_install_ships_the_backends_and_templates():
    """A `pip install .` copies only the packages and package data pyproject.toml names;
    the templates are read with importlib.resources from the package synth.templates.
    (Checked by hand too: wheel built, installed in a fresh venv, generate() run elsewhere.)"""
    import fnmatch
    import tomllib
    from importlib import resources
    conf = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    packages = conf.get("packages")
    if isinstance(packages, list):
        needed = sorted(".".join(p.relative_to(ROOT).parent.parts) for p in (ROOT / "synth").rglob("__init__.py")
                        if "__pycache__" not in p.parts)
        missing = [p for p in needed if p not in packages]
        assert not missing, f"pyproject.toml [tool.setuptools] packages lacks {missing}"
        assert "synth.templates" in packages and conf["package-dir"]["synth.templates"] == "templates"
    globs = conf["package-data"]["synth.templates"]
    for path in (ROOT / "templates").rglob("*.j2"):
        rel = str(path.relative_to(ROOT / "templates"))
        assert any(fnmatch.fnmatch(rel, g) for g in globs), f"{rel} is not package data"
        parts = rel.split("/")
        node = resources.files("synth.templates")
        for part in parts:
            node = node.joinpath(part)
        assert node.read_text() == path.read_text()
