"""The compiled sampled-data loop against the Python reference loop, on the same runs.

Both call the generated step() of the same package; the compiled loop also integrates the
plants with CasADi-generated C and takes its summary from step's own outputs. They must give
the same verdicts, the same failure (agent, signal, time, words), the same stored record and
the same summary to about 1e-12.
"""

from __future__ import annotations

import math
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

import synth
from synth.simulate import sampled, simulate
from synth.simulate.records import AgentSummary

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
PAPER_INPUT = ROOT / "tests" / "data" / "paper_input.yaml"


@pytest.fixture(scope="module")
def paper():
    design = synth.load_spec(PAPER).at_order()
    return design, synth.derive(design)


@pytest.fixture(scope="module")
def paper_input():
    design = synth.load_spec(PAPER_INPUT).at_order()
    return design, synth.derive(design)


def _both(dl, case, Ts, horizon, **kw):
    design, law = dl
    out = {}
    for loop in ("compiled", "python"):
        r = simulate(design, case=case, law=law, quiet=True, sample_period=Ts, horizon=horizon,
                     sampled_loop=loop, **kw)
        out[loop] = r.cases[0]
    return out["compiled"], out["python"]


def _same_summary(a: tuple[AgentSummary, ...], b: tuple[AgentSummary, ...]) -> None:
    assert [s.agent for s in a] == [s.agent for s in b]
    for x, y in zip(a, b):
        for f in fields(AgentSummary):
            if f.name == "agent":
                continue
            vx, vy = getattr(x, f.name), getattr(y, f.name)
            if math.isinf(vy):
                assert vx == vy, (x.agent, f.name)
            else:
                assert vx == pytest.approx(vy, rel=1e-12, abs=1e-300), (x.agent, f.name, vx, vy)


