"""The compiled continuous-time loop (method CVODE, the default where it can run) against scipy's Radau.

Each at its own default tolerances (CVODE rtol 1e-8, Radau 1e-6).
Short horizons: the same verdict, the same failure blame (kind, agent, signal) at the same time,
and peaks and worst ratios within 1e-4 relative where they are defined (a funnel left makes
peak |u| singular at the edge: whichever integrator gets nearer it sees a larger peak, so that
case compares the ratios and the blame only; docs/simulation-speed.md has the full table).
"""

from __future__ import annotations

import dataclasses
import shutil
import subprocess

import pytest

from synth.law.backstepping import derive
from synth.simulate import simulate
from synth.simulate.closed_loop import build_closed_loop, lifted_closed_loop
from synth.simulate.cvode_c import render_sources
from synth.simulate.integrator import StepLimitWarning
from synth.simulate.rhs import NetworkRhs
from synth.simulate.run import make_backend
from synth.spec.model import as_design

RATIOS = ("zbar_over_rho", "delta_over_beta1", "eps_over_beta2", "e_over_beta")
TOL = 1e-4


def _rel(a: float, b: float) -> float:
    return 0.0 if a == b else abs(a - b) / max(abs(b), 1e-300)


@pytest.fixture(scope="module")
def paper():
    design = as_design("specs/paper.yaml")
    return design, derive(design)


def _pair(design, law, case: str, **kw):
    radau = simulate(design, case=case, quiet=True, law=law, method="Radau", **kw).cases[0]
    cvode = simulate(design, case=case, quiet=True, law=law, method="CVODE", **kw).cases[0]
    return radau, cvode


def _assert_summaries_agree(radau, cvode, peak_tol: float | None = TOL) -> None:
    for a, b in zip(cvode.summary, radau.summary):
        for key in RATIOS:
            assert _rel(getattr(a, key), getattr(b, key)) < TOL, (a.agent, key, getattr(a, key), getattr(b, key))
        if peak_tol is not None:
            assert _rel(a.peak_u, b.peak_u) < peak_tol, (a.agent, a.peak_u, b.peak_u)


def test_cvode_agrees_with_radau_on_the_paper(paper) -> None:
    radau, cvode = _pair(*paper, "case1", horizon=0.2)
    assert cvode.stats.method == "CVODE" and radau.stats.method == "Radau"
    assert radau.failure is None and cvode.failure is None
    _assert_summaries_agree(radau, cvode)


def test_cvode_blames_the_same_agent_and_signal_as_radau() -> None:
    design = as_design("specs/compare/low-complexity.yaml")     # agent4 leaves step 2's funnel at 0.3995 s
    radau, cvode = _pair(design, derive(design), "case1", horizon=0.45)
    fr, fc = radau.failure, cvode.failure
    assert fr is not None and fc is not None
    assert (fc.kind, fc.agent, fc.signal) == (fr.kind, fr.agent, fr.signal) == (
        "funnel left", "agent4", "xi_2 = (x_2 - alpha_1)/rho_2")
    assert _rel(fc.time, fr.time) < TOL
    _assert_summaries_agree(radau, cvode, peak_tol=None)


def test_cvode_agrees_with_radau_on_the_counterexample() -> None:
    design = as_design("specs/counterexample_filter.yaml")
    radau, cvode = _pair(design, derive(design), "case1", horizon=0.2)
    assert (radau.failure is None) == (cvode.failure is None)
    # peak |u| of agent5 (3.08e-3) is not converged to 1e-4 at Radau's default tolerances
    # (docs/simulation-speed.md); the ratios agree to 1e-4
    _assert_summaries_agree(radau, cvode, peak_tol=1e-3)


def test_cvode_stops_at_the_step_limit(paper) -> None:
    design, law = paper
    with pytest.warns(StepLimitWarning, match="beyond the step limit of 20"):
        case = simulate(design, case="case1", quiet=True, law=law, method="CVODE", horizon=5.0,
                        max_steps=20).cases[0]
    f = case.failure
    assert f is not None and f.kind == "step limit"
    assert case.stats.steps == 20 and 0 < f.time < 5.0
    assert f.message.startswith(f"stopped after 20 solver steps, at t = {f.time:.6g} s of 5 s")
    assert "raise --max-steps or shorten the horizon" in f.message


