"""The closed-loop integrator: N plants, N filters and N controllers over the horizon.

The loop is stiff (the Nussbaum gain N(chi) = exp(chi^2) sin(pi chi/2) and the PPC
transform ln((1+zeta)/(1-zeta)) both steepen sharply), so it is integrated with an implicit
scipy method (Radau by default; BDF and LSODA also work) given the closed loop's exact,
sparse Jacobian from :mod:`synth.closed_loop`. The solver is stepped by hand (the same
``OdeSolver`` classes that ``solve_ivp`` drives) so that every accepted step can be checked:
a non-finite state, a funnel left (|zeta| >= 1, where the law is undefined) or a collapsed
step stops the run with the agent, the time and the signal, keeping the trajectory so far.

Backends: with ``backend="c"`` the filter inputs nu_i and the control inputs u_i (and
chi_i', thhat_i') come from the generated C through the generated wrapper, both inside the
right-hand side and at the output times; the Jacobian always comes from CasADi (the C has
none). With ``backend="casadi"`` everything is the derived CasADi law, which is the
reference the C is tested against.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sps
from tqdm import tqdm

from synth.analysis.bounds import Bounds, guaranteed_bounds
from synth.law.backstepping import DerivedLaw
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.closed_loop import ClosedLoop, build_closed_loop, state_label
from synth.simulate.options import MAX_STEPS, METHODS, SimulationOptions, check_backend, check_method
from synth.simulate.records import AgentSummary, CaseResult, Failure, Run, SimulationResult, SolverStats, Trajectory
from synth.simulate.results import write_results
from synth.simulate.sampled import integrate_sampled
from synth.spec import expr as ex
from synth.spec.model import Design
from synth.status import DESCRIPTIONS, NONFINITE_OUTPUT, OK, PERFORMANCE_VIOLATED

DENSE_LIMIT = 200          # states; above this the Jacobian is handed to scipy as sparse


# ----------------------------------------------------------------------------- right-hand sides

class _CasadiRhs:
    """The whole closed loop as one CasADi Function call."""

    def __init__(self, cl: ClosedLoop) -> None:
        self.f = cl.rhs

    def __call__(self, t: float, s: np.ndarray) -> np.ndarray:
        return np.asarray(self.f(t, s)).ravel()


class _BackendRhs:
    """The law from a backend (the generated C), the plants from CasADi.

    With a backend that offers ``network`` (the C: ``<name>_network_eval``) the whole law
    is one call; otherwise it is called agent by agent. A non-OK status (a funnel left,
    NaN or overflow; the C then returns u = 0) must not be integrated as if it were a
    value, so the right-hand side turns into NaN and the solver rejects the step.
    """

    def __init__(self, cl: ClosedLoop, law: DerivedLaw, backend: LawBackend) -> None:
        self.cl, self.law, self.backend = cl, law, backend
        L = cl.layout
        self.sl = [(L.x(i), L.yhat(i), L.theta_hat(i), L.chi(i)) for i in range(L.N)]
        self.nbr = [np.concatenate([np.arange(L.yhat(j).start, L.yhat(j).stop) for j in a.neighbors])
                    if a.neighbors else np.zeros(0, dtype=int) for a in law.agents]
        self.ix = L.index_arrays()
        self.th_mask = self.ix["theta_hat"] >= 0
        self.plant = cl.plant
        self.network = getattr(backend, "network", None)
        self.status: tuple[int, int] | None = None    # (agent, status) of the last failed call (sticky)

    def law_network(self, t: float, s: np.ndarray):
        assert self.network is not None         # only called for a backend that has one
        ix = self.ix
        th = np.where(self.th_mask, s[ix["theta_hat"]], 0.0)
        return self.network(t, s[ix["x"]], s[ix["yhat"]], th, s[ix["chi"]])

    def __call__(self, t: float, s: np.ndarray) -> np.ndarray:
        if self.network is not None:
            return self._network_rhs(t, s)
        u = np.zeros(len(self.sl))
        out = np.empty_like(s)
        for i, (sx, sy, sth, sc) in enumerate(self.sl):
            yh = s[sy]
            nu, _zbar, _zf, st = self.backend.filter(i, t, yh, s[self.nbr[i]])
            if st != OK:
                self.status = (i, st)
                return np.full_like(s, np.nan)
            c = self.backend.control(i, t, s[sx], yh, s[sth], s[sc], nu)
            if c.status != OK:
                self.status = (i, c.status)
                return np.full_like(s, np.nan)
            u[i] = c.u
            out[sy.start:sy.stop - 1] = yh[1:]
            out[sy.stop - 1] = nu
            out[sth] = c.theta_hat_dot
            out[sc] = c.chi_dot
        px = np.asarray(self.plant(t, s, u)).ravel()
        for sx, *_ in self.sl:
            out[sx] = px[sx]
        return out

    def _network_rhs(self, t: float, s: np.ndarray) -> np.ndarray:
        first, r = self.law_network(t, s)
        if first != OK:
            self.status = (int(np.flatnonzero(r.status != OK)[0]), int(first))
            return np.full_like(s, np.nan)
        ix = self.ix
        out = np.asarray(self.plant(t, s, r.u)).ravel()      # fills the x rows, zeros elsewhere
        yi = ix["yhat"]
        out[yi[:, :-1]] = s[yi[:, 1:]]
        out[yi[:, -1]] = r.nu
        out[ix["theta_hat"][self.th_mask]] = r.theta_hat_dot[self.th_mask]
        out[ix["chi"]] = r.chi_dot
        return out


class _Jacobian:
    def __init__(self, cl: ClosedLoop, sparse: bool) -> None:
        self.f = cl.jac
        self.sparse = sparse
        sp = cl.jac.sparsity_out(0)
        self.shape = (sp.size1(), sp.size2())
        self.indptr = np.asarray(sp.colind())
        self.indices = np.asarray(sp.row())

    def __call__(self, t: float, s: np.ndarray):
        J = self.f(t, s)
        nz = np.asarray(J.nonzeros())
        if not np.all(np.isfinite(nz)):
            # scipy would die in its LU ("array must not contain infs or NaNs").
            raise _NonFinite(float(t), np.array(s, dtype=float), "the Jacobian")
        if self.sparse:
            return sps.csc_matrix((nz, self.indices, self.indptr), shape=self.shape)
        return np.asarray(J)


class _NonFinite(Exception):
    """The closed loop's Jacobian (or right-hand side) is not finite at (t, s)."""

    def __init__(self, t: float, s: np.ndarray, what: str) -> None:
        super().__init__(what)
        self.t, self.s, self.what = t, s, what


