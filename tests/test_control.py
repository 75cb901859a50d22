"""synth.control: the generated C as python-control systems, checked against `synth simulate`."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

control = pytest.importorskip("control")

from synth.control import ControlMissingError, closed_loop, controller, initial_state  # noqa: E402
from synth.errors import SpecError  # noqa: E402
from synth.law.backstepping import derive  # noqa: E402
from synth.simulate import simulate  # noqa: E402
from synth.spec.model import as_design  # noqa: E402

PAPER = Path(__file__).resolve().parents[1] / "specs" / "paper.yaml"
HORIZON = 2.0       # input_output_response calls the C once per agent and evaluation: ~10 s for 2 s


@pytest.fixture(scope="module")
def paper():
    design = as_design(PAPER)
    return design, derive(design)


def test_controller_signals(paper) -> None:
    design, law = paper
    sys = controller(design, "agent1", law=law)
    assert isinstance(sys, control.NonlinearIOSystem)
    assert sys.input_labels == ["x1", "x2", "agent3_yhat0", "agent3_yhat1"]
    assert sys.state_labels == ["yhat0", "yhat1", "theta_hat1", "chi"]
    assert sys.output_labels[:3] == ["u", "yhat0", "yhat1"] and "zeta_track" in sys.output_labels
    # the pinned agent hears nobody: its inputs are its own state only
    assert controller(design, 3, law=law).input_labels == ["x1", "x2"]


def test_controller_is_the_generated_c(paper) -> None:
    design, law = paper
    from synth.emit.cache import cached_wrapper
    w = cached_wrapper(law)
    sys = controller(design, 1, law=law)
    s = np.array([0.3, 0.2, 0.1, 0.05])
    v = np.array([0.5, 0.1, 0.2, 0.4])
    filt = w.AGENTS[0].filter(0.5, s[:2], v[2:])
    ctrl = w.AGENTS[0].control(0.5, v[:2], s[:2], s[2:3], s[3], filt)
    assert sys.output(0.5, s, v)[0] == ctrl.u
    assert np.array_equal(sys.dynamics(0.5, s, v), [s[1], filt.nu, ctrl.theta_hat_dot[0], ctrl.chi_dot])


def test_bad_agent_and_case(paper) -> None:
    design, law = paper
    with pytest.raises(SpecError, match="not an agent name"):
        controller(design, "agent9", law=law)
    with pytest.raises(SpecError, match="1-based"):
        controller(design, 0, law=law)
    with pytest.raises(SpecError, match="known cases: case1, case2"):
        closed_loop(design, "case3", law=law)


@pytest.mark.slow
def test_input_output_response_agrees_with_synth_simulate(paper) -> None:
    """The paper's case 2 over 2 s, LSODA rtol 1e-8 against synth's Radau rtol 1e-9: |dx| < 1e-6 and
    |du| < 1e-5 of the peak. Case 1 peaks at |u| ~ 3.5e10 near t = 0.8 s with the proof's filter, too
    stiff for LSODA without a Jacobian; with the printed filter case 1 measured |dx| 1.1e-7, |du| 1.0e-4
    (7e-7 of the peak |u| 143)."""
    design, law = paper
    sys = closed_loop(design, "case2", law=law)
    T = np.linspace(0.0, HORIZON, 201)
    r = control.input_output_response(sys, T, 0, initial_state(design), solve_ivp_method="LSODA",
                                      solve_ivp_kwargs={"rtol": 1e-8, "atol": 1e-10})
    ref = simulate(design, case="case2", horizon=HORIZON, quiet=True, rtol=1e-9, atol=1e-11, law=law)
    tr = ref.cases[0].trajectory
    labels = r.output_labels
    for i, a in enumerate(design.agents):
        for k in range(design.n):
            mine = r.outputs[labels.index(f"{a.name}_x{k + 1}")]
            assert np.max(np.abs(mine - np.interp(T, tr.t, tr["x"][:, i, k]))) < 1e-6, (a.name, k)
        u_ref = np.interp(T, tr.t, tr["u"][:, i])
        u = r.outputs[labels.index(f"{a.name}_u")]
        assert np.max(np.abs(u - u_ref)) < 1e-5 * max(1.0, np.max(np.abs(u_ref))), a.name


def test_linearize_about_the_trajectory(paper) -> None:
    design, law = paper
    sys = closed_loop(design, "case1", law=law)
    x0 = initial_state(design)
    lin = control.linearize(sys, x0, [], t=0.0)
    poles = lin.poles()
    assert poles.shape == (sys.nstates,) and np.all(np.isfinite(poles))
    # the filter chains (gain filter_c = 4) and the plants give poles well away from zero
    assert np.max(np.abs(poles)) > 1.0


def test_missing_control_names_the_extra(monkeypatch) -> None:
    # None in sys.modules makes `import control` raise ImportError, as when it is not installed.
    monkeypatch.setitem(sys.modules, "control", None)
    with pytest.raises(ControlMissingError, match=r"pip install -e '\.\[control\]'"):
        controller(PAPER, 1)
    assert issubclass(ControlMissingError, ImportError)
