"""python-control interop: the generated controllers as ``control.NonlinearIOSystem`` blocks.

:func:`controller` wraps one agent's generated C (through the generated ctypes wrapper, built in
synth's cache) as a nonlinear I/O system; :func:`closed_loop` interconnects every agent's
controller with its plant (from the spec's simulation case) into one ``control.InterconnectedSystem``
with named signals, ready for ``control.input_output_response`` or ``control.linearize``.

Signal names, for agent ``A`` (its controller is the system ``A_ctrl``, its plant ``A_plant``):

* controller inputs ``x1 .. xn`` (the agent's measured state) and ``B_yhat0 .. B_yhat{n-1}`` for
  every in-neighbour ``B`` (the neighbour's filter states). The leader y0(t) is not an input: the
  spec fixes it and the generated C evaluates it, pinned agents included;
* controller states ``yhat0 .. yhat{n-1}`` (the filter chain), ``theta_hat1 .. theta_hat{d}``, ``chi``;
* controller outputs ``u``, then ``yhat0 .. yhat{n-1}`` (what the neighbours hear), and the
  diagnostics ``nu``, ``zbar``, ``zeta_filter``, ``zeta_track``, ``e1 .. en``;
* plant states and outputs ``x1 .. xn``, input ``u``.

``control`` is an optional dependency: ``pip install -e '.[control]'`` from a clone.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from synth import families
from synth.compose import check, design_features, require
from synth.emit.cache import cached_wrapper
from synth.errors import SimulationError, SpecError, SynthError
from synth.law.backstepping import DerivedLaw, derive
from synth.spec import expr as ex
from synth.spec.model import Case, Design, PlantSpec, as_design


class ControlMissingError(SynthError, ImportError):
    """python-control is not installed."""


def _control() -> Any:
    try:
        import control
    except ImportError:
        raise ControlMissingError("synth.control needs python-control: "
                                  "pip install -e '.[control]' (from a clone)") from None
    return control


def _agent_index(design: Design, agent: int | str) -> int:
    names = [a.name for a in design.agents]
    if isinstance(agent, str):
        if agent not in names:
            raise SpecError(f"{agent!r} is not an agent name; known agents: {', '.join(names)}", field="agent")
        return names.index(agent)
    if isinstance(agent, bool) or not isinstance(agent, int) or not 1 <= agent <= len(names):
        raise SpecError(f"agent must be a name or a 1-based index 1..{len(names)}, not {agent!r}", field="agent")
    return agent - 1


def _case(design: Design, case: str) -> Case:
    if design.simulation is None:
        raise SpecError("the spec has no 'simulation:' section; add true theta, g and initial states",
                        field="simulation")
    for c in design.simulation.cases:
        if c.name == case:
            return c
    known = ", ".join(c.name for c in design.simulation.cases)
    raise SpecError(f"{case!r} is not a case of simulation.cases; known cases: {known}", field="case")


def _controller(law: DerivedLaw, wrapper: Any, i: int) -> Any:
    control = _control()
    design = law.design
    a = design.agents[i]
    agent = wrapper.AGENTS[i]
    n, d = law.n, a.d
    nbrs = [design.agents[j].name for j, _ in a.neighbors]
    inputs = [f"x{k}" for k in range(1, n + 1)] + [f"{b}_yhat{m}" for b in nbrs for m in range(n)]
    nw = law.agents[i].nw                  # the law's own states (command filters), where it has them
    states = ([f"yhat{m}" for m in range(n)] + [f"theta_hat{k}" for k in range(1, d + 1)] + ["chi"]
              + list(families.of(design.law, design.law_saturation).w_names(n)[:nw]))
    outputs = (["u"] + [f"yhat{m}" for m in range(n)] + ["nu", "zbar", "zeta_filter", "zeta_track"]
               + [f"e{k}" for k in range(1, n + 1)])

    def evaluate(t: float, s: np.ndarray, v: np.ndarray, strict: bool = True) -> tuple[Any, Any]:
        yhat, theta_hat, chi = s[:n], s[n:n + d], float(s[n + d])
        x, y_nbr = v[:n], v[n:]
        extra = {"w": s[n + d + 1:]} if nw else {}
        status, filt = agent.filter_status(t, yhat, y_nbr)
        if status == wrapper.OK or not strict:
            status, ctrl = agent.control_status(t, x, yhat, theta_hat, chi, filt, **extra)
        if status != wrapper.OK and strict:
            # The C refuses a point outside a funnel (or with a non-finite value) rather than
            # return a control there; the solver must not integrate through it.
            raise SimulationError(f"{a.name} at t = {t:g}: the generated C returned status {status} "
                                  f"({wrapper.STATUS_NAMES.get(status, 'unknown')})")
        return filt, ctrl

    def updfcn(t: float, s: np.ndarray, v: np.ndarray, params: Any = None) -> np.ndarray:
        filt, ctrl = evaluate(t, s, v)
        return np.concatenate([s[1:n], [filt.nu], ctrl.theta_hat_dot[:d], [ctrl.chi_dot]]
                              + ([ctrl.w_dot] if nw else []))

    def outfcn(t: float, s: np.ndarray, v: np.ndarray, params: Any = None) -> np.ndarray:
        # Not strict: interconnect() solves the controller-plant loop by fixed-point iteration,
        # whose first guess of x is 0 (outside the funnel); the state update is strict.
        filt, ctrl = evaluate(t, s, v, strict=False)
        return np.concatenate([[ctrl.u], s[:n], [filt.nu, ctrl.zbar, ctrl.zeta_filter, ctrl.zeta_track],
                               ctrl.e[:n]])

    return control.NonlinearIOSystem(updfcn, outfcn, inputs=inputs, outputs=outputs, states=states,
                                     name=f"{a.name}_ctrl")


def _plant(design: Design, i: int, case: Case) -> Any:
    control = _control()
    a, sim = design.agents[i], design.simulation
    assert sim is not None
    n = design.n
    x, u, t = ca.SX.sym("x", n), ca.SX.sym("u"), ca.SX.sym("t")
    env = {f"x{k + 1}": x[k] for k in range(n)}
    theta = ca.DM(list(sim.agents[i].theta))
    rows = []
    for k in range(n):
        drift = ca.dot(theta, ca.vertcat(*[ex.to_casadi(p, env) for p in a.phi[k]]))
        rows.append(x[k + 1] + drift if k < n - 1 else ex.to_casadi(case.g[i], {**env, "t": t}) * u + drift)
    f = ca.Function(f"{a.name}_plant", [t, x, u], [ca.vertcat(*rows)])

    def updfcn(tt: float, s: np.ndarray, v: np.ndarray, params: Any = None) -> np.ndarray:
        return np.asarray(f(tt, s, v[0])).ravel()

    names = [f"x{k}" for k in range(1, n + 1)]
    return control.NonlinearIOSystem(updfcn, lambda tt, s, v, params=None: s, inputs=["u"], outputs=names,
                                     states=names, name=f"{a.name}_plant")


def controller(design: str | Path | PlantSpec | Design, agent: int | str, *, law: DerivedLaw | None = None) -> Any:
    """One agent's controller, the generated C, as a ``control.NonlinearIOSystem``.

    Parameters
    ----------
    design : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    agent : int or str
        The agent, by 1-based index or by name.
    law : DerivedLaw, optional
        A law already derived from the same design (it is not derived again).

    Returns
    -------
    control.NonlinearIOSystem
        Named ``<agent>_ctrl``, with the inputs, states and outputs of the module docstring.
    """
    _control()
    d = as_design(design)
    # One block: a network lies between the blocks, in the caller's own interconnection.
    check("api-control", [f for f in design_features(d) if f != "network"], path=d.source)   # synth.compose
    law = law if law is not None else derive(d)
    return _controller(law, cached_wrapper(law), _agent_index(d, agent))


def closed_loop(design: str | Path | PlantSpec | Design, case: str, *, law: DerivedLaw | None = None) -> Any:
    """The network of the spec's simulation case: every agent's plant and controller, interconnected.

    Parameters
    ----------
    design : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    case : str
        A case name of the spec's ``simulation.cases`` (it gives the true g_i and theta_i).
    law : DerivedLaw, optional
        A law already derived from the same design.

    Returns
    -------
    control.InterconnectedSystem
        No inputs; states agent by agent ``<A>_plant.x1..xn``, ``<A>_ctrl.yhat0..``,
        ``theta_hat..``, ``chi`` (the layout of ``synth simulate``); outputs ``<A>_x1..<A>_xn``,
        ``<A>_u``, ``<A>_zbar``, ``<A>_zeta_filter``, ``<A>_zeta_track``. Its start is
        :func:`initial_state`.
    """
    control = _control()
    d = as_design(design)
    require("api-control", d)                       # what composes (synth.compose), before deriving
    c = _case(d, case)
    law = law if law is not None else derive(d)
    wrapper = cached_wrapper(law)
    n = d.n
    systems, connections, outlist, outputs = [], [], [], []
    for i, a in enumerate(d.agents):
        systems += [_plant(d, i, c), _controller(law, wrapper, i)]
        p, k = f"{a.name}_plant", f"{a.name}_ctrl"
        connections.append([f"{p}.u", f"{k}.u"])
        connections += [[f"{k}.x{m}", f"{p}.x{m}"] for m in range(1, n + 1)]
        for j, _ in a.neighbors:
            b = d.agents[j].name
            connections += [[f"{k}.{b}_yhat{m}", f"{b}_ctrl.yhat{m}"] for m in range(n)]
        for sig, src in [(f"x{m}", p) for m in range(1, n + 1)] + [
                (s, k) for s in ("u", "zbar", "zeta_filter", "zeta_track")]:
            outlist.append(f"{src}.{sig}")
            outputs.append(f"{a.name}_{sig}")
    return control.interconnect(systems, connections=connections, inplist=[], outlist=outlist,
                                outputs=outputs, name=f"{d.name}_{c.name}",
                                check_unused=False)   # the diagnostics e1..en, nu are for the user


def initial_state(design: str | Path | PlantSpec | Design, *, law: DerivedLaw | None = None) -> np.ndarray:
    """The start of :func:`closed_loop` from the spec's ``simulation.agents``.

    Parameters
    ----------
    design : str, Path, PlantSpec or Design
        The spec (its simulation section gives x0, yhat0, theta_hat0 and chi0).
    law : DerivedLaw, optional
        A law already derived from the same design (only a law with its own states needs one).

    Returns
    -------
    numpy.ndarray
        x0, yhat0, theta_hat0, chi0 of every agent in turn, each followed by the start of the law's own
        states w where the family has them (where ``synth simulate`` starts them).
    """
    d = as_design(design)
    if d.simulation is None:
        raise SpecError("the spec has no 'simulation:' section", field="simulation")
    if families.of(d.law, d.law_saturation).nw(d.n):
        law = law if law is not None else derive(d)
        w0 = [np.asarray(a.w0(0.0, s.x0, s.yhat0, s.theta_hat0)).ravel() if a.w0 is not None else np.zeros(0)
              for a, s in zip(law.agents, d.simulation.agents)]
    else:
        w0 = [np.zeros(0)] * len(d.simulation.agents)
    return np.concatenate([np.r_[s.x0, s.yhat0, s.theta_hat0, s.chi0, w] for s, w in zip(d.simulation.agents, w0)])


def state_at(result: Any, t: float) -> np.ndarray:
    """The :func:`closed_loop` state at time ``t`` of a ``synth simulate`` run, to linearise about.

    Parameters
    ----------
    result : synth.simulate.CaseResult
        One case of :func:`synth.simulate.simulate` (``result.cases[k]``), run past ``t``.
    t : float
        The time (s); the state is interpolated linearly between the solver's steps, which the
        trajectory keeps.

    Returns
    -------
    numpy.ndarray
        x, yhat, theta_hat and chi of every agent in turn: the state layout of :func:`closed_loop`.

    """
    tr = result.trajectory
    if not tr.t[0] <= t <= tr.t[-1]:
        raise SimulationError(f"t = {t:g} s is outside the run's [{tr.t[0]:g}, {tr.t[-1]:g}] s")
    parts = []
    for i in range(tr["x"].shape[1]):
        own = (tr["w"][:, i, :],) if "w" in tr.signals else ()       # a law's own states, where it has them
        for arr in (tr["x"][:, i, :], tr["yhat_d"][:, i, :], tr["thhat"][:, i, :], tr["chi"][:, i, None], *own):
            parts += [np.interp(t, tr.t, arr[:, m]) for m in range(arr.shape[1])]
    return np.array(parts)
