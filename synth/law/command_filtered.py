"""Command-filtered backstepping (Farrell, Polycarpou, Sharma and Dong, IEEE TAC 2009), tracking yhat.

x_1^c = yhat with xdot_1^c = yhat' (yhat^(1), or nu at n = 1). For each step k = 1..n-1 the raw
virtual control alpha_k^0 = -c_k ztilde_k - thhat^T phi_k + xdot_k^c - v_{k-1} passes a second-order
command filter whose states x_{k+1}^c and xdot_{k+1}^c are the next step's command and its
derivative: no partial derivative of alpha is ever taken, so the law grows linearly in n. The
compensating signals xi_k' = -c_k xi_k + xi_{k+1} + (x_{k+1}^c - alpha_k^0) (xi_n = 0, no input
limit) remove the filters' error from the compensated errors v_k = ztilde_k - xi_k, which drive
the update law thhat' = Gamma sum_k phi_k v_k; u = (-c_n ztilde_n - thhat^T phi_n + xdot_n^c
- v_{n-1}) / b_i. The certificate is in :mod:`synth.families.command_filtered`.

The filters and compensators are controller states: w stacks, step by step, (x_{k+1}^c,
xdot_{k+1}^c, xi_k) (``Family.step_states``) and the law returns w_dot.
"""

from __future__ import annotations

from collections.abc import Iterable

import casadi as ca

from synth.law.records import Symbols, TrackingLaw
from synth.law.strategies import KNOWN_GAIN
from synth.spec import expr as ex

PER_STEP = 3        # x_{k+1}^c, xdot_{k+1}^c, xi_k


def command_filtered_law(n: int, d: int, phi: Iterable[Iterable[ex.Expr]], c: tuple[float, ...],
                         gamma: tuple[tuple[float, ...], ...], gain: ex.Expr | None,
                         omega_n: float, zeta: float, u_max: float | None = None) -> TrackingLaw:
    """The law of one agent as SX; ``e`` holds the compensated errors v_1..v_n, ``alpha`` the
    raw virtual controls alpha_1^0..alpha_{n-1}^0, ``w0`` the filters started at alpha_k^0 at
    rest with xi = 0 (step by step: alpha_k^0 reads only the states of steps before k).

    ``u_max`` (``saturation: auxiliary``): u = sat(u^0), and the last compensator is a state,
    xi_n' = -c_n xi_n + b (u - u^0), stored last in w (Farrell et al. 2009, magnitude limit)."""
    limited = u_max is not None
    nw = PER_STEP * (n - 1) + (1 if limited else 0)
    sym = Symbols(x=ca.SX.sym("x", n), yhat=ca.SX.sym("yhat", n), nu=ca.SX.sym("nu"),
                  beta=ca.SX.sym("beta", n + 1), theta_hat=ca.SX.sym("theta_hat", d), chi=ca.SX.sym("chi"),
                  t=ca.SX.sym("t"), w=ca.SX.sym("w", nw))
    x, th, w = sym.x, sym.theta_hat, sym.w
    env = {f"x{k + 1}": x[k] for k in range(n)}
    phis = [ca.vertcat(*[ex.to_casadi(p, env) for p in row]) for row in phi]
    if gain is None:
        raise ValueError("the command-filtered law needs the agent's gain")
    xc = [sym.yhat[0]] + [w[PER_STEP * k] for k in range(n - 1)]
    xcd = [sym.yhat[1] if n > 1 else sym.nu] + [w[PER_STEP * k + 1] for k in range(n - 1)]
    xi = [w[PER_STEP * k + 2] for k in range(n - 1)] + [w[nw - 1] if limited else ca.SX(0)]
    v, alpha, zt = [], [], []
    for k in range(n):
        zt.append(x[k] - xc[k])
        v.append(zt[k] - xi[k])
        # at k = n - 1 this is -ubar: the control before the known gain
        alpha.append(-c[k] * zt[k] - ca.dot(th, phis[k]) + xcd[k] - (v[k - 1] if k else 0))
    ubar = -alpha[-1]
    b = ex.to_casadi(gain, {**env, "t": sym.t})
    u, _ = KNOWN_GAIN.close(ubar, v[-1], sym.chi, ex.Num(0.0), b)
    w_dot = []
    for k in range(n - 1):
        w_dot += [xcd[k + 1], omega_n ** 2 * (alpha[k] - xc[k + 1]) - 2 * zeta * omega_n * xcd[k + 1],
                  -c[k] * xi[k] + xi[k + 1] + (xc[k + 1] - alpha[k])]
    if u_max is not None:
        # the clamp by comparisons, not fmin/fmax: a NaN u^0 (the gain's guard) must stay NaN
        u0, u = u, ca.if_else(u > u_max, u_max, ca.if_else(u < -u_max, -u_max, u))
        w_dot.append(-c[n - 1] * xi[n - 1] + b * (u - u0))
    tau = phis[0] * v[0]
    for k in range(1, n):
        tau = tau + phis[k] * v[k]
    w0 = ca.SX.zeros(nw, 1)
    for k in range(n - 1):
        w0[PER_STEP * k] = ca.substitute(alpha[k], w, w0)     # xi_n (limited) starts at 0 too
    return TrackingLaw(sym=sym, zeta=ca.SX(0), mu=ca.SX(1), e=v, alpha=alpha[:-1], omega=phis, tau=[tau],
                       ubar=ubar, u=u, chi_dot=ca.SX(0), theta_hat_dot=ca.mtimes(ca.DM(gamma), tau),
                       w_dot=ca.vertcat(*w_dot) if w_dot else ca.SX(0, 1), w0=w0)
