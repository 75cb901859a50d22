"""Every plotted and summarised signal of a run, from the backend's law, and the per-agent summary."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from synth.analysis.bounds import Bounds
from synth.law.backstepping import DerivedLaw
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.closed_loop import ClosedLoop
from synth.simulate.records import AgentSummary
from synth.simulate.rhs import BackendRhs, NetworkRhs
from synth.spec import expr as ex
from synth.spec.model import Design
from synth.status import OK


def _leader(design: Design) -> ca.Function:
    t = ca.SX.sym("t")
    return ca.Function("y0", [t], [ex.to_casadi(design.y0, {"t": t})])


# long: one branch per backend kind (given signals, casadi map, network call, network, per-agent calls)
def trajectory_signals(design: Design, law: DerivedLaw, cl: ClosedLoop, bounds: Bounds,
                       t: np.ndarray, y: np.ndarray, backend: LawBackend | None,
                       law_signals: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Every plotted and summarised signal at the given times, from the backend's law (or from
    ``law_signals``, the law's outputs at those rows when the integrator has them already).

    ``u`` is what the C applied: the law's command ``u_command`` saturated to the agent's
    u_max, and 0 where the law's status is not OK (the C withdraws u then); ``u_command`` is the
    command before the limit, 0 there too. Both are finite wherever the C promised a status."""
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
    ucmd = None
    if law_signals is not None:
        nu, zbar, zf, u, ubar, chi_dot, zt = (law_signals[k] for k in ("nu", "zbar", "zeta_filter", "u", "ubar",
                                                                       "chi_dot", "zeta_track"))
        ucmd = law_signals.get("u_command")
    elif backend is None:
        with np.errstate(all="ignore"):
            nu, zbar, zf, u, ubar, chi_dot, zt, ucmd, ok = (np.asarray(v).T for v in cl.signals.map(T)(t, y.T))
        u, ucmd = np.where(ok > 0, u, 0.0), np.where(ok > 0, ucmd, 0.0)
    elif hasattr(backend, "network_call"):
        fast = NetworkRhs(cl, law, backend.network_call())
        c = fast.net
        nu, zbar, zf, u, ubar, chi_dot, zt = (np.full((T, N), np.nan) for _ in range(7))
        ucmd = np.zeros((T, N))
        for k in range(T):
            fast.eval_law(float(t[k]), y[k])
            bad = c.status != OK
            f, o = c.filt, c.ctrl
            zbar[k], zf[k] = f["zbar"], f["zeta_filter"]
            # a law without a Nussbaum gain has no chi_dot: it stays 0 (chi is constant)
            cd = o["chi_dot"] if "chi_dot" in (o.dtype.names or ()) else np.zeros(N)
            for arr, v in ((nu, f["nu"]), (ubar, o["ubar"]), (chi_dot, cd), (zt, o["zeta_track"])):
                arr[k] = np.where(bad, np.nan, v)
            u[k] = o["u"]                   # the C's: 0 on a non-OK status
            ucmd[k] = o["u_command"] if "u_command" in (o.dtype.names or ()) else o["u"]
    elif hasattr(backend, "network"):
        net = BackendRhs(cl, law, backend)
        nu, zbar, zf, u, ubar, chi_dot, zt = (np.full((T, N), np.nan) for _ in range(7))
        ucmd = np.zeros((T, N))
        for k in range(T):
            _first, r = net.law_network(float(t[k]), y[k])
            bad = r.status != OK
            for arr, v in ((nu, r.nu), (zbar, r.zbar), (zf, r.zeta_filter), (ubar, r.ubar),
                           (chi_dot, r.chi_dot), (zt, r.zeta_track)):
                arr[k] = np.where(bad, np.nan, v) if arr is not zbar and arr is not zf else v
            u[k] = np.where(bad, 0.0, r.u)
            ucmd[k] = np.where(bad, 0.0, getattr(r, "u_command", r.u))
    else:
        nu, zbar, zf, u, ubar, chi_dot, zt = (np.full((T, N), np.nan) for _ in range(7))
        u, ucmd = np.zeros((T, N)), np.zeros((T, N))        # 0 where the law failed, as the C applies
        nbr = [np.concatenate([np.arange(L.yhat(j).start, L.yhat(j).stop) for j in a.neighbors])
               if a.neighbors else np.zeros(0, dtype=int) for a in law.agents]
        for k in range(T):
            s = y[k]
            for i in range(N):
                v, zb, f, st = backend.filter(i, t[k], s[L.yhat(i)], s[nbr[i]])
                nu[k, i], zbar[k, i], zf[k, i] = v, zb, f
                if st != OK:
                    continue
                w = (s[L.w(i)],) if law.agents[i].nw else ()
                c = backend.control(i, t[k], s[L.x(i)], s[L.yhat(i)], s[L.theta_hat(i)], s[L.chi(i)], v, *w)
                ubar[k, i], chi_dot[k, i], zt[k, i] = c.ubar, c.chi_dot, c.zeta_track
                if c.status == OK:
                    u[k, i] = c.u
                    u_c = getattr(c, "u_command", None)
                    ucmd[k, i] = c.u if u_c is None else u_c
    return {
        "x": x, "yhat_d": yh, "yhat": yh[:, :, 0], "y0": y0,
        "zbar": zbar, "zeta_filter": zf, "delta": yh[:, :, 0] - y0[:, None], "nu": nu,
        "eps": x[:, :, 0] - yh[:, :, 0], "zeta_track": zt, "e": x[:, :, 0] - y0[:, None],
        "chi": chi, "thhat": th, "u": u, "u_command": u if ucmd is None else ucmd, "ubar": ubar, "chi_dot": chi_dot,
        "rho": bounds.rho(t), "beta1": bounds.beta1(t), "beta2": bounds.beta2(t), "beta": bounds.beta(t),
        **({"w": np.stack([y[:, L.w(i)] for i in range(N)], axis=1)} if L.nw else {}),
    }


