"""The command-filtered law (Farrell, Polycarpou, Sharma and Dong 2009) in SymPy, written from the
paper's error dynamics and not from :mod:`synth.law.command_filtered`: for the cross-check of
:mod:`synth.law.sympy_law` (n <= 3).

Step by step: ztilde_k = x_k - x_k^c, with x_1^c = yhat and xdot_1^c its derivative; the
compensated error v_k = ztilde_k - xi_k (xi_n = 0); the raw virtual control makes
ztilde_k' = -c_k ztilde_k + theta_tilde^T phi_k + ztilde_{k+1} - v_{k-1} + (x_{k+1}^c - alpha_k^0),
so alpha_k^0 = xdot_k^c - c_k ztilde_k - v_{k-1} - thhat^T phi_k; the filter is
x_c'' = omega_n^2 (alpha^0 - x_c) - 2 zeta omega_n x_c' and the compensator takes the filter's
error, xi_k' = -c_k xi_k + xi_{k+1} + (x_{k+1}^c - alpha_k^0).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from synth.law.sympy_common import SympySymbols, dot, number, phi_exprs
from synth.spec import expr as ex
from synth.spec.model import Agent, Design


@dataclass(frozen=True)
class CommandFiltered:
    """The pieces the SymPy law needs: the state symbols w, the compensated errors v, the raw
    virtual controls (alpha_1^0..alpha_{n-1}^0, then -ubar), ubar, sum_k phi_k v_k and w'."""
    w: tuple[sp.Symbol, ...]
    v: tuple[sp.Expr, ...]
    alpha: tuple[sp.Expr, ...]
    ubar: sp.Expr
    tau: tuple[sp.Expr, ...]
    w_dot: tuple[sp.Expr, ...]
    u: sp.Expr | None = None        # the limited u (saturation: auxiliary), else None: -ubar / b


def command_filtered_sympy(design: Design, agent: Agent, s: SympySymbols) -> CommandFiltered:
    n, d = design.n, agent.d
    params = dict(design.law_params)
    wn, zeta = number(params["omega_n"]), number(params["zeta"])
    limited = design.law_saturation == "auxiliary"
    count = 3 * (n - 1) + (1 if limited else 0)
    w: tuple[sp.Symbol, ...] = tuple(sp.symbols(f"w_0:{count}")) if count else ()
    phi = phi_exprs(agent, s)
    c = [number(v) for v in agent.c]
    # (x_c, xdot_c) of step k + 1 and xi_k, from the state w
    commands = [(s.yhat[0], s.yhat[1] if n > 1 else s.nu)] + [(w[3 * k], w[3 * k + 1]) for k in range(n - 1)]
    xis: list[sp.Expr] = [w[3 * k + 2] for k in range(n - 1)]
    xis.append(w[count - 1] if limited else sp.Integer(0))
    v: list[sp.Expr] = []
    alpha: list[sp.Expr] = []
    previous: sp.Expr = sp.Integer(0)
    for k in range(n):
        ztilde = s.x[k] - commands[k][0]
        alpha.append(commands[k][1] - c[k] * ztilde - previous - dot(s.theta_hat, phi[k]))
        previous = ztilde - xis[k]
        v.append(previous)
    tau = tuple(sp.Add(*[phi[k][j] * v[k] for k in range(n)]) for j in range(d))
    w_dot: list[sp.Expr] = []
    for k in range(n - 1):
        xc, xcd = commands[k + 1]
        w_dot += [xcd, wn ** 2 * (alpha[k] - xc) - 2 * zeta * wn * xcd, -c[k] * xis[k] + xis[k + 1] + (xc - alpha[k])]
    u = None
    if limited:
        # Farrell et al.'s magnitude limit: u = sat(u0), u0 = -ubar / b, xi_n' = -c_n xi_n + b (u - u0)
        assert design.u_max is not None and agent.gain is not None
        b = ex.to_sympy(agent.gain, {**{f"x{k + 1}": s.x[k] for k in range(n)}, "t": s.t})
        U = number(agent.u_max if agent.u_max is not None else design.u_max)
        u0 = alpha[-1] / b
        u = sp.Piecewise((U, u0 > U), (-U, u0 < -U), (u0, True))
        w_dot.append(-c[n - 1] * xis[n - 1] + b * (u - u0))
    return CommandFiltered(w=tuple(w), v=tuple(v), alpha=tuple(alpha), ubar=-alpha[-1], tau=tau, w_dot=tuple(w_dot),
                           u=u)