def test_cvode_without_the_generated_c_runs_radau(paper) -> None:
    design, law = paper
    with pytest.warns(UserWarning, match=r"case1: the compiled loop \(--integrator cvode\) cannot run this case "
                      r"\(it calls the generated C \(backend 'c'\)\); Radau runs it"):
        case = simulate(design, case="case1", quiet=True, law=law, method="CVODE", horizon=0.05,
                        backend="casadi").cases[0]
    assert case.stats.method == "Radau"


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
def test_the_generated_loop_is_strict_c99(paper, tmp_path) -> None:
    design, law = paper
    be = make_backend("c", law)
    cl = build_closed_loop(law, "case1")
    sources = render_sources(lifted_closed_loop(law, "case1"), NetworkRhs(cl, law, be.network_call()), be.mod,
                             design.name)
    for name, text in sources.items():
        (tmp_path / name).write_text(text)
    proc = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-I", str(be.folder),
                           "-c", "cvode_loop.c", "-o", "cvode_loop.o"], cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_the_cli_runs_the_compiled_loop_when_asked(tmp_path, capsys) -> None:
    from synth.cli import main
    code = main(["simulate", "--plant", "specs/paper.yaml", "--case", "case1", "--horizon", "0.05", "--quiet",
                 "--no-figures", "--out", str(tmp_path / "r"), "--integrator", "cvode"])
    assert code == 0
    assert "case1 (c): ok; CVODE: " in capsys.readouterr().out