# ----------------------------------------------------------------------------- integration

def _edge(cl: ClosedLoop, t: float, s: np.ndarray) -> float:
    """max over agents of |zeta_filter| and |zeta_track| (inf when not finite)."""
    v = np.abs(np.concatenate([np.asarray(z).ravel() for z in cl.monitor(t, s)]))
    return float(np.max(np.where(np.isfinite(v), v, np.inf)))


def _funnel_failure(cl: ClosedLoop, names, t: float, s: np.ndarray, kind: str, prefix: str) -> Failure:
    zf, zt = (np.abs(np.asarray(v).ravel()) for v in cl.monitor(t, s))
    zf = np.where(np.isfinite(zf), zf, np.inf)
    zt = np.where(np.isfinite(zt), zt, np.inf)
    i_f, i_t = int(np.argmax(zf)), int(np.argmax(zt))
    if zf[i_f] >= zt[i_t]:
        i, sig, v = i_f, "zeta_filter = zbar/rho", zf[i_f]
    else:
        i, sig, v = i_t, "zeta_track = eps/beta_2", zt[i_t]
    msg = f"{prefix} at t = {t:.6g} s: agent {names[i]}, |{sig}| = {v:.6g}"
    return Failure(kind=kind, agent=names[i], time=float(t), signal=sig, message=msg)


def _law_overflow(cl: ClosedLoop, names, t: float, y: np.ndarray, last, tail: str) -> Failure | None:
    """A "law overflow" failure when some agent's u is beyond double range at (t, y)."""
    with np.errstate(all="ignore"):
        u_last = np.abs(np.asarray(cl.signals(t, y)[3]).ravel())
    big = np.flatnonzero(~(u_last < 1e150))
    if not (big.size or (last is not None and last[1] == NONFINITE_OUTPUT)):
        return None
    i = int(big[0]) if big.size else last[0]
    chi_i = float(y[cl.layout.chi(i)])
    return Failure("law overflow", names[i], float(t), "u",
                   f"the control of agent {names[i]} overflowed at t = {t:.6g} s: |u| = {u_last[i]:.3g} "
                   f"with chi = {chi_i:.4g} (the Nussbaum gain exp(chi^2) leaves double range){tail}")


