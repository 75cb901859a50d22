"""The saturation strategies on a derived tracking law (the why and the certificates:
:mod:`synth.families.saturation`).

:func:`saturate` takes the unsaturated law of :func:`synth.law.backstepping.tracking_law`, whose
``u`` is the designed command v (N(chi) ubar, or -ubar/b) and whose ``chi_dot`` is L ubar
(L = e_n, mu e_1 at n = 1), and returns the law that respects |u| <= u_max:

* ``smooth``: u = u_max tanh(v / u_max), the rest unchanged.
* ``auxiliary``: u = s v with s = min(1, u_max/|v|), q = s ubar, chi' = L q, and every output
  re-written on the reference yhat + lambda_1: yhat^(j) -> yhat^(j) + e_1^T A^j lambda (j < n),
  nu -> nu + e_1^T A^n lambda, with the states lambda = w and w' = A lambda + e_n (ubar - q),
  A = -c_lambda I + the upper shift. Started at lambda = 0.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca

from synth.law.records import TrackingLaw


def chain_offsets(lam: ca.SX, c_lambda: float) -> list:
    """e_1^T A^j lambda for j = 0..n: the reference offset lambda_1 and its first n derivatives
    without the input (which enters the n-th only)."""
    n = lam.numel()
    A = ca.DM.zeros(n, n)
    for k in range(n):
        A[k, k] = -c_lambda
        if k + 1 < n:
            A[k, k + 1] = 1.0
    row = ca.DM.zeros(1, n)
    row[0, 0] = 1.0
    out = []
    for _ in range(n + 1):
        out.append(ca.mtimes(row, lam))
        row = ca.mtimes(row, A)
    return out


def _chain_rate(lam: ca.SX, c_lambda: float, deficit: ca.SX) -> ca.SX:
    n = lam.numel()
    return ca.vertcat(*[-c_lambda * lam[k] + (lam[k + 1] if k + 1 < n else deficit) for k in range(n)])


def saturate(law: TrackingLaw, saturation: str, u_max: float, c_lambda: float = 2.0, *,
             nussbaum: bool = True) -> TrackingLaw:
    """``law`` under ``saturation`` (``auxiliary`` or ``smooth``; "" returns it unchanged);
    ``nussbaum``: the law's channel is the Nussbaum gain (chi' = L q), else a known gain (no chi)."""
    if not saturation:
        return law
    v, ubar = law.u, law.ubar
    if saturation == "smooth":
        return replace(law, u=u_max * ca.tanh(v / u_max))
    if saturation != "auxiliary":
        raise ValueError(f"unknown saturation strategy {saturation!r}")
    s = law.sym
    n = s.x.numel()
    last = law.mu * law.e[0] if n == 1 else law.e[-1]
    # The clamp as a factor, u = s v: s = u_max / max(|v|, u_max), which is 1 inside the limit
    # (u_max / u_max, exactly) and u_max / |v| outside, never a division by 0 (CasADi's if_else
    # computes both branches: u_max / |v| at v = 0 was an infinity, discarded, that Frama-C Eva
    # rightly flagged; docs/reliability.md).
    scale = u_max / ca.fmax(ca.fabs(v), u_max)
    q = scale * ubar
    chi_dot = last * q if nussbaum else ca.SX(0)
    lam = ca.SX.sym("lambda", n)
    w_dot = _chain_rate(lam, c_lambda, ubar - q)
    offs = chain_offsets(lam, c_lambda)
    old = ca.vertcat(s.yhat, s.nu)
    new = ca.vertcat(s.yhat + ca.vertcat(*offs[:n]), s.nu + offs[n])
    d = s.theta_hat.numel()
    flat = ([law.zeta, law.mu, ubar, scale * v, chi_dot, w_dot, law.theta_hat_dot] + list(law.e)
            + list(law.alpha) + list(law.omega) + list(law.tau))
    flat = ca.substitute(flat, [old], [new])
    zeta, mu, ubar_s, u, chi_s, w_dot_s, thd = flat[:7]
    rest = flat[7:]
    e, rest = rest[:n], rest[n:]
    alpha, rest = rest[:len(law.alpha)], rest[len(law.alpha):]
    omega, tau = rest[:len(law.omega)], rest[len(law.omega):]
    assert thd.numel() == d
    return replace(law, sym=replace(s, w=lam), zeta=zeta, mu=mu, e=e, alpha=alpha, omega=omega, tau=tau,
                   ubar=ubar_s, u=u, chi_dot=chi_s, theta_hat_dot=thd, w_dot=w_dot_s, w0=ca.SX.zeros(n, 1))