def _same_run(c, p) -> None:
    assert "compiled loop" in c.stats.method and "compiled" not in p.stats.method
    assert c.ok == p.ok
    assert c.failure == p.failure
    assert c.stats.steps == p.stats.steps and c.stats.nfev == p.stats.nfev
    _same_summary(c.summary, p.summary)
    np.testing.assert_array_equal(c.trajectory.t, p.trajectory.t)
    np.testing.assert_allclose(c.trajectory["x"], p.trajectory["x"], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(c.trajectory["chi"], p.trajectory["chi"], rtol=1e-12, atol=1e-12)
    # The law's signals at the stored rows: computed in C by the compiled loop, by the wrapper here.
    for key in ("nu", "zbar", "zeta_filter", "u", "ubar", "chi_dot", "zeta_track"):
        np.testing.assert_allclose(c.trajectory[key], p.trajectory[key], rtol=1e-12, atol=1e-12, err_msg=key)


@pytest.mark.parametrize("case", ["case1", "case2"])
def test_a_run_that_holds_is_the_same(paper, case):
    c, p = _both(paper, case, 4e-5, 0.08)
    assert p.ok and c.ok
    _same_run(c, p)


@pytest.mark.parametrize(("case", "Ts", "kind"), [("case1", 1e-3, "backend"), ("case2", 0.02, "funnel left"),
                                                  ("case1", 0.02, "funnel left")])
def test_a_failing_run_fails_at_the_same_sample_with_the_same_report(paper, case, Ts, kind):
    c, p = _both(paper, case, Ts, 2.0)
    assert p.failure is not None and p.failure.kind == kind
    _same_run(c, p)


def test_a_thinned_run_keeps_the_full_rate_summary(paper, monkeypatch):
    # Thinning (the record on the output grid, the summary at every sample) starts at 20000
    # samples; lowered here so that the Python loop stays short.
    monkeypatch.setattr(sampled, "THIN_ABOVE", 100)
    c, p = _both(paper, "case2", 1e-4, 0.2, dt_out=0.01)
    assert len(p.trajectory.t) == 21 and p.summary is not None
    _same_run(c, p)


def test_a_thinned_failing_run_keeps_its_last_sample(paper, monkeypatch):
    monkeypatch.setattr(sampled, "THIN_ABOVE", 10)
    c, p = _both(paper, "case1", 1e-3, 2.0, dt_out=0.05)
    assert p.failure is not None
    _same_run(c, p)


def test_the_reference_fed_in_under_leader_input(paper_input):
    c, p = _both(paper_input, "case2", 1e-4, 0.1)
    _same_run(c, p)


def test_a_float_package(paper):
    c, p = _both(paper, "case2", 1e-4, 0.1, backend_options={"precision": "float"})
    _same_run(c, p)


def test_plant_substeps_beyond_one(paper):
    # Ts = 3.5e-4 s takes 4 substeps of the plants per sample.
    c, p = _both(paper, "case2", 3.5e-4, 0.2)
    _same_run(c, p)


def test_progress_reports_the_simulated_time(paper):
    design, law = paper
    seen: list[float] = []
    simulate(design, case="case2", law=law, quiet=True, sample_period=1e-4, horizon=0.5,
             progress=seen.append)
    assert seen and seen == sorted(seen) and seen[-1] == pytest.approx(0.5)


def test_noise_runs_the_python_loop(paper):
    design, law = paper
    r = simulate(design, case="case2", law=law, quiet=True, sample_period=1e-3, horizon=0.05,
                 measurement_noise=lambda t, x: x)
    assert "compiled" not in r.cases[0].stats.method


def test_the_loop_cache_must_be_private(tmp_path):
    from synth.errors import OutputError
    from synth.simulate.sampled_c import private_folder
    ok = private_folder(tmp_path / "mine")
    assert ok.is_dir() and (ok.stat().st_mode & 0o777) == 0o700
    open_dir = tmp_path / "open"
    open_dir.mkdir()
    open_dir.chmod(0o777)
    link = tmp_path / "link"
    link.symlink_to(ok)
    for bad in (open_dir, link):
        with pytest.raises(OutputError):
            private_folder(bad)


def test_only_c_identifiers_reach_the_loop_s_c(paper):
    from synth.errors import GenerationError
    from synth.simulate import sampled_c
    from synth.simulate.adapters.c_runtime import CBackend
    from synth.simulate.closed_loop import build_closed_loop
    design, law = paper
    be = CBackend(law)

    class Agent:
        def __init__(self, w, name):
            self.c_name, self.y0_input = name, w.y0_input

    class Module:
        AGENTS = [Agent(w, "x */ int evil; /*" if i == 0 else w.c_name) for i, w in enumerate(be.mod.AGENTS)]
    with pytest.raises(GenerationError, match="not a C identifier"):
        sampled_c.render_sources(law, build_closed_loop(law, "case2"), Module)


def test_a_cached_build_cleans_what_a_killed_build_left(tmp_path, monkeypatch) -> None:
    """Each build has its own temporary folder (two threads may build one library); one that a
    killed process left behind is removed by a later build once it is an hour old, not before."""
    import os
    import time

    from synth.simulate.sampled_c import STALE_BUILD, cached_library
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "cache"))
    built: list[Path] = []

    def build(tmp: Path) -> None:
        built.append(tmp)
        (tmp / "lib.so").write_bytes(b"x")

    first = cached_library("loops", b"a", "lib.so", build)
    root = first.parent.parent
    old, fresh = root / ".dead.1.old.tmp", root / ".dead.2.new.tmp"
    old.mkdir()
    fresh.mkdir()
    past = time.time() - STALE_BUILD - 60
    os.utime(old, (past, past))
    assert cached_library("loops", b"a", "lib.so", build) == first and len(built) == 1     # a hit: no build
    second = cached_library("loops", b"b", "lib.so", build)
    assert second.read_bytes() == b"x" and len(built) == 2 and built[0] != built[1]
    assert not old.exists() and fresh.exists()
    assert not any(p.exists() for p in built)          # each temporary folder was renamed into place