def _nonfinite_failure(cl: ClosedLoop, names, rhs: Callable, t: float, y: np.ndarray, what: str) -> Failure:
    """Why the right-hand side or the Jacobian is not finite at (t, y): an overflowing law,
    else the first state whose derivative (or Jacobian row) is not finite."""
    L = cl.layout
    last = getattr(rhs, "status", None)         # (agent, status) of the backend's last non-OK call
    failure = _law_overflow(cl, names, t, y, last, "")
    if failure is not None:
        return failure
    if last is not None:
        what_st = DESCRIPTIONS.get(last[1], f"status {last[1]}")
        return Failure("backend", names[last[0]], float(t), what_st,
                       f"the controller of agent {names[last[0]]} reported {what_st} at t = {t:.6g} s")
    with np.errstate(all="ignore"):
        f = np.asarray(rhs(t, y), dtype=float).ravel()
        bad = np.flatnonzero(~np.isfinite(f))
        if not bad.size:
            J = np.asarray(ca.DM(cl.jac(t, y)).full())
            bad = np.flatnonzero(~np.all(np.isfinite(J), axis=1))
    k = int(bad[0]) if bad.size else 0
    i, label = state_label(L, k)
    return Failure("non-finite derivative", names[i], float(t), f"d/dt {label}",
                   f"{what} of the closed loop is not finite at t = {t:.6g} s: agent {names[i]}, "
                   f"d/dt {label} (state[{k}]); check this agent's g and phi in this case, and its "
                   "initial conditions")


def integrate(cl: ClosedLoop, rhs: Callable, names, t_end: float, grid: np.ndarray, *,
              rtol: float, atol: float, method: str = "Radau", quiet: bool = True,
              desc: str = "", max_steps: int = MAX_STEPS) -> Run:
    """Step an implicit scipy solver over [0, t_end], checking every accepted step.

    At most ``max_steps`` steps are taken: a loop that needs more (a funnel narrowed
    towards zero makes it ever stiffer) stops with a "step limit" failure instead of
    running for hours."""
    check_method(method)
    size = cl.layout.size
    jac = _Jacobian(cl, sparse=size > DENSE_LIMIT and method != "LSODA")
    nfev = [0]
    njev = [0]

    def fun(t, s):
        nfev[0] += 1
        return rhs(t, s)

    def jfun(t, s):
        njev[0] += 1
        return jac(t, s)

    wall = time.perf_counter()
    ts, ys, og = [0.0], [cl.x0.copy()], [True]
    try:
        with np.errstate(all="ignore"):
            f0 = np.asarray(rhs(0.0, cl.x0.copy()), dtype=float)
        if not np.all(np.isfinite(f0)):
            # scipy would only say "array must not contain infs or NaNs"; say where instead.
            raise _NonFinite(0.0, cl.x0.copy(), "the right-hand side")
        solver = METHODS[method](fun, 0.0, cl.x0.copy(), t_end, rtol=rtol, atol=atol, jac=jfun)
    except _NonFinite as exc:
        stats = SolverStats(method=method, nfev=nfev[0], njev=njev[0], nlu=0, steps=0,
                            wall_time=time.perf_counter() - wall)
        return Run(t=np.array(ts), y=np.array(ys), on_grid=np.array(og), stats=stats,
                    failure=_nonfinite_failure(cl, names, rhs, exc.t, exc.s, exc.what))
    gi = 1                              # next grid point to fill (grid[0] = 0)
    failure = None
    steps = 0
    with tqdm(total=t_end, disable=quiet, unit="s", desc=desc or None, leave=False,
              bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]") as bar:
        while solver.status == "running":
            if steps >= max_steps:
                failure = _funnel_failure(
                    cl, names, solver.t, solver.y, "step limit",
                    f"stopped after {max_steps} solver steps, at t = {solver.t:.6g} s of {t_end:g} s (the "
                    f"loop grows stiff, e.g. a funnel narrowing towards 0; raise --max-steps or "
                    f"shorten the horizon); nearest its funnel edge")
                break
            t_old = solver.t
            try:
                msg = solver.step()
            except _NonFinite as exc:
                failure = _nonfinite_failure(cl, names, rhs, exc.t, exc.s, exc.what)
                break
            if solver.status == "failed":
                failure = _funnel_failure(cl, names, solver.t, solver.y, "step size collapse",
                                          f"the solver's step size collapsed ({msg})")
                last = getattr(rhs, "status", None)     # the backend's last non-OK status
                overflow = _law_overflow(cl, names, solver.t, solver.y, last,
                                         "; the step size collapsed there")
                if overflow is not None:
                    failure = overflow
                elif _edge(cl, solver.t, solver.y) > 0.999 or (
                        last is not None and last[1] == PERFORMANCE_VIOLATED):
                    # The law's log blows up at the funnel's edge: that is why the step collapsed.
                    failure = _funnel_failure(cl, names, solver.t, solver.y, "funnel left",
                                              "a performance funnel was left (the step size "
                                              "collapsed at its edge)")
                break
            steps += 1
            t, y = solver.t, solver.y
            if not np.all(np.isfinite(y)):
                bad = int(np.flatnonzero(~np.isfinite(y))[0])
                i = int(np.searchsorted(np.asarray(cl.layout.offset), bad, side="right") - 1)
                failure = Failure("non-finite state", names[i], float(t), f"state[{bad}]",
                                  f"non-finite state at t = {t:.6g} s: agent {names[i]}, state[{bad}]")
                break
            if gi < len(grid) and grid[gi] <= t:
                dense = solver.dense_output()
                while gi < len(grid) and grid[gi] <= t:
                    if grid[gi] < t:
                        ts.append(float(grid[gi]))
                        ys.append(dense(grid[gi]))
                        og.append(True)
                    gi += 1
            ts.append(float(t))
            ys.append(y.copy())
            og.append(bool(gi > 0 and np.isclose(t, grid[gi - 1], rtol=0, atol=1e-12)))
            zf, zt = (np.asarray(v).ravel() for v in cl.monitor(t, y))
            if not (np.all(np.abs(zf) < 1) and np.all(np.abs(zt) < 1)):
                failure = _funnel_failure(cl, names, t, y, "funnel left", "a performance funnel was left")
                break
            bar.update(t - t_old)
    stats = SolverStats(method=method, nfev=nfev[0], njev=njev[0], nlu=int(solver.nlu),
                        steps=steps, wall_time=time.perf_counter() - wall)
    return Run(t=np.array(ts), y=np.array(ys), on_grid=np.array(og), stats=stats, failure=failure)