def test_cvode_without_sundials_is_one_line(tmp_path, capsys, monkeypatch) -> None:
    """A machine without libsundials-dev: the link fails, and the user reads one line naming it."""
    from synth.cli import main
    from synth.simulate import cvode_c
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "cache"))      # a cold cache: the loop is built
    monkeypatch.setattr(cvode_c, "LIBS", (*cvode_c.LIBS, "-lsundials_not_installed"))
    code = main(["simulate", "--plant", "specs/paper.yaml", "--case", "case1", "--horizon", "0.05", "--quiet",
                 "--no-figures", "--out", str(tmp_path / "r"), "--integrator", "cvode"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "apt-get install libsundials-dev" in err, err
    assert not (tmp_path / "r").exists()


def test_cvode_with_a_sample_period_is_refused_not_ignored(tmp_path, capsys) -> None:
    from synth.cli import main
    code = main(["simulate", "--plant", "specs/paper.yaml", "--case", "case1", "--horizon", "0.05", "--quiet",
                 "--no-figures", "--out", str(tmp_path / "r"), "--integrator", "cvode", "--sample-period", "4e-5"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and "drop --integrator or --sample-period" in err, err
    assert not (tmp_path / "r").exists()


def test_cvode_stops_at_a_funnels_edge_where_radau_does() -> None:
    # Without the shortest step (10 ulp, as Radau's collapse test) CVODE crept towards agent1's
    # edge in ever shorter steps, to the step limit.
    design = as_design("specs/compare/ppc-known-gain.yaml")
    radau, cvode = _pair(design, derive(design), "case2", horizon=0.3, max_steps=2000)
    fr, fc = radau.failure, cvode.failure
    assert fr is not None and fc is not None
    assert (fc.kind, fc.agent, fc.signal) == (fr.kind, fr.agent, fr.signal) == (
        "funnel left", "agent1", "zeta_track = eps/beta_2")
    assert _rel(fc.time, fr.time) < TOL


def test_the_default_is_cvode_at_its_own_tolerances(paper) -> None:
    design, law = paper
    case = simulate(design, case="case1", quiet=True, law=law, horizon=0.05).cases[0]
    tight = simulate(design, case="case1", quiet=True, law=law, horizon=0.05, method="CVODE",
                     rtol=1e-8, atol=1e-10).cases[0]
    loose = simulate(design, case="case1", quiet=True, law=law, horizon=0.05, method="CVODE",
                     rtol=1e-6, atol=1e-8).cases[0]
    assert case.stats.method == "CVODE"
    assert case.stats.steps == tight.stats.steps != loose.stats.steps


def test_the_default_runs_radau_where_the_compiled_loop_cannot(paper, recwarn) -> None:
    design, law = paper
    case = simulate(design, case="case1", quiet=True, law=law, horizon=0.05, backend="casadi").cases[0]
    assert case.stats.method == "Radau"
    assert not [w for w in recwarn if "compiled loop" in str(w.message)]     # auto: nothing was asked


def test_the_default_without_sundials_warns_once_and_runs_radau(tmp_path, capsys, monkeypatch) -> None:
    """A fresh machine without libsundials-dev still simulates: one warning naming the package."""
    from synth.cli import main
    from synth.simulate import cvode_c
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "cache"))      # a cold cache: the loop is built
    monkeypatch.setattr(cvode_c, "LIBS", (*cvode_c.LIBS, "-lsundials_not_installed"))
    code = main(["simulate", "--plant", "specs/paper.yaml", "--case", "all", "--horizon", "0.05", "--quiet",
                 "--no-figures", "--out", str(tmp_path / "r")])
    captured = capsys.readouterr()
    assert code == 0
    assert captured.out.count("; Radau: ") == 2
    warnings = [ln for ln in captured.err.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and "apt-get install libsundials-dev" in warnings[0], captured.err


def test_the_default_lets_radau_decide_a_collapsed_step(paper, monkeypatch) -> None:
    """A step size collapse depends on the integrator: under the default, Radau runs the case again."""
    from synth.simulate import continuous
    from synth.simulate.records import Failure
    design, law = paper
    real = continuous.integrate_cvode

    def collapsing(*args, **kw):
        run = real(*args, **kw)
        return dataclasses.replace(run, failure=Failure("step size collapse", "agent1", 0.01, "zbar",
                                                        "the solver's step size collapsed (planted)"))

    monkeypatch.setattr(continuous, "integrate_cvode", collapsing)
    auto = simulate(design, case="case1", quiet=True, law=law, horizon=0.05).cases[0]
    assert auto.stats.method == "Radau" and auto.failure is None
    asked = simulate(design, case="case1", quiet=True, law=law, horizon=0.05, method="CVODE").cases[0]
    assert asked.stats.method == "CVODE" and asked.failure is not None and "planted" in asked.failure.message


def test_the_default_lets_radau_decide_the_step_limit(paper) -> None:
    """CVODE takes 3 to 7 times Radau's steps (case 1 over 1 s: 3015 against 813), so a step limit
    set for Radau stopped CVODE where Radau finishes: a campaign sample was 'undecided' under the
    default and held under Radau. The default lets Radau decide, and drops CVODE's projection."""
    design, law = paper
    cvode = simulate(design, case="case1", quiet=True, law=law, horizon=1.0, max_steps=1000,
                     method="CVODE").cases[0]
    assert cvode.failure is not None and cvode.failure.kind == "step limit" and cvode.stats.steps == 1000
    auto = simulate(design, case="case1", quiet=True, law=law, horizon=1.0, max_steps=1000).cases[0]
    assert auto.stats.method == "Radau" and auto.failure is None and auto.stats.steps < 1000
    # At 400 steps neither finishes: CVODE projects the limit (2.8e3 steps a second, past 4x the
    # limit) where Radau does not (about 800): the default says Radau's verdict, and no projection.
    asked: list[str] = []
    cvode = simulate(design, case="case1", quiet=True, law=law, horizon=1.0, max_steps=400, method="CVODE",
                     on_warning=asked.append).cases[0]
    assert cvode.failure is not None and len(asked) == 1 and "beyond the step limit of 400" in asked[0]
    said: list[str] = []
    auto = simulate(design, case="case1", quiet=True, law=law, horizon=1.0, max_steps=400,
                    on_warning=said.append).cases[0]
    assert auto.stats.method == "Radau" and auto.failure is not None and auto.failure.kind == "step limit"
    assert auto.stats.steps == 400 and said == []


def test_a_large_casadi_file_is_compiled_unoptimised() -> None:
    """gcc -O2 on order 6's 1.3 MB of straight-line C took 31 s for a 0.4 s run; -O0 2.2 s."""
    from synth.simulate.cvode_c import OPTIMIZE_BELOW, casadi_optimization
    assert casadi_optimization("x" * (OPTIMIZE_BELOW - 1)) == "-O2"
    assert casadi_optimization("x" * OPTIMIZE_BELOW) == "-O0"


def test_a_loop_that_does_not_build_leaves_the_default_to_radau(paper, monkeypatch) -> None:
    """Any build failure (a SUNDIALS of another API, a broken compiler): the default warns once and
    runs Radau; asked for by name, the failure is the answer."""
    from synth.errors import GenerationError
    from synth.simulate import continuous
    design, law = paper

    def broken(*args, **kw):
        raise GenerationError("the compiled loop does not build (gcc ...):\nerror: planted")

    monkeypatch.setattr(continuous, "compiled_loop", broken)
    with pytest.warns(UserWarning, match=r"the compiled loop does not build here \(the compiled loop does not build "
                                         r"\(gcc \.\.\.\):\), so Radau integrates"):
        result = simulate(design, case="all", quiet=True, law=law, horizon=0.02)
    assert [c.stats.method for c in result.cases] == ["Radau", "Radau"]
    with pytest.raises(GenerationError, match="planted"):
        simulate(design, case="case1", quiet=True, law=law, horizon=0.02, method="CVODE")


def test_a_sundials_without_libsundials_generic_links_its_core(paper, tmp_path, monkeypatch) -> None:
    """SUNDIALS 7 renamed libsundials_generic to libsundials_core: a link that misses the first
    is made again with the second (here a missing name stands for the old one, the real one for
    the new)."""
    from synth.simulate import cvode_c
    design, law = paper
    monkeypatch.setenv("SYNTH_CACHE", str(tmp_path / "cache"))
    real = cvode_c.LIBS
    monkeypatch.setattr(cvode_c, "LIBS", tuple(x + "_gone" if x == "-lsundials_generic" else x for x in real))
    monkeypatch.setattr(cvode_c, "CORE_LIBS", real)
    case = simulate(design, case="case1", quiet=True, law=law, horizon=0.02, method="CVODE").cases[0]
    assert case.stats.method == "CVODE" and case.failure is None