def saturated_time(t: np.ndarray, u: np.ndarray, u_command: np.ndarray) -> float:
    """Seconds of ``t`` during which u sat at the actuator limit: each row's u held until the
    next row (zero-order hold: exact for a sampled loop, whose rows are its samples; a left
    Riemann sum over a continuous run's rows). A row is at the limit when the limit clipped the
    law's command there (u != u_command); a non-OK row (both 0) is not."""
    t = np.asarray(t, dtype=float)
    if len(t) < 2:
        return 0.0
    at = np.asarray(u)[:-1] != np.asarray(u_command)[:-1]
    return float(np.sum(np.diff(t)[at]))


def summarize(names, sig: dict[str, np.ndarray], t: np.ndarray | None = None) -> tuple[AgentSummary, ...]:
    """Each agent's summary of the rows in ``sig``; ``t`` (the rows' times) gives the time u sat at
    its limit (:func:`saturated_time`; 0 without ``t``). ``u_saturated_fraction`` is set over the
    rows' span here; :func:`with_saturation` sets it over a whole run whose summary was merged."""
    def peak(a):
        a = np.abs(a)
        return float(np.max(np.where(np.isfinite(a), a, np.inf))) if a.size else 0.0

    ucmd = sig.get("u_command", sig["u"])
    span = float(t[-1] - t[0]) if t is not None and len(t) > 1 else 0.0

    sat = [saturated_time(t, sig["u"][:, i], ucmd[:, i]) if t is not None else 0.0 for i in range(len(names))]
    out = []
    for i, nm in enumerate(names):
        out.append(AgentSummary(
            agent=nm,
            zbar_over_rho=peak(sig["zbar"][:, i] / sig["rho"]),
            delta_over_beta1=peak(sig["delta"][:, i] / sig["beta1"]),
            eps_over_beta2=peak(sig["eps"][:, i] / sig["beta2"]),
            e_over_beta=peak(sig["e"][:, i] / sig["beta"]),
            peak_u=peak(sig["u"][:, i]), peak_chi=peak(sig["chi"][:, i]),
            final_e=float(abs(sig["e"][-1, i])), peak_u_command=peak(ucmd[:, i]),
            u_saturated_time=sat[i], u_saturated_fraction=sat[i] / span if span > 0 else 0.0))
    return tuple(out)


def with_saturation(summary: tuple[AgentSummary, ...], t: np.ndarray) -> tuple[AgentSummary, ...]:
    """``summary`` with ``u_saturated_fraction`` = ``u_saturated_time`` over the time the run
    covered (``t[-1] - t[0]`` of its record; 0 for a run of no length)."""
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    return tuple(replace(a, u_saturated_fraction=min(1.0, a.u_saturated_time / span) if span > 0 else 0.0)
                 for a in summary)


# The console's chattering warning (synth simulate's "chatter" column, format_result): u changes
# sign more than CHATTER_SIGN_CHANGES times per second over the last quarter of the record. A
# smooth u that follows the paper's leader sin(t) changes sign about 1/pi = 0.32 times a second;
# 5 per second is well above any tracking motion of a leader slower than about 15 rad/s.
CHATTER_SIGN_CHANGES = 5.0


def chattering(t: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """The chattering measure of one agent's u over a stored record (times ``t``, values ``u``).

    Returns ``(total variation per second, sign changes per second over the last quarter)``:
    ``sum |u[k+1] - u[k]| / (t[-1] - t[0])``, and the number of sign changes of u (zeros skipped)
    among the rows with ``t >= t[0] + 3/4 (t[-1] - t[0])``, divided by that quarter's length.
    Rows where u is not finite (the law failed there) are left out. Both are measured on the
    rows given: on a record thinned to an output grid they see only that grid, so a chatter
    faster than the grid is missed (or aliased), never invented. NaN for a record shorter than
    two rows or of zero length in time.
    """
    t, u = np.asarray(t, dtype=float), np.asarray(u, dtype=float)
    keep = np.isfinite(u)
    t, u = t[keep], u[keep]
    if len(t) < 2 or not t[-1] > t[0]:
        return float("nan"), float("nan")
    span = float(t[-1] - t[0])
    tv = float(np.sum(np.abs(np.diff(u)))) / span
    tail = u[t >= t[0] + 0.75 * span]
    sg = np.sign(tail)
    sg = sg[sg != 0]
    changes = int(np.count_nonzero(sg[1:] != sg[:-1])) if len(sg) > 1 else 0
    return tv, changes / (0.25 * span)


def with_chattering(summary: tuple[AgentSummary, ...], t: np.ndarray, u: np.ndarray) -> tuple[AgentSummary, ...]:
    """``summary`` with each agent's chattering measure taken on the stored record (``u``: (T, N)).

    Every kind of run (continuous, sampled in Python or compiled, networked) goes through here
    with its stored record, so the measure means the same thing whatever loop made the run."""
    out = []
    for i, a in enumerate(summary):
        tv, sc = chattering(t, u[:, i])
        out.append(replace(a, u_total_variation=tv, u_sign_changes=sc))
    return tuple(out)