# ----------------------------------------------------------------------------- signals

def _leader(design: Design) -> ca.Function:
    t = ca.SX.sym("t")
    return ca.Function("y0", [t], [ex.to_casadi(design.y0, {"t": t})])


def trajectory_signals(design: Design, law: DerivedLaw, cl: ClosedLoop, bounds: Bounds,
                       t: np.ndarray, y: np.ndarray, backend: LawBackend | None) -> dict[str, np.ndarray]:
    """Every plotted and summarised signal at the given times, from the backend's law."""
    L = cl.layout
    N, T = L.N, len(t)
    x = np.stack([y[:, L.x(i)] for i in range(N)], axis=1)          # (T, N, n)
    yh = np.stack([y[:, L.yhat(i)] for i in range(N)], axis=1)
    dmax = max(L.d)
    th = np.full((T, N, dmax), np.nan)
    for i in range(N):
        th[:, i, :L.d[i]] = y[:, L.theta_hat(i)]
    chi = np.stack([y[:, L.chi(i)] for i in range(N)], axis=1)
    y0 = np.asarray(_leader(design).map(T)(t)).ravel()
    if backend is None:
        nu, zbar, zf, u, ubar, chi_dot, zt = (np.asarray(v).T for v in cl.signals.map(T)(t, y.T))
    elif hasattr(backend, "network"):
        net = _BackendRhs(cl, law, backend)
        nu, zbar, zf, u, ubar, chi_dot, zt = (np.full((T, N), np.nan) for _ in range(7))
        for k in range(T):
            _first, r = net.law_network(float(t[k]), y[k])
            bad = r.status != OK
            for arr, v in ((nu, r.nu), (zbar, r.zbar), (zf, r.zeta_filter), (u, r.u), (ubar, r.ubar),
                           (chi_dot, r.chi_dot), (zt, r.zeta_track)):
                arr[k] = np.where(bad, np.nan, v) if arr is not zbar and arr is not zf else v
    else:
        nu, zbar, zf, u, ubar, chi_dot, zt = (np.full((T, N), np.nan) for _ in range(7))
        nbr = [np.concatenate([np.arange(L.yhat(j).start, L.yhat(j).stop) for j in a.neighbors])
               if a.neighbors else np.zeros(0, dtype=int) for a in law.agents]
        for k in range(T):
            s = y[k]
            for i in range(N):
                v, zb, f, st = backend.filter(i, t[k], s[L.yhat(i)], s[nbr[i]])
                nu[k, i], zbar[k, i], zf[k, i] = v, zb, f
                if st != OK:
                    continue
                c = backend.control(i, t[k], s[L.x(i)], s[L.yhat(i)], s[L.theta_hat(i)], s[L.chi(i)], v)
                u[k, i], ubar[k, i], chi_dot[k, i], zt[k, i] = c.u, c.ubar, c.chi_dot, c.zeta_track
    return {
        "x": x, "yhat_d": yh, "yhat": yh[:, :, 0], "y0": y0,
        "zbar": zbar, "zeta_filter": zf, "delta": yh[:, :, 0] - y0[:, None], "nu": nu,
        "eps": x[:, :, 0] - yh[:, :, 0], "zeta_track": zt, "e": x[:, :, 0] - y0[:, None],
        "chi": chi, "thhat": th, "u": u, "ubar": ubar, "chi_dot": chi_dot,
        "rho": bounds.rho(t), "beta1": bounds.beta1(t), "beta2": bounds.beta2(t), "beta": bounds.beta(t),
    }


