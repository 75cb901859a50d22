"""The continuous loop's fast path (the C's network call with its arguments made once, buffered
CasADi, LAPACK solves) gives the reference path's numbers; figures stay off the critical path;
a horizon the step limit cannot reach is said after the first steps."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

import synth
from synth.cli import main
from synth.simulate import simulate
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.figures import thin
from synth.simulate.integrator import StepLimitWarning, step_limit_warning
from synth.simulate.results import summary_dict
from synth.simulate.rhs import BackendRhs, NetworkRhs, make_rhs

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"


@pytest.fixture(scope="module")
def design():
    return synth.load_spec(PAPER).at_order()


@pytest.fixture(scope="module")
def law(design):
    return synth.derive(design)


@pytest.fixture(scope="module")
def backend(law):
    return CBackend(law)


class ReferenceC:
    """The generated C through the wrapper's own ``network_eval_status`` (its arguments
    converted on every call): the path the simulator took before the fast one."""
    name = "c"

    def __init__(self, c: CBackend) -> None:
        self.c = c

    def filter(self, *a):
        return self.c.filter(*a)

    def control(self, *a):
        return self.c.control(*a)

    def network(self, *a):
        return self.c.network(*a)


def _numbers(result) -> dict:
    d = summary_dict(result)
    for c in d["cases"].values():
        c["solver"].pop("wall_time")
    return d


def _round4(v):
    if isinstance(v, dict):
        return {k: _round4(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_round4(x) for x in v]
    if isinstance(v, float):
        return float(f"{v:.4g}")
    return v


def test_the_fast_path_is_taken_for_the_c_backend(law, backend) -> None:
    cl = build_closed_loop(law, "case1")
    assert isinstance(make_rhs(cl, law, backend), NetworkRhs)
    assert isinstance(make_rhs(cl, law, ReferenceC(backend)), BackendRhs)


def test_the_fast_rhs_equals_the_wrapper_path_bit_for_bit(law, backend) -> None:
    rng = np.random.default_rng(3)
    for case in ("case1", "case2"):
        cl = build_closed_loop(law, case)
        fast, ref = NetworkRhs(cl, law, backend.network_call()), BackendRhs(cl, law, ReferenceC(backend))
        ptrs = fast.net.x.ctypes.data, fast.net.state.ctypes.data
        for _ in range(20):
            s = cl.x0 + 0.05 * rng.standard_normal(cl.layout.size)
            t = float(rng.uniform(0, 5))
            a, b = fast(t, s), ref(t, s)
            assert np.array_equal(a, b, equal_nan=True)
            assert a is not fast(t, s)            # a fresh array: scipy keeps what it is handed
        # the arrays the C reads were made once
        assert (fast.net.x.ctypes.data, fast.net.state.ctypes.data) == ptrs


def test_the_new_path_gives_the_reference_summary_to_4_digits(design, law, backend) -> None:
    new = simulate(design, case="all", quiet=True, law=law, horizon=1.0, backend=backend, method="Radau")
    ref = simulate(design, case="all", quiet=True, law=law, horizon=1.0, backend=ReferenceC(backend), method="Radau")
    assert _round4(_numbers(new)) == _round4(_numbers(ref))
    # and in fact the same steps: the same floating-point operations in the same order
    assert [c.stats.steps for c in new.cases] == [c.stats.steps for c in ref.cases]


def test_no_figures_writes_the_results_without_pngs(tmp_path, capsys) -> None:
    out = tmp_path / "r"
    rc = main(["simulate", "--plant", str(PAPER), "--case", "case2", "--quiet", "--no-figures",
               "--horizon", "0.2", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    names = sorted(p.name for p in out.iterdir())
    assert names == ["case2.csv", "case2.npz", "summary.json"]
    assert json.loads((out / "summary.json").read_text())["cases"]["case2"]["ok"] is True


def test_thinning_keeps_every_peak_and_the_ends() -> None:
    t = np.linspace(0, 1, 100_001)
    y = np.sin(40 * t)
    y[12_345] = 7.0                               # a one-sample spike (a Nussbaum burst)
    y[54_321] = -9.0
    y[77_777] = np.nan
    tt, yy = thin(t, y, most=500)
    assert len(tt) <= 502 and tt[0] == 0 and tt[-1] == 1
    assert np.all(np.diff(tt) > 0)
    assert np.nanmax(yy) == 7.0 and np.nanmin(yy) == -9.0
    short = np.arange(10.0)
    assert thin(short, short)[0] is short          # short lines are drawn as they are


def test_a_run_the_step_limit_cannot_finish_is_said_after_the_first_steps(design, law) -> None:
    with pytest.warns(StepLimitWarning, match=r"horizon of 1e\+12 s .* step limit of 300"):
        r = simulate(design, case="case1", quiet=True, law=law, backend="casadi", horizon=1e12,
                     max_steps=300)
    assert r.cases[0].failure is not None and r.cases[0].failure.kind == "step limit"
    said: list[str] = []
    simulate(design, case="case1", quiet=True, law=law, backend="casadi", horizon=1e12, max_steps=300,
             on_warning=said.append)
    assert len(said) == 1 and said[0].startswith("case1: the horizon of 1e+12 s")


def test_the_paper_horizon_gives_no_step_limit_warning(design, law) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error", StepLimitWarning)
        simulate(design, case="case1", quiet=True, law=law, backend="casadi", horizon=1.0)
    # the paper's case 1: its first 200 steps span about 0.55 s (1446 steps over 20 s)
    assert step_limit_warning(200, 0.55, 20.0, 50_000) is None
    assert step_limit_warning(200, 0.55, 200.0, 50_000) is None
    assert "step limit of 50000" in step_limit_warning(200, 0.55, 1e12, 50_000)


def test_cvodes_is_an_option_on_the_casadi_law_only(design, law) -> None:
    from synth.errors import SpecError
    with pytest.raises(SpecError, match="CVODES integrates the CasADi closed loop"):
        simulate(design, case="case2", quiet=True, law=law, method="CVODES", horizon=0.5)
    radau = simulate(design, case="case2", quiet=True, law=law, backend="casadi", horizon=1.0)
    for method in ("CVODES", "IDAS"):
        r = simulate(design, case="case2", quiet=True, law=law, backend="casadi", horizon=1.0, method=method)
        c = r.cases[0]
        assert c.ok and c.stats.method == method and c.stats.steps > 0
        for a, b in zip(c.summary, radau.cases[0].summary):
            for k in ("zbar_over_rho", "delta_over_beta1", "eps_over_beta2", "e_over_beta", "peak_chi"):
                assert getattr(a, k) == pytest.approx(getattr(b, k), rel=2e-3, abs=1e-4), (method, a.agent, k)


def test_a_cvodes_failure_keeps_the_trajectory_up_to_it_and_names_an_agent() -> None:
    # Agent 1 without an actuator (g = 0): its Nussbaum search runs away (Radau: "law overflow").
    text = PAPER.read_text().replace("agent1: -0.5 - 0.1*sin(x1*x2)", "agent1: 0")
    d = synth.loads_spec(text, "broken.yaml").at_order()
    # max_steps counts per output interval: the run needs 1 or 2 steps in each before the
    # collapse at t = 0.439 s, and the same failure is found at the same output point with 2000
    # as with the default 50 000, whose exhausted calls (one per halving) took 22 s of CPU.
    r = simulate(d, case="case1", quiet=True, horizon=3.0, backend="casadi", method="CVODES", max_steps=2000)
    c = r.cases[0]
    assert not r.ok and c.failure is not None
    assert c.failure.agent in r.agents and c.failure.agent in c.failure.message
    assert 0.1 < c.failure.time <= 3.0 and len(c.trajectory.t) > 10
    assert c.trajectory.t[-1] <= c.failure.time
