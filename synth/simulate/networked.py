"""The sampled loop with a network between the agents: each agent on its own clock, each
neighbour value as the last packet that arrived.

Agent i samples at the true times offset_i + k Ts_i and runs its generated ``step()`` with its
own clock's time k Ts_i and period Ts_i. At each of its samples it measures x_i, reads the
value each in-edge holds (the newest packet that has arrived; the initial filter states until
the first one), steps, and sends its filter states at the start of that sample on every
out-edge whose period is due. Between samples the plants run continuously with the held
inputs (classical RK4 in substeps of at most 1e-4 s, as in the synchronous loop). Events of the
same instant are taken in this order: send, deliver, read and step, so a zero-delay edge
delivers within the instant, as the synchronous loop does.

The funnel ratios of the summary are those of the network's true states, evaluated on the
run's own time axis (as every other run is summarised).
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import asdict, replace

import numpy as np
from tqdm import tqdm

from synth.errors import SpecError
from synth.network.channel import Channel, generators
from synth.network.model import NetworkModel
from synth.network.trigger import EdgeTrigger
from synth.progress import disabled
from synth.simulate.closed_loop import ClosedLoop, state_label
from synth.simulate.options import SUBSTEP, sample_count
from synth.simulate.records import Failure, Run, SolverStats
from synth.simulate.sampled import THIN_ABOVE, FullRate
from synth.simulate.sampled_c import plant_functions
from synth.status import DESCRIPTIONS, OK, PERFORMANCE_VIOLATED

MAX_EVENTS = 20_000_000


def _plant_substep(law, cl: ClosedLoop) -> tuple[Callable[[np.ndarray, float, np.ndarray, float], np.ndarray],
                                                  np.ndarray]:
    """x(t + dt) from x(t) with u held: the compiled loop's own RK4 substep of the plants
    (:func:`synth.simulate.sampled_c.plant_functions`, z = [x; t; u] -> z', h an input), taken in
    substeps of at most 1e-4 s and evaluated through CasADi's buffer interface (a plain call
    from Python costs about 70 us)."""
    L = cl.layout
    xi = L.index_arrays()["x"].ravel()
    nx = len(xi)
    fn = plant_functions(law, cl)[0]
    zin, hin, zout = np.zeros(nx + 1 + L.N), np.zeros(1), np.zeros(nx + 1 + L.N)
    buf, call = fn.buffer()
    buf.set_arg(0, memoryview(zin))  # type: ignore[arg-type]
    buf.set_arg(1, memoryview(hin))  # type: ignore[arg-type]
    buf.set_res(0, memoryview(zout))  # type: ignore[arg-type]

    def step(x: np.ndarray, t0: float, uu: np.ndarray, dt: float, _keep=(buf, zin, hin, zout)) -> np.ndarray:
        # _keep: the buffer and its arrays live as long as this function (CasADi holds raw pointers)
        m = max(1, math.ceil(dt / SUBSTEP - 1e-9))
        hin[0] = dt / m
        zin[:nx], zin[nx], zin[nx + 1:] = x, t0, uu
        for _ in range(m):
            call()
            zin[:] = zout
        return zin[:nx].copy()

    return step, xi


def _magnitude(v: float) -> float:
    """|v|, a non-finite value counting as infinite (as the summary counts it)."""
    a = abs(v)
    return a if math.isfinite(a) else math.inf


def _failure(name: str, st: int, t: float, zf: float, zt: float) -> Failure:
    if st == PERFORMANCE_VIOLATED:
        if not abs(zf) < 1:
            sig, v = "zeta_filter = zbar/rho", zf
        elif not abs(zt) < 1:
            sig, v = "zeta_track = eps/beta_2", zt
        else:
            return Failure("funnel left", name, t, None, f"a performance funnel was left within the controller's "
                           f"step from t = {t:.6g} s: agent {name} (which funnel is not known: both were inside "
                           "at the sample; a stage of the step left one)")
        return Failure("funnel left", name, t, sig, f"a performance funnel was left at t = {t:.6g} s: agent {name}, "
                       f"|{sig}| = {abs(v):.6g} (networked run)")
    what = DESCRIPTIONS.get(st, f"status {st}")
    return Failure("backend", name, t, what, f"the controller of agent {name} reported {what} at t = {t:.6g} s")


def _refuse_events(network: NetworkModel, names: tuple[str, ...], per_agent: list[int], periods: list[float],
                   t_end: float) -> None:
    """One line naming the clock that asks for the most samples (an agent period of 1e-12 s)."""
    i = max(range(len(per_agent)), key=per_agent.__getitem__)
    own = network.clocks[i].sample_period is not None
    field = f"network.agents.{names[i]}.sample_period" if own else "--sample-period"
    raise SpecError(f"{sum(per_agent):.3g} agent samples over {t_end:g} s ({per_agent[i]:.3g} of agent {names[i]} "
                    f"at {periods[i]:g} s) exceed the networked loop's cap of {MAX_EVENTS:.3g}; use a longer "
                    "sample period or a shorter horizon", field=field)


# long: the event loop with its bookkeeping (clocks, channels, recording); one agent's sample is its body.
def integrate_networked(law, cl: ClosedLoop, be, names: tuple[str, ...], t_end: float, Ts: float,
                        grid: np.ndarray, network: NetworkModel, *, quiet: bool = True, desc: str = "",
                        summarize_rows: Callable, plant_step: Callable | None = None) -> tuple[Run, dict]:
    """Run the networked sampled loop; returns the run record and the network's statistics
    (``{"seed": ..., "edges": [EdgeStats as dicts]}``) for summary.json.

    ``be`` is the C backend (:class:`synth.simulate.adapters.c_runtime.CBackend`): each agent
    runs the package's ``step()``. ``plant_step(x, t0, u, dt) -> x``: the plants over one
    interval between instants (default: RK4 in substeps of at most 1e-4 s, dt / m each);
    deploy-test passes the sampled loop's step of one period, which its plant process runs."""
    L = cl.layout
    N = L.N
    # The run ends where the synchronous loop ends: after its whole samples within the horizon.
    t_end = sample_count(Ts, t_end) * Ts
    periods = [network.sample_period(i, Ts) for i in range(N)]
    offsets = [c.offset for c in network.clocks]
    per_agent = [max(0, math.ceil((t_end - offsets[i]) / periods[i] - 1e-9)) for i in range(N)]
    events = sum(per_agent)
    if events > MAX_EVENTS:
        _refuse_events(network, names, per_agent, periods, t_end)
    plant, xi = _plant_substep(law, cl)
    if plant_step is not None:
        plant = plant_step
    s = cl.x0.copy()
    rngs = generators(network)
    out_edges: list[list[Channel]] = [[] for _ in range(N)]
    in_edges: list[list[Channel]] = [[] for _ in range(N)]
    leader_in: list[Channel | None] = [None] * N
    y0_zero = be.reference(0.0)
    for e, rng in zip(network.edges, rngs):
        every = network.send_every(e, Ts)
        if e.sender is None:
            ch = Channel(e, every, rng, y0_zero)
            leader_in[e.receiver] = ch
        else:
            ch = Channel(e, every, rng, s[L.yhat(e.sender)])
            if e.trigger is not None:       # the sender's own C decides, from the initial states held
                ch.trigger = EdgeTrigger(be.mod.library(), f"{law.design.name}_{names[e.sender]}_trigger",
                                         be.mod.real, L.n, e.trigger, s[L.yhat(e.sender)])
            out_edges[e.sender].append(ch)
        in_edges[e.receiver].append(ch)
    # each agent's in-edges in y_nbr order (the graph's neighbour order)
    nbr_channels = []
    for i, a in enumerate(law.agents):
        by_sender = {ch.edge.sender: ch for ch in in_edges[i] if ch.edge.sender is not None}
        nbr_channels.append([by_sender[j] for j in a.neighbors])
    leaders = [c for c in leader_in if c is not None]
    sl_x = [L.x(i) for i in range(N)]
    sl_y = [L.yhat(i) for i in range(N)]
    sl_th = [L.theta_hat(i) for i in range(N)]
    ix_chi = [L.chi(i) for i in range(N)]
    sl_w = [L.w(i) for i in range(N)]       # the family's own states (empty for most)
    y0_input = [bool(law.agents[i].y0_input) for i in range(N)]
    u = np.zeros(N)
    zbar_last = np.zeros(N)                 # each agent's zbar of its last step: the trigger's disagreement
    k_of = [0] * N
    heap = [(offsets[i], i) for i in range(N)]
    heapq.heapify(heap)
    leader_k, t_prev = 0, 0.0
    every = max(1, int(round((grid[1] - grid[0]) / Ts))) if len(grid) > 1 and events > THIN_ABOVE else 1
    # The summary, as the compiled loop takes it: the states' ratios at every sample's start
    # (full rate), |zbar|/rho and |u| as each agent's step computed and applied them, and the
    # law through the whole network at the last row.
    full = FullRate(summarize_rows)
    zf_max, u_peak, cmd_peak = np.zeros(N), np.zeros(N), np.zeros(N)
    # The time each agent's applied u sat at its limit: from each step, u held until its next one.
    sat_time, step_t, at_limit = np.zeros(N), np.zeros(N), np.zeros(N, dtype=bool)
    ts: list[float] = []
    ys: list[np.ndarray] = []
    failure, calls, recorded = None, 0, 0
    last = (0.0, s.copy())
    wall = time.perf_counter()
    tol = 1e-12 * max(1.0, t_end)
    with tqdm(total=events, disable=disabled(quiet), unit="sample", desc=desc or None, leave=False) as bar:
        while heap and failure is None:
            t = heap[0][0]
            if t >= t_end - tol:            # as the synchronous loop: no sample at the horizon itself
                break
            if t > t_prev:
                s[xi] = plant(s[xi], t_prev, u, t - t_prev)
                if not np.all(np.isfinite(s)):
                    bad = int(np.flatnonzero(~np.isfinite(s))[0])
                    i, label = state_label(L, bad)
                    failure = Failure("non-finite state", names[i], t, f"state[{bad}]",
                                      f"non-finite state at t = {t:.6g} s: agent {names[i]}, state[{bad}] ({label})")
                    break
                t_prev = t
            last = (t, s.copy())                 # the row of this instant, before any step
            full.add(t, last[1])
            if recorded % every == 0:
                ts.append(t)
                ys.append(last[1])
            recorded += 1
            due = []
            while heap and heap[0][0] <= t + tol:
                due.append(heapq.heappop(heap)[1])
            due.sort()
            # 1. send: the due agents' filter states at the start of their sample; the leader's
            #    reference on the base clock
            for i in due:
                for ch in out_edges[i]:
                    ch.offer(t, k_of[i], s[sl_y[i]], k_of[i] * periods[i], periods[i], zbar_last[i])
            while leaders and leader_k * Ts <= t + tol:
                y0 = be.reference(leader_k * Ts)
                for ch in leaders:
                    ch.send(leader_k * Ts, leader_k, y0)
                leader_k += 1
            # 2. deliver, 3. read and step
            for ch in (c for i in due for c in in_edges[i]):
                ch.deliver(t)
            new, new_zf = {}, {}
            for i in due:
                tl = k_of[i] * periods[i]
                y_nbr = (np.concatenate([ch.read(t) for ch in nbr_channels[i]]) if nbr_channels[i]
                         else np.zeros(0))
                lead = leader_in[i]
                y0 = lead.read(t) if (y0_input[i] and lead is not None) else (
                    be.reference(tl) if y0_input[i] else None)
                w = s[sl_w[i]]
                res = be.step_agent(i, tl, periods[i], s[sl_x[i]], y_nbr, s[sl_y[i]], s[sl_th[i]], s[ix_chi[i]],
                                    y0, *((w,) if w.size else ()))
                st, ui, yh, th, chi, zf, zt = res[:7]
                calls += 1
                if st != OK:
                    failure = _failure(names[i], int(st), t, zf, zt)
                    break
                new[i] = (ui, yh, th, chi, res[7] if w.size else w, res[-1])
                zbar_last[i] = be.last_zbar(i)
                new_zf[i] = zf
            if failure is not None:
                break
            for i, (ui, yh, th, chi, w, ci) in new.items():
                u[i] = ui
                zf_max[i] = max(zf_max[i], _magnitude(new_zf[i]))
                u_peak[i] = max(u_peak[i], _magnitude(ui))
                cmd_peak[i] = max(cmd_peak[i], _magnitude(ci))
                if at_limit[i]:
                    sat_time[i] += t - step_t[i]
                step_t[i], at_limit[i] = t, ui != ci
                s[sl_y[i]] = yh
                s[sl_th[i]] = th
                s[ix_chi[i]] = chi
                s[sl_w[i]] = w
                k_of[i] += 1
                heapq.heappush(heap, (offsets[i] + k_of[i] * periods[i], i))
            bar.update(len(due))
    if failure is None:
        if t_prev < t_end - tol:
            s[xi] = plant(s[xi], t_prev, u, t_end - t_prev)
        t_prev = t_end
        last = (t_end, s.copy())
        full.add(*last)
        ts.append(t_end)
        ys.append(last[1])
    elif not ts or ts[-1] < last[0]:
        ts.append(last[0])                       # the failing sample's row, for the plots
        ys.append(last[1])
    stats = SolverStats(method=f"networked sampled Ts={Ts:g} (C step + RK4 plant, seed {network.seed})",
                        nfev=calls, njev=0, nlu=0, steps=calls, wall_time=time.perf_counter() - wall)
    t_arr = np.array(ts)
    rows = full.flush()
    at_last = summarize_rows(np.array([last[0]]), last[1][None, :])
    sat_time += np.where(at_limit, max(last[0], 0.0) - step_t, 0.0)     # the last held u, to the run's end
    summary = tuple(replace(r, zbar_over_rho=max(float(z), f.zbar_over_rho), peak_u=max(float(m), f.peak_u),
                            peak_u_command=max(float(c), f.peak_u_command), u_saturated_time=float(st))
                    for r, f, z, m, c, st in zip(rows, at_last, zf_max, u_peak, cmd_peak, sat_time))
    run = Run(t=t_arr, y=np.array(ys), on_grid=np.ones(len(t_arr), dtype=bool), stats=stats, failure=failure,
              summary=summary)
    edges = [{**asdict(ch.stats(names)), **ch.trigger_stats()} for i in range(N) for ch in in_edges[i]]
    return run, {"seed": network.seed, "edges": edges}