def summarize(names, sig: dict[str, np.ndarray]) -> tuple[AgentSummary, ...]:
    def peak(a):
        a = np.abs(a)
        return float(np.max(np.where(np.isfinite(a), a, np.inf))) if a.size else 0.0

    out = []
    for i, nm in enumerate(names):
        out.append(AgentSummary(
            agent=nm,
            zbar_over_rho=peak(sig["zbar"][:, i] / sig["rho"]),
            delta_over_beta1=peak(sig["delta"][:, i] / sig["beta1"]),
            eps_over_beta2=peak(sig["eps"][:, i] / sig["beta2"]),
            e_over_beta=peak(sig["e"][:, i] / sig["beta"]),
            peak_u=peak(sig["u"][:, i]), peak_chi=peak(sig["chi"][:, i]),
            final_e=float(abs(sig["e"][-1, i]))))
    return tuple(out)


# ----------------------------------------------------------------------------- entry point

def make_backend(name: str | LawBackend, law: DerivedLaw, **options: Any) -> LawBackend | None:
    """``"casadi"`` (None: the vectorised CasADi closed loop), ``"c"`` (the generated C) or an
    object implementing the backend protocol."""
    if not isinstance(name, str):
        return name
    check_backend(name)
    if name == "casadi":
        return None
    return CBackend(law, **options)


def simulate(design: Design, law: DerivedLaw, options: SimulationOptions) -> SimulationResult:
    """Simulate the closed loop of the cases ``options.case`` of the spec's ``simulation:``.

    The stage function: it takes the design, the one law derived from it, and options that
    were validated when they were made. :func:`synth.simulate.simulate` is the public entry
    point that also takes a spec path and keyword options.

    Parameters
    ----------
    design : Design
        The spec at its order, with a ``simulation:`` section.
    law : DerivedLaw
        The law derived from ``design`` (its C package is rendered from it, not re-derived).
    options : SimulationOptions
        Case, solver, backend, sample period, horizon and output folder.

    Returns
    -------
    SimulationResult
        ``result.exit_status`` is non-zero when a prescribed bound is broken or a run failed.
    """
    if law.design is not design:
        raise ValueError("simulate(): the law was derived from another design")
    o = options
    o.check_design(design)
    names = tuple(a.name for a in design.agents)
    cases = o.cases_of(design)
    bounds = guaranteed_bounds(design)
    be = make_backend(o.backend, law, **dict(o.backend_options))
    be_name = o.backend if isinstance(o.backend, str) else getattr(o.backend, "name", "custom")
    T = o.horizon_of(design)
    dt = float(o.dt_out if o.dt_out is not None else T / 2000)
    grid = np.linspace(0.0, T, int(round(T / dt)) + 1)
    results = []
    for cname in cases:
        cl = build_closed_loop(law, cname)
        if o.sample_period is not None:
            run = integrate_sampled(
                design, law, cl, be, names, T, float(o.sample_period), grid, quiet=o.quiet, desc=cname,
                noise=o.measurement_noise,
                summarize_rows=lambda t, y: summarize(
                    names, trajectory_signals(design, law, cl, bounds, t, y, be)))
        else:
            rhs = _CasadiRhs(cl) if be is None else _BackendRhs(cl, law, be)
            run = integrate(cl, rhs, names, T, grid, rtol=o.rtol, atol=o.atol, method=o.method,
                            quiet=o.quiet, desc=cname, max_steps=o.max_steps)
        sig = trajectory_signals(design, law, cl, bounds, run.t, run.y, be)
        traj = Trajectory(t=run.t, on_grid=run.on_grid, signals=sig)
        # A thinned sampled run brings its own summary, taken at every sample.
        summary = run.summary if run.summary is not None else summarize(names, sig)
        results.append(CaseResult(case=cname, backend=be_name, stats=run.stats, failure=run.failure,
                                  trajectory=traj, summary=summary))
    result = SimulationResult(design=design.name, agents=names, bounds=bounds, cases=tuple(results),
                              sample_period=o.sample_period, out=o.out)
    if o.out is not None:
        write_results(result, o.out, figures=o.figures)
    return result
