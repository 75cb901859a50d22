"""The closed-loop integrator and the paper's study (Section IV), through the generated C."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
import pytest

import synth
from synth.errors import OutputError, SpecError
from synth.simulate import simulate

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
RATIOS = ("zbar_over_rho", "delta_over_beta1", "eps_over_beta2", "e_over_beta")


@pytest.fixture(scope="module")
def design():
    return synth.load_spec(PAPER).at_order()


@pytest.fixture(scope="module")
def law(design):
    return synth.derive(design)


@pytest.fixture(scope="module")
def study(design, law, tmp_path_factory):
    """Both cases over 20 s through the generated C, with every output written."""
    out = tmp_path_factory.mktemp("study") / "paper"
    t0 = time.perf_counter()
    r = simulate(design, out=out, quiet=True, law=law)
    return r, out, time.perf_counter() - t0


@pytest.fixture(scope="module")
def reference(design, law):
    return simulate(design, backend="casadi", quiet=True, law=law)


@pytest.mark.slow
def test_both_cases_keep_every_bound(study):
    r, out, _ = study
    assert r.ok and r.exit_status == 0 and r.messages() == []
    assert [c.case for c in r.cases] == ["case1", "case2"]
    for c in r.cases:
        assert c.backend == "c" and c.failure is None
        assert c.trajectory.t[-1] == pytest.approx(20.0)
        for a in c.summary:
            for k in RATIOS:
                assert 0 < getattr(a, k) < 1, (c.case, a.agent, k)
            assert a.final_e < 0.1022                    # beta_i(inf)
            assert 0 < a.peak_chi < 10 and 0 < a.peak_u < 1e12


@pytest.mark.slow
def test_summary_json_matches_result(study):
    r, out, _ = study
    s = json.loads((out / "summary.json").read_text())
    assert s["ok"] is True
    assert s["bounds"]["beta1"]["A"] == pytest.approx(12.361, abs=1e-3)
    for c in r.cases:
        sc = s["cases"][c.case]
        assert set(sc["solver"]) >= {"nfev", "njev", "nlu", "steps", "wall_time"}
        assert sc["solver"]["njev"] > 0                  # an implicit method with the Jacobian
        for a in c.summary:
            got = sc["agents"][a.agent]
            assert got["e_over_beta"] == pytest.approx(a.e_over_beta)
            assert set(got) == set(RATIOS) | {"peak_u", "peak_chi", "final_e", "u_total_variation", "u_sign_changes",
                                              "peak_u_command", "u_saturated_fraction", "u_saturated_time"}
            # without an actuator limit the command is the applied u, never at a limit
            assert got["peak_u_command"] == got["peak_u"] and got["u_saturated_fraction"] == 0.0


@pytest.mark.slow
def test_outputs_written(study, design):
    r, out, _ = study
    names = {p.name for p in out.iterdir()}
    for case in ("case1", "case2"):
        assert {f"{case}.npz", f"{case}.csv", f"{case}_filter.png", f"{case}_controller.png"} <= names
        with np.load(out / f"{case}.npz") as z:
            for k in ("yhat", "zbar", "delta", "nu", "eps", "e", "chi", "thhat", "u",
                      "rho", "beta1", "beta2", "beta", "t"):
                assert k in z.files
            assert z["yhat"].shape == (len(z["t"]), 4)
            # The stored signals against the stored states and the closed forms (leader sin t).
            t = z["t"]
            np.testing.assert_allclose(z["y0"], np.sin(t), atol=1e-12)
            np.testing.assert_allclose(z["delta"], z["yhat_d"][:, :, 0] - np.sin(t)[:, None], atol=1e-12)
            np.testing.assert_allclose(z["e"], z["x"][:, :, 0] - np.sin(t)[:, None], atol=1e-12)
            np.testing.assert_allclose(z["eps"], z["x"][:, :, 0] - z["yhat_d"][:, :, 0], atol=1e-12)
            # Eq. 42 + beta_2: sqrt(N) (omegabar e^-t + rho_inf/lambda) / sigma_min + 2.37 e^-t + 0.03.
            b = r.bounds
            beta1 = 2 * (b.omega_bar[-1] * np.exp(-t) + 0.03 / 2) / b.sigma_min
            np.testing.assert_allclose(z["beta1"], beta1, rtol=1e-12)
            np.testing.assert_allclose(z["beta"], beta1 + 2.37 * np.exp(-t) + 0.03, rtol=1e-12)
        header = (out / f"{case}.csv").read_text().splitlines()[0].split(",")
        assert header[:6] == ["t", "y0", "rho", "beta1", "beta2", "beta"]
        assert "u_agent4" in header and "thhat1_agent1" in header
    # no temp dirs left (the lock file beside the target stays: it carries the journal)
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".") and not p.name.endswith(".synth-lock")]


@pytest.mark.slow
def test_c_and_casadi_trajectories_agree(design, law, reference):
    # The same integrator on both (the CasADi law runs Radau): the laws are compared, not integrators.
    r = simulate(design, quiet=True, law=law, method="Radau")
    for c, ref in zip(r.cases, reference.cases):
        a, b = c.trajectory, ref.trajectory
        assert a.on_grid.sum() == b.on_grid.sum() == 2001
        for key in ("x", "yhat", "chi", "thhat", "nu", "u", "zbar", "eps"):
            A, B = a[key][a.on_grid], b[key][b.on_grid]
            scale = np.nanmax(np.abs(B))
            assert np.nanmax(np.abs(A - B)) <= 1e-6 * scale, (c.case, key)


@pytest.mark.slow
def test_case1_takes_few_steps(design, law):
    r = simulate(design, case="case1", quiet=True, law=law, method="Radau")
    assert r.ok
    # The proof's filter (M O) makes case 1 stiffer than the printed one did: at the default
    # tolerances Radau takes 1455 steps (printed form: 725), as many as case 2 takes (1439).
    # The step count is the measure that does not depend on the machine's load; the wall time
    # is measured by benchmarks/simulate.py (a test never asserts one).
    assert r.cases[0].stats.steps < 2000


def _broken(g1: str, horizon: float, backend: str = "c"):
    text = PAPER.read_text().replace("agent1: -0.5 - 0.1*sin(x1*x2)", f"agent1: {g1}")
    d = synth.loads_spec(text, "broken.yaml").at_order()
    return simulate(d, case="case1", quiet=True, horizon=horizon, backend=backend)


@pytest.mark.parametrize("backend", ["c", "casadi"])
def test_lost_actuator_is_reported(backend):
    # Agent 1 loses its actuator (g = 0): the Nussbaum search runs away, chi grows until
    # exp(chi^2) leaves double range, and the run must stop there with a clear message.
    r = _broken("0", 3.0, backend)
    c = r.cases[0]
    assert not r.ok and r.exit_status != 0
    f = c.failure
    assert f is not None and f.agent == "agent1" and f.kind == "law overflow" and f.signal == "u"
    assert 0.1 < f.time < 3.0 and "agent1" in f.message and "chi" in f.message
    # The trajectory up to the failure is kept.
    assert c.trajectory.t[-1] == pytest.approx(f.time, abs=1e-6)
    assert len(c.trajectory.t) > 10
    assert any("agent1" in m for m in r.messages())


@pytest.mark.slow
def test_sampled_data_c_step_matches_python_rk4(design, law):
    """The generated step(dt) against the same RK4 on the CasADi law, short horizon."""
    kw = dict(case="case2", quiet=True, law=law, horizon=0.4, sample_period=1e-3)
    a = simulate(design, **kw).cases[0]
    b = simulate(design, backend="casadi", **kw).cases[0]
    assert a.failure is None and b.failure is None
    np.testing.assert_allclose(a.trajectory["x"], b.trajectory["x"], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(a.trajectory["chi"], b.trajectory["chi"], rtol=1e-9, atol=1e-9)


def test_sampled_data_too_slow_leaves_the_funnel(design, law):
    # At Ts = 1 ms the held u is too coarse for case 1. With the proof's filter agent 1's
    # Nussbaum peak (|u| 3.5e10 near t = 0.8 s in continuous time) is where it breaks: its
    # sampled law overflows at t = 0.683 s (with the printed filter agent 4 left its tracking
    # funnel later instead). The run stops with a message naming the agent and the period.
    r = simulate(design, case="case1", quiet=True, law=law, horizon=6.0, sample_period=1e-3)
    c = r.cases[0]
    assert not r.ok and r.exit_status != 0
    f = c.failure
    assert f is not None and f.agent == "agent1" and "non-finite output" in f.signal
    assert 0.1 < f.time < 6.0
    assert "agent1" in f.message and "sample period 0.001" in f.message
    assert c.trajectory.t[-1] <= f.time + 1e-12


def test_refuses_bad_requests(design, law, tmp_path):
    with pytest.raises(SpecError, match="case3"):
        simulate(design, case="case3", law=law, quiet=True)
    nosim = synth.loads_spec(PAPER.read_text().split("simulation:")[0], "nosim.yaml").at_order()
    with pytest.raises(SpecError, match="simulation"):
        simulate(nosim, quiet=True)
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    with pytest.raises(OutputError):
        simulate(design, case="case1", law=law, quiet=True, horizon=0.2, out=foreign)
    assert (foreign / "notes.txt").read_text() == "keep me"


@pytest.mark.slow
def test_rewrite_keeps_the_cases_it_does_not_redo(design, law, tmp_path):
    out = tmp_path / "res"
    simulate(design, case="case1", law=law, quiet=True, horizon=0.2, out=out, figures=False)
    simulate(design, case="case2", law=law, quiet=True, horizon=0.2, out=out, figures=False)
    names = {p.name for p in out.iterdir()}
    assert {"case1.npz", "case2.npz"} <= names      # tests/test_results_folder.py has the details
    assert [p.name for p in tmp_path.iterdir() if p.name != ".res.synth-lock"] == ["res"]


@pytest.mark.parametrize("argv, field", [
    (["--rtol", "0"], "--rtol"),
    (["--rtol=-1e-6"], "--rtol"),
    (["--atol", "0"], "--atol"),
    (["--atol", "nan"], "--atol"),
    (["--sample-period", "0"], "--sample-period"),
    (["--sample-period=-1e-3"], "--sample-period"),
    (["--sample-period", "inf"], "--sample-period"),
    (["--sample-period", "nan"], "--sample-period"),
])
def test_cli_refuses_bad_simulation_arguments_before_any_work(argv, field, monkeypatch, capsys):
    import synth.simulate as sim
    import synth.simulate.run as run
    from synth import cli

    def no_work(*a, **k):
        raise AssertionError("derived or integrated before checking the arguments")

    monkeypatch.setattr(sim, "derive", no_work)
    monkeypatch.setattr(run, "build_closed_loop", no_work)
    rc = cli.main(["simulate", "--plant", str(PAPER), "--quiet", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.strip().splitlines()) == 1 and err.startswith("synth: error:")
    assert f"'{field}'" in err


def test_cli_refuses_a_foreign_out_folder_before_integrating(tmp_path, monkeypatch, capsys):
    import synth.simulate as sim
    from synth import cli

    def no_work(*a, **k):
        raise AssertionError("integrated before checking --out")

    monkeypatch.setattr(sim, "derive", no_work)
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    rc = cli.main(["simulate", "--plant", str(PAPER), "--quiet", "--out", str(foreign)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1 and "--out" in err
    assert (foreign / "notes.txt").read_text() == "keep me"


@pytest.mark.parametrize("kw, field", [({"method": "Euler"}, "method"),
                                       ({"backend": "fortran"}, "--backend")])
def test_unknown_method_or_backend_is_a_spec_error_before_any_work(design, kw, field, monkeypatch):
    import synth.simulate as sim

    monkeypatch.setattr(sim, "derive", lambda *a, **k: pytest.fail("derived before checking"))
    with pytest.raises(SpecError) as exc:
        simulate(design, quiet=True, **kw)
    assert exc.value.field == field and "\n" not in str(exc.value)


def test_summary_json_of_a_failed_run_is_strict_json(tmp_path):
    """A run whose law overflowed: u where the law's status is not OK is what the C applies
    there (0), so every peak |u| is finite (it was inf, and null in summary.json: issue 23), and
    summary.json stays strict JSON."""
    text = PAPER.read_text().replace("agent1: -0.5 - 0.1*sin(x1*x2)", "agent1: 0")
    d = synth.loads_spec(text, "broken.yaml").at_order()
    r = simulate(d, case="case1", quiet=True, horizon=3.0, backend="casadi", out=tmp_path / "res",
                 figures=False)
    assert not r.ok
    assert r.cases[0].failure is not None and "overflowed" in r.cases[0].failure.message
    peaks = [a.peak_u for a in r.cases[0].summary]
    assert all(np.isfinite(peaks)) and np.isfinite(r.cases[0].trajectory["u"]).all()

    def refuse(token):
        raise AssertionError(f"summary.json holds {token}")

    s = json.loads((tmp_path / "res" / "summary.json").read_text(), parse_constant=refuse)
    case = s["cases"]["case1"]
    assert case["ok"] is False and case["failure"]["agent"] == "agent1"
    assert [a["peak_u"] for a in case["agents"].values()] == pytest.approx(peaks, rel=1e-15)


def test_sampled_non_finite_state_names_the_agent(design, law):
    """A backend whose agent 2 commands an absurd u: the plant of agent 2 leaves double range."""
    from synth.simulate.adapters.casadi_law import CasadiBackend

    class Runaway(CasadiBackend):
        name = "runaway"

        def control(self, i, *args):
            out = super().control(i, *args)
            return out if i != 1 else type(out)(**{**out.__dict__, "u": 1e300})

    r = simulate(design, case="case1", quiet=True, law=law, horizon=0.01, sample_period=1e-3,
                 backend=Runaway(law))
    f = r.cases[0].failure
    assert f is not None and f.kind == "non-finite state"
    assert f.agent == "agent2" and "agent2" in f.message and f.signal.startswith("state[")


def test_failed_swap_keeps_the_previous_results(design, law, tmp_path, monkeypatch):
    import synth.atomic as atomic

    out = tmp_path / "res"
    simulate(design, case="case1", law=law, quiet=True, horizon=0.2, out=out, figures=False)
    real = atomic.os.rename
    calls = []

    def rename(src, dst):
        calls.append((src, dst))
        if len(calls) == 2:                       # the new folder into place
            raise OSError(28, "No space left on device")
        return real(src, dst)

    monkeypatch.setattr(atomic, "exchange", lambda a, b: False)   # the two-rename fallback
    monkeypatch.setattr(atomic.os, "rename", rename)
    with pytest.raises(OutputError, match="No space left"):
        simulate(design, case="case2", law=law, quiet=True, horizon=0.2, out=out, figures=False)
    monkeypatch.setattr(atomic.os, "rename", real)
    assert len(calls) == 3                        # aside, into place (failed), restored
    assert {p.name for p in out.iterdir()} >= {"case1.npz", "summary.json"}
    assert [p.name for p in tmp_path.iterdir() if p.name != ".res.synth-lock"] == ["res"]
