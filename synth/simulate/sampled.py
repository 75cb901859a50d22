"""The sampled-data view (firmware): controllers stepped at period Ts, plants continuous.

At every sample t_k each agent's controller runs once through the generated
``<name>_<agent>_step(t_k, Ts, ...)``: it returns the u_i to apply over [t_k, t_k + Ts)
(zero-order hold) and advances its own states (filter chain, thhat_i, chi_i) by one RK4
step with the measured x_i(t_k) and the neighbours' filter states at t_k held. All agents
read the network's states of the same instant t_k (a synchronous network). Between
samples the plants x_i' = f_i(x_i) + g_i(x_i, t) u_i are integrated continuously with
classical RK4 substeps of at most 1e-4 s (the plants alone, u held, are not stiff), so the
only approximation that matters is the controller's.

A backend without ``step`` (the CasADi reference) gets the same RK4 step here.

The loop here is the reference: for the generated C without noise the same loop runs in
compiled C (:mod:`synth.simulate.sampled_c`), tested against this one.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import casadi as ca
import numpy as np
from tqdm import tqdm

from synth.progress import disabled
from synth.simulate import sampled_c
from synth.simulate.adapters.casadi_law import CasadiBackend
from synth.simulate.attribution import describe_inside, funnel_left
from synth.simulate.closed_loop import ClosedLoop, state_label
from synth.simulate.options import check_sample_period, check_sampling, chunks, sample_count, substeps
from synth.simulate.records import Failure, Run, SolverStats, merge_summaries
from synth.status import DESCRIPTIONS, OK, PERFORMANCE_VIOLATED

THIN_ABOVE = 20000      # samples; a longer record is stored on the output grid only


def plant_step_function(cl: ClosedLoop, Ts: float) -> tuple[ca.Function, int, np.ndarray]:
    """The plants alone over one sample with u held, as (G, reps, xi): ``reps`` calls of the
    CasADi Function ``G(z) -> z``, z = [x[xi]; t; u], advance the plant states x[xi] over one
    sample. Classical RK4 in substeps of at most 1e-4 s: with u held the plants are not stiff
    (the stiffness is the law's), and the local error, O(h^5) per substep, stays far below the
    controller's own sampling error. The DDS plant process (:mod:`synth.nodes.plant`) runs
    CasADi's C of this same Function.

    The substeps are not unrolled into one graph (Ts = 15 s would be 150000 copies of the
    plants: gigabytes): one substep is folded ``_CHUNK`` times by CasADi and that Function
    is called as often as the sample needs, so memory does not grow with Ts."""
    L = cl.layout
    xi = L.index_arrays()["x"].ravel()
    nx = len(xi)
    tt = ca.SX.sym("tt")
    u = ca.SX.sym("u", L.N)
    Xs = ca.SX.sym("Xs", nx)
    s = ca.SX.zeros(L.size)
    for k, j in enumerate(xi):
        s[int(j)] = Xs[k]
    f = ca.Function("f", [tt, Xs, u], [cl.plant(tt, s, u)[xi.tolist()]])
    chunk, reps = chunks(Ts)
    h = Ts / (chunk * reps)
    # The carried value z = [x; t; u]: u rides along unchanged so that fold has one input.
    z = ca.SX.sym("z", nx + 1 + L.N)
    x, t, uz = z[:nx], z[nx], z[nx + 1:]
    k1 = f(t, x, uz)
    k2 = f(t + h / 2, x + h / 2 * k1, uz)
    k3 = f(t + h / 2, x + h / 2 * k2, uz)
    k4 = f(t + h, x + h * k3, uz)
    one = ca.Function("plant_substep", [z], [ca.vertcat(x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), t + h, uz)])
    return (one.fold(chunk) if chunk > 1 else one), reps, xi


def _plant_integrator(cl: ClosedLoop, Ts: float) -> tuple[Callable, np.ndarray]:
    """:func:`plant_step_function` as a function F(x0, t0, u0) -> x over one sample."""
    G, reps, xi = plant_step_function(cl, Ts)
    nx = len(xi)

    def F(x0: np.ndarray, t0: float, u0: np.ndarray) -> np.ndarray:
        zz = np.concatenate([np.asarray(x0, dtype=float), [t0], np.asarray(u0, dtype=float)])
        for _ in range(reps):
            zz = np.asarray(G(zz)).ravel()
        return zz[:nx]

    return F, xi


def _rk4_step(be, i, t, dt, x, y_nbr, yhat, th, chi, w=()):
    """The generated step's method, for a backend without one: RK4 on (yhat, thhat, chi, w)."""
    n, d, nw = len(yhat), len(th), len(w)
    extra = (lambda q: (q[n + d + 1:],)) if nw else (lambda q: ())

    def f(tt, q):
        yh, tq, cq = q[:n], q[n:n + d], q[n + d]
        nu, _zb, zf, st = be.filter(i, tt, yh, y_nbr)
        if st != OK:
            return None, st
        c = be.control(i, tt, x, yh, tq, cq, nu, *extra(q))
        if c.status != OK:
            return None, c.status
        return np.concatenate([yh[1:], [nu], c.theta_hat_dot, [c.chi_dot], c.w_dot]), OK

    q = np.concatenate([yhat, th, [chi], w])
    nu, _zb, zf0, st = be.filter(i, t, yhat, y_nbr)
    c0 = be.control(i, t, x, yhat, th, chi, nu, *extra(q)) if st == OK else None
    if st != OK or c0.status != OK:
        return (st if st != OK else c0.status), None, zf0, (c0.zeta_track if c0 else np.nan), q
    k1, _ = f(t, q)
    k2, s2 = f(t + dt / 2, q + dt / 2 * k1)
    if s2 != OK:
        return s2, None, zf0, c0.zeta_track, q
    k3, s3 = f(t + dt / 2, q + dt / 2 * k2)
    if s3 != OK:
        return s3, None, zf0, c0.zeta_track, q
    k4, s4 = f(t + dt, q + dt * k3)
    if s4 != OK:
        return s4, None, zf0, c0.zeta_track, q
    return OK, c0.u, zf0, c0.zeta_track, q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _step_failure(names, statuses, t: float, Ts: float, zf, zt):
    """The failure of one sample from the agents' statuses and diagnostics (one entry per
    agent, in network order): the first failed agent decides the kind; a funnel left names
    the ratio that left it, or says that it is not known (:mod:`synth.simulate.attribution`)."""
    first = next(i for i, s in enumerate(statuses) if s != OK)
    st = int(statuses[first])
    if st == PERFORMANCE_VIOLATED:
        failed = [i for i, s in enumerate(statuses) if s == PERFORMANCE_VIOLATED]
        agent, sig, v = funnel_left(names, zf, zt, failed)
        if sig is None:
            i = list(names).index(agent)
            # Inside both funnels at t: an intermediate stage of the step's RK4 left one.
            return Failure("funnel left", agent, t, None, f"a performance funnel was left within the "
                           f"controller's step from t = {t:.6g} s: agent {agent}; which funnel is not known "
                           f"(at t both hold: {describe_inside(zf[i], zt[i])}; sample period {Ts:g} s; a "
                           "shorter period keeps the step inside)")
        return Failure("funnel left", agent, t, sig, f"a performance funnel was left at t = {t:.6g} s: "
                       f"agent {agent}, |{sig}| = {v:.6g} (sample period {Ts:g} s)")
    name = names[first]
    what = DESCRIPTIONS.get(st, f"status {st}")
    return Failure("backend", name, t, what, f"the controller of agent {name} reported {what} at "
                   f"t = {t:.6g} s (sample period {Ts:g} s)")


class FullRate:
    """Every sample's state, summarised in chunks as it comes: the stored record may be
    thinned to the output grid, but a peak of u between two grid points must still count."""

    CHUNK = 4096

    def __init__(self, summarize_rows: Callable) -> None:
        self.summarize_rows = summarize_rows
        self.t: list[float] = []
        self.y: list[np.ndarray] = []
        self.summary = None
        self.new = 0            # rows added since the last flush

    def add(self, t: float, y: np.ndarray) -> None:
        self.t.append(t)
        self.y.append(y)
        self.new += 1
        if len(self.t) >= self.CHUNK:
            self.flush()

    def flush(self):
        if self.new:
            part = self.summarize_rows(np.array(self.t), np.array(self.y))
            self.summary = part if self.summary is None else merge_summaries(self.summary, part)
            # The last row opens the next chunk: the time u is held after it (until the next row)
            # belongs to that chunk's saturated time, so the chunks' times add up to the run's.
            self.t, self.y, self.new = self.t[-1:], self.y[-1:], 0
        return self.summary


def _sample_law(be, L, ix, th_mask, nbr, names, fast: bool, has_step: bool, t: float, Ts: float,
                snap: np.ndarray, s: np.ndarray, xm: np.ndarray):
    """Every agent's law over one sample [t, t + Ts), from the states ``snap`` at t and the
    measured plant states ``xm`` (N x n; x itself, or x with measurement noise): writes
    the filter, estimate and chi states into ``s``; returns (u, law calls, failure or None)."""
    calls = 0
    u = np.zeros(L.N)
    if fast:
        th = np.where(th_mask, snap[ix["theta_hat"]], 0.0)
        res = be.step_network(t, Ts, xm, snap[ix["yhat"]], th, snap[ix["chi"]],
                              *((snap[ix["w"]],) if "w" in ix else ()))
        st, u, yh, th, chi, zf, zt = res[:7]
        calls += L.N
        if np.all(st == OK):
            s[ix["yhat"]] = yh
            s[ix["theta_hat"][th_mask]] = th[th_mask]
            s[ix["chi"]] = chi
            if "w" in ix:
                s[ix["w"]] = res[7]
        else:
            return u, calls, _step_failure(names, [int(v) for v in st], t, Ts, zf, zt)
    for i in range(0 if not fast else L.N, L.N):
        x, yh, th, chi, w = xm[i], snap[L.yhat(i)], snap[L.theta_hat(i)], snap[L.chi(i)], snap[L.w(i)]
        if has_step:
            st, r = be.step(i, t, Ts, x, snap[nbr[i]], yh, th, chi, *((w,) if w.size else ()))
            zf, zt = r.control.zeta_filter, r.control.zeta_track
            q = np.concatenate([r.yhat, r.theta_hat, [r.chi], r.w if w.size else ()])
            ui = r.control.u
        else:
            st, ui, zf, zt, q = _rk4_step(be, i, t, Ts, x, snap[nbr[i]], yh, th, chi, w)
        calls += 1
        if st != OK:
            return u, calls, _step_failure([names[i]], [st], t, Ts, [zf], [zt])
        u[i] = ui
        d = L.d[i]
        s[L.yhat(i)] = q[:L.n]
        s[L.theta_hat(i)] = q[L.n:L.n + d]
        s[L.chi(i)] = q[L.n + d]
        s[L.w(i)] = q[L.n + d + 1:]
    return u, calls, None


# long: the sample loop with its bookkeeping (thinning, full-rate summary, progress); the law is _sample_law.
def integrate_sampled(design, law, cl: ClosedLoop, be, names, t_end: float, Ts: float,
                      grid: np.ndarray, *, quiet: bool = True, desc: str = "",
                      summarize_rows: Callable | None = None, noise: Callable | None = None,
                      loop: str = "compiled", progress: Callable[[float], None] | None = None,
                      lags: np.ndarray | None = None, trig=None):
    """Run the sampled-data loop; returns the same record as :func:`synth.simulate.integrate`.

    ``loop="compiled"`` runs it in C (:mod:`synth.simulate.sampled_c`) when the backend is the
    generated C and there is no noise; ``"python"`` (and any other backend) runs the loop below,
    the reference the compiled loop is tested against. ``progress(t)`` gets the simulated time
    reached, block by block (compiled loop only). ``lags``: a network's lag table on one clock
    (:func:`synth.simulate.lags.lag_table`; compiled loop only). ``trig``: an event trigger's
    tables (:class:`synth.simulate.trigger_loop.TriggerTables`; compiled loop only).

    When the stored record is thinned to the output grid, ``summarize_rows(t, y)`` (the
    per-agent summary of rows of states) is applied to every sample instead, and the
    result's ``summary`` holds the statistics at the full rate. ``noise(t, x)`` (x: N x n), when
    given, is what the controllers measure of x at each sample; the plants run on the true x."""
    check_sample_period(Ts)
    check_sampling(Ts, t_end)
    be = be if be is not None else CasadiBackend(law)
    if loop not in ("compiled", "python"):
        raise ValueError(f"integrate_sampled(): loop must be 'compiled' or 'python', not {loop!r}")
    K = sample_count(Ts, t_end)
    if loop == "compiled" and sampled_c.supports(be, noise):
        with tqdm(total=t_end, disable=disabled(quiet), unit="s", desc=desc or None, leave=False,
                  bar_format="{l_bar}{bar}| {n:.3g}/{total:.3g} s simulated [{elapsed}<{remaining}]") as bar:
            def advance(t: float) -> None:
                bar.update(min(t, bar.total) - bar.n)
                if progress is not None:
                    progress(t)
            return sampled_c.integrate_compiled(law, cl, be, names, K, Ts, grid, m=substeps(Ts),
                                                thin_above=THIN_ABOVE, step_failure=_step_failure,
                                                progress=advance, lags=lags, trig=trig)
    if lags is not None or trig is not None:
        raise ValueError("integrate_sampled(): a lag table or a trigger needs the compiled loop (the generated C, "
                         "no noise)")
    L = cl.layout
    F, xi = _plant_integrator(cl, Ts)
    nbr = [np.concatenate([np.arange(L.yhat(j).start, L.yhat(j).stop) for j in a.neighbors])
           if a.neighbors else np.zeros(0, dtype=int) for a in law.agents]
    every = max(1, int(round((grid[1] - grid[0]) / Ts))) if len(grid) > 1 and K > THIN_ABOVE else 1
    s = cl.x0.copy()
    ts, ys = [0.0], [s.copy()]
    full = FullRate(summarize_rows) if every > 1 and summarize_rows is not None else None
    if full is not None:
        full.add(0.0, s.copy())
    failure = None
    wall = time.perf_counter()
    calls = 0
    has_step, fast = hasattr(be, "step"), hasattr(be, "step_network")
    ix = L.index_arrays()
    th_mask = ix["theta_hat"] >= 0
    with tqdm(total=K, disable=disabled(quiet), unit="sample", desc=desc or None, leave=False) as bar:
        for k in range(K):
            t = k * Ts
            snap = s.copy()
            xm = snap[ix["x"]] if noise is None else np.asarray(noise(t, snap[ix["x"]]), dtype=float)
            u, n_calls, failure = _sample_law(be, L, ix, th_mask, nbr, names, fast, has_step, t, Ts, snap, s, xm)
            calls += n_calls
            if failure is not None:
                break
            s[xi] = np.asarray(F(snap[xi], t, u)).ravel()
            if not np.all(np.isfinite(s)):
                bad = int(np.flatnonzero(~np.isfinite(s))[0])
                i, label = state_label(L, bad)
                failure = Failure("non-finite state", names[i], t + Ts, f"state[{bad}]",
                                  f"non-finite state at t = {t + Ts:.6g} s: agent {names[i]}, "
                                  f"state[{bad}] ({label}) (sample period {Ts:g} s)")
                break
            if full is not None:
                full.add((k + 1) * Ts, s.copy())
            if (k + 1) % every == 0 or k == K - 1:
                ts.append((k + 1) * Ts)
                ys.append(s.copy())
            bar.update(1)
    if failure is not None and every > 1 and K and ts[-1] < k * Ts:
        ts.append(k * Ts)                 # the last sample before the failure, for the plots
        ys.append(snap.copy())
    stats = SolverStats(method=f"sampled Ts={Ts:g} (C step + RK4 plant)" if has_step
                        else f"sampled Ts={Ts:g} (RK4 law + RK4 plant)",
                        nfev=calls, njev=0, nlu=0, steps=K if failure is None else k,
                        wall_time=time.perf_counter() - wall)
    t_arr = np.array(ts)
    return Run(t=t_arr, y=np.array(ys), on_grid=np.ones(len(t_arr), dtype=bool), stats=stats,
                failure=failure, summary=full.flush() if full is not None else None)
