"""Every plotted and summarised signal of a run, from the backend's law, and the per-agent summary."""

from __future__ import annotations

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


def trajectory_signals(design: Design, law: DerivedLaw, cl: ClosedLoop, bounds: Bounds,
                       t: np.ndarray, y: np.ndarray, backend: LawBackend | None,
                       law_signals: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Every plotted and summarised signal at the given times, from the backend's law (or from
    ``law_signals``, the law's outputs at those rows when the integrator has them already)."""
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
    if law_signals is not None:
        nu, zbar, zf, u, ubar, chi_dot, zt = (law_signals[k] for k in ("nu", "zbar", "zeta_filter", "u", "ubar",
                                                                       "chi_dot", "zeta_track"))
    elif backend is None:
        nu, zbar, zf, u, ubar, chi_dot, zt = (np.asarray(v).T for v in cl.signals.map(T)(t, y.T))
    elif hasattr(backend, "network_call"):
        fast = NetworkRhs(cl, law, backend.network_call())
        c = fast.net
        nu, zbar, zf, u, ubar, chi_dot, zt = (np.full((T, N), np.nan) for _ in range(7))
        for k in range(T):
            fast.eval_law(float(t[k]), y[k])
            bad = c.status != OK
            f, o = c.filt, c.ctrl
            zbar[k], zf[k] = f["zbar"], f["zeta_filter"]
            # a law without a Nussbaum gain has no chi_dot: it stays 0 (chi is constant)
            cd = o["chi_dot"] if "chi_dot" in (o.dtype.names or ()) else np.zeros(N)
            for arr, v in ((nu, f["nu"]), (u, o["u"]), (ubar, o["ubar"]), (chi_dot, cd),
                           (zt, o["zeta_track"])):
                arr[k] = np.where(bad, np.nan, v)
    elif hasattr(backend, "network"):
        net = BackendRhs(cl, law, backend)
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
