"""An independent SymPy derivation of the law, for cross-checks and for the report (n <= 3).

This module re-derives, from docs/paper-corrections.md and without reusing :mod:`synth.derive`,
the filter input and the tracking law of every agent (paper, eqs. 3-7 and Table I with
its misprints corrected):

* filter: ``z^(m) = sum_j a_ij (yhat_i^(m) - yhat_j^(m)) + b_i (yhat_i^(m) - y0^(m))``,
  ``zbar = sum_k C(n-1,k) lambda^k z^(n-1-k)``, ``zeta_f = zbar/rho``,
  ``nu = -(c_i/rho)(1 - zeta_f^2) ln((1+zeta_f)/(1-zeta_f))``;
* tracking: ``zeta = (x_1 - yhat)/beta``, ``e_1 = ln((1+zeta)/(1-zeta))``,
  ``mu = 2/(beta (1-zeta^2))``, the virtual controls ``alpha_k``, the regressors
  ``omega_k``, the tuning functions ``tau_k``, ``ubar``, ``u = N(chi) ubar``,
  ``chi' = e_n ubar`` (``mu e_1 ubar`` for n = 1) and ``thhat' = Gamma tau_n``.

Two derivations live here. :func:`derive_sympy` builds every quantity as one explicit
expression and takes each partial derivative with ``sympy.diff`` (one call per variable,
the naive way: fine for n <= 3, hopeless beyond). :func:`structured_law` keeps the
intermediate quantities (zeta, mu, e_k, omega_k, tau_k and the partials of alpha_{k-1})
as named symbols and applies the chain rule by hand; it is what the report prints, and
:func:`expand_structured` turns it back into explicit expressions so tests can hold the
two against each other. Expressions come from the spec's IR through
:func:`synth.expr.to_sympy`; no spec string is ever sympified.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from math import comb

import numpy as np
import sympy as sp

from synth import families
from synth.law.sympy_command_filtered import command_filtered_sympy
from synth.law.sympy_common import (
    MAX_SYMPY_ORDER,
    SympyOrderError,
    SympySymbols,
    check_order,
    dot,
    make_symbols,
    matvec,
    number,
    performance_t,
    phi_exprs,
)
from synth.law.sympy_saturation import on_reference, saturate_sympy
from synth.law.sympy_structured import Definition, StructuredLaw, base_latex_names, expand_structured, structured_law
from synth.spec import expr as ex
from synth.spec.model import Agent, Design

# The known gain's guard, the same numbers as synth.law.strategies (a test holds them equal).
GAIN_MIN = 1e-6
GAIN_MAX = 1e38         # finite in float too (the literal is printed in the C)

__all__ = [
    "MAX_SYMPY_ORDER", "Definition", "RawTracking", "StructuredLaw", "SympyAgentLaw", "SympyOrderError",
    "SympySymbols", "base_latex_names", "derive_sympy", "derive_sympy_agent", "expand_structured",
    "filter_law", "make_symbols", "number", "performance_t", "structured_law",
]


# ----------------------------------------------------------------------------- records

@dataclass(frozen=True)
class SympyAgentLaw:
    """One agent's law as SymPy expressions, with numeric evaluators.

    Every tracking field is a function of t, x, yhat, theta_hat, chi and nu (beta_2 and its
    derivatives substituted in closed form); ``raw`` holds the same quantities with
    beta^(0..n) as the symbols ``symbols.beta``. The filter fields are functions of t,
    yhat and the neighbours' states. Vector quantities are tuples (theta_hat_dot: d;
    omega[k], tau[k]: d each).
    """
    index: int
    name: str
    n: int
    d: int
    neighbors: tuple[int, ...]
    weights: tuple[float, ...]
    b: float
    c: tuple[float, ...]
    gamma: tuple[tuple[float, ...], ...]
    symbols: SympySymbols
    # filter
    rho: sp.Expr
    y0: tuple[sp.Expr, ...]            # y0^(m)(t), m = 0..n-1 (empty for unpinned agents)
    z: tuple[sp.Expr, ...]
    nu: sp.Expr
    zbar: sp.Expr
    zeta_filter: sp.Expr
    # tracking, in t
    beta_t: tuple[sp.Expr, ...]        # beta_2^(j)(t), j = 0..n
    zeta_track: sp.Expr
    mu: sp.Expr
    e: tuple[sp.Expr, ...]
    alpha: tuple[sp.Expr, ...]         # alpha_1..alpha_{n-1}
    omega: tuple[tuple[sp.Expr, ...], ...]
    tau: tuple[tuple[sp.Expr, ...], ...]
    ubar: sp.Expr
    u: sp.Expr
    chi_dot: sp.Expr
    theta_hat_dot: tuple[sp.Expr, ...]
    nussbaum: sp.Expr
    raw: RawTracking
    _filter_fn: Callable = field(repr=False, compare=False)
    _control_fn: Callable = field(repr=False, compare=False)
    _filter_y0_fn: Callable = field(repr=False, compare=False)
    w_dot: tuple[sp.Expr, ...] = ()        # a law with extra states (command-filtered): w'

    def filter_y0(self, t: float, y0: Sequence[float], yhat: Sequence[float],
                  y_nbr: Sequence[float]) -> tuple[float, float, float]:
        """:meth:`filter` with the reference given: y0 = (y0, ..., y0^(n)) at t (y0^(n) unused)."""
        yr = np.asarray(y0, dtype=float).reshape(self.n + 1)[:self.n]
        yh = np.asarray(yhat, dtype=float).reshape(self.n)
        yn = np.asarray(y_nbr, dtype=float).reshape(len(self.neighbors) * self.n)
        return self._filter_y0_fn(float(t), *yr, *yh, *yn)

    def filter(self, t: float, yhat: Sequence[float], y_nbr: Sequence[float]) -> tuple[float, float, float]:
        """(nu, zbar, zeta_filter) at one point; y_nbr stacks the in-neighbours' filter
        states in ``neighbors`` order, as synth.derive's filter does. Outside the funnel
        (|zeta_filter| >= 1) nu is NaN, like the CasADi Function."""
        yh = np.asarray(yhat, dtype=float).reshape(self.n)
        yn = np.asarray(y_nbr, dtype=float).reshape(len(self.neighbors) * self.n)
        return self._filter_fn(float(t), *yh, *yn)

    def control(self, t: float, x: Sequence[float], yhat: Sequence[float], theta_hat: Sequence[float],
                chi: float, nu: float, *w: Sequence[float]):
        """(u, ubar, chi_dot, theta_hat_dot[d], e[n], alpha[n-1], zeta_track) at one point.

        Mirrors synth.derive's ``control`` Function; outside the funnel (|zeta_track| >= 1)
        every output but zeta_track is NaN.
        """
        args = [float(t), *np.asarray(x, dtype=float).reshape(self.n),
                *np.asarray(yhat, dtype=float).reshape(self.n),
                *np.asarray(theta_hat, dtype=float).reshape(self.d), float(chi), float(nu),
                *(float(v) for ws in w for v in ws)]
        return self._control_fn(*args)


@dataclass(frozen=True)
class RawTracking:
    """The tracking law with beta^(0..n) as independent symbols (the paper's view)."""
    zeta: sp.Expr
    mu: sp.Expr
    e: tuple[sp.Expr, ...]
    alpha: tuple[sp.Expr, ...]          # alpha_1..alpha_n (alpha_n = -ubar - nu)
    omega: tuple[tuple[sp.Expr, ...], ...]
    tau: tuple[tuple[sp.Expr, ...], ...]
    ubar: sp.Expr



# ----------------------------------------------------------------------------- explicit derivation

def _raw_tracking(agent: Agent, n: int, s: SympySymbols, transform: str = "ppc") -> RawTracking:
    """Table I (corrected), one explicit expression per quantity, partials by sympy.diff.

    ``transform`` is the family's first-error transform: ``ppc`` (the paper's funnel) or
    ``identity`` (e_1 = x_1 - yhat, mu = 1, no drift; zeta is then 0: no funnel)."""
    phi = phi_exprs(agent, s)
    c = [number(v) for v in agent.c]
    G = [[number(v) for v in row] for row in agent.gamma]
    x, yh, beta, th = s.x, s.yhat, s.beta, s.theta_hat

    if transform == "identity":
        zeta: sp.Expr = sp.Integer(0)
        e = [x[0] - yh[0]]
        mu: sp.Expr = sp.Integer(1)
        drift: sp.Expr = sp.Integer(0)
    else:
        zeta = (x[0] - yh[0]) / beta[0]
        e = [sp.log((1 + zeta) / (1 - zeta))]
        mu = 2 / (beta[0] * (1 - zeta ** 2))
        drift = zeta * beta[1]
    alpha = [-c[0] * e[0] / mu - dot(th, phi[0]) + drift]
    omega = [tuple(phi[0])]
    tau = [tuple(mu * e[0] * p for p in phi[0])]
    dalpha_dth: list[list[sp.Expr]] = []      # d alpha_j / d thhat, j = 1, 2, ...
    ubar = None
    for k in range(2, n + 1):
        a = alpha[k - 2]                                  # alpha_{k-1}
        da_dx = [sp.diff(a, x[j]) for j in range(k - 1)]  # j = 1..k-1 (0-based)
        da_dy = [sp.diff(a, yh[j]) for j in range(k - 1)]  # yhat^(0..k-2)
        da_db = [sp.diff(a, beta[j]) for j in range(k)]    # beta^(0..k-1)
        da_dth = [sp.diff(a, v) for v in th]
        dalpha_dth.append(da_dth)
        e_k = x[k - 1] - a - yh[k - 1]
        om = [phi[k - 1][l] - sp.Add(*[da_dx[j] * phi[j][l] for j in range(k - 1)]) for l in range(agent.d)]
        tau_k = [tau[-1][l] + om[l] * e_k for l in range(agent.d)]
        known = (dot(da_dx, x[1:k]) + dot(da_dy, yh[1:k]) + dot(da_db, beta[1:k + 1]))
        couple = mu * e[0] if k == 2 else e[k - 2]
        G_om = matvec(G, om)
        cross = sp.Add(*[dot(dalpha_dth[j - 2], G_om) * e_j
                         for j, e_j in zip(range(2, k), e[1:k - 1])])
        adapt = dot(da_dth, matvec(G, tau_k))
        e.append(e_k)
        omega.append(tuple(om))
        tau.append(tuple(tau_k))
        if k < n:
            alpha.append(-c[k - 1] * e_k - couple - dot(th, om) + known + adapt + cross)
        else:
            # The last step: ubar plays -alpha_n, and the cross term flips sign with it.
            ubar = c[k - 1] * e_k + couple + dot(th, om) - known - adapt - cross - s.nu
            alpha.append(-ubar - s.nu)
    if n == 1:
        ubar = -alpha[0] - s.nu
    return RawTracking(zeta=zeta, mu=mu, e=tuple(e), alpha=tuple(alpha), omega=tuple(omega),
                       tau=tuple(tau), ubar=ubar)


def _low_complexity(design: Design, agent: Agent, s: SympySymbols) -> RawTracking:
    """Bechlioulis and Rovithakis (2014): xi_1 = (x_1 - yhat)/rho_1(t), xi_k = (x_k - alpha_{k-1})/rho_k(t),
    e_k = ln((1+xi_k)/(1-xi_k)), alpha_k = -c_k e_k; ubar = alpha_n. zeta is the xi_k of largest magnitude."""
    target: sp.Expr = s.yhat[0]
    e, alpha, xis = [], [], []
    for k, f in enumerate(design.law_funnels):
        rho = performance_t(f.p0, f.pinf, design.iota, s.t, 1)[0]
        xi = (s.x[k] - target) / rho
        e.append(sp.log((1 + xi) / (1 - xi)))
        target = -number(agent.c[k]) * e[-1]
        alpha.append(target)
        xis.append(xi)
    zeta = xis[0]
    for xi in xis[1:]:
        zeta = sp.Piecewise((xi, sp.Abs(xi) > sp.Abs(zeta)), (zeta, True))
    return RawTracking(zeta=zeta, mu=sp.Integer(1), e=tuple(e), alpha=tuple(alpha), omega=(), tau=(),
                       ubar=alpha[-1])


def filter_law(design: Design, agent: Agent, s: SympySymbols, y0_given: Sequence[sp.Expr] | None = None):
    """(y0^(m)(t), z^(m), rho(t), zbar, zbar/rho, nu) of eqs. 3, 4 and 7, in t, yhat and y_nbr.

    ``y0_given`` replaces y0..y0^(n-1) (symbols: the `leader: input` filter)."""
    n, t = design.n, s.t
    if y0_given is not None:
        y0d = list(y0_given)
    else:
        y0 = ex.to_sympy(design.y0, {"t": t})
        y0d = [y0]
        for _ in range(n - 1):
            y0d.append(sp.diff(y0d[-1], t))
    z = []
    for m in range(n):
        zm = sp.Add(*[number(w) * (s.yhat[m] - s.y_nbr[slot][m])
                      for slot, (_, w) in enumerate(agent.neighbors)])
        if agent.b:
            zm += number(agent.b) * (s.yhat[m] - y0d[m])
        z.append(zm)
    zbar = sp.Add(*[comb(n - 1, k) * number(design.lam) ** k * z[n - 1 - k] for k in range(n)])
    rho = performance_t(design.rho.p0, design.rho.pinf, design.iota, t, 1)[0]
    zf = zbar / rho
    o = sp.log((1 + zf) / (1 - zf))
    if design.filter_law == "printed":      # eq. (7) as printed
        nu = -(number(agent.filter_c) / rho) * (1 - zf ** 2) * o
    else:                                   # eqs. (9), (12): nu = -C H^-1 M O
        nu = -(number(agent.filter_c) / rho) * o / (1 - zf ** 2)
    return (tuple(y0d) if agent.b else ()), tuple(z), rho, zbar, zf, nu


# long: one agent's explicit SymPy law, filter to update laws, in the order of the paper's Table I.
def _agent_law(design: Design, agent: Agent) -> SympyAgentLaw:
    n, d = design.n, agent.d
    s = make_symbols(n, d, len(agent.neighbors))
    family = families.of(design.law, design.law_saturation)
    cf = None
    if family.recursion == "low-complexity":
        raw = _low_complexity(design, agent, s)
    elif family.recursion == "command-filtered":
        cf = command_filtered_sympy(design, agent, s)
        raw = RawTracking(zeta=sp.Integer(0), mu=sp.Integer(1), e=cf.v, alpha=cf.alpha, omega=(), tau=(cf.tau,),
                          ubar=cf.ubar)
    else:
        raw = _raw_tracking(agent, n, s, family.transform)
    beta_t = performance_t(design.beta2.p0, design.beta2.pinf, design.iota, s.t, n + 1)
    in_t = dict(zip(s.beta, beta_t))

    def T(e):
        return e.xreplace(in_t)

    G = [[number(v) for v in row] for row in agent.gamma]
    N = ex.to_sympy(design.nussbaum, {"chi": s.chi})
    ubar = T(raw.ubar)
    e = tuple(T(v) for v in raw.e)
    thd = tuple(T(v) for v in matvec(G, raw.tau[-1])) if raw.tau else (sp.Integer(0),) * d
    alpha = tuple(T(v) for v in raw.alpha[:-1])
    zeta = T(raw.zeta)
    gain = None
    chi_dot: sp.Expr
    if family.recursion == "low-complexity":
        thd = (sp.Integer(0),) * d
        # the known sign: sign(b_i(x, t)) where the agent gives gain:, else law.direction
        sigma = (sp.sign(ex.to_sympy(agent.gain, {**{f"x{k + 1}": s.x[k] for k in range(n)}, "t": s.t}))
                 if agent.gain is not None else number(dict(design.law_params).get("direction", 1.0)))
        u = sigma * ubar
        chi_dot = sp.Integer(0)
    elif family.channel == "known-gain":
        # u = -ubar / b_i(x, t), no chi; a gain below GAIN_MIN in magnitude withdraws u (as synth.derive).
        assert agent.gain is not None, "the spec parser requires gain: for known-gain families"
        gain = ex.to_sympy(agent.gain, {**{f"x{k + 1}": s.x[k] for k in range(n)}, "t": s.t})
        u = -ubar / gain
        chi_dot = sp.Integer(0)
    else:
        chi_dot = (T(raw.mu) * e[0] if n == 1 else e[-1]) * ubar
        u = N * ubar
    sat_w: tuple = ()
    sat_w_dot: tuple = ()
    mu_t = T(raw.mu)
    if cf is not None and cf.u is not None:
        u = cf.u                            # the command-filtered law's own magnitude limit
    elif design.law_saturation:
        limit = agent.u_max if agent.u_max is not None else design.u_max       # the agent's own first
        assert limit is not None, "the spec parser refuses a saturation strategy without u_max"
        sat = saturate_sympy(design.law_saturation, s, u, ubar, mu_t * e[0] if n == 1 else e[-1], chi_dot,
                             limit, dict(design.law_params).get("c_lambda", 0.0), family.has_chi)
        sat_w, sat_w_dot = sat.w, sat.w_dot
        u, chi_dot = on_reference(sat, (sat.u, sat.chi_dot))
        ubar, zeta, mu_t = on_reference(sat, (ubar, zeta, mu_t))
        e, thd, alpha = on_reference(sat, e), on_reference(sat, thd), on_reference(sat, alpha)
    y0d, z, rho, zbar, zf, nu = filter_law(design, agent, s)

    fargs = [s.t, *s.yhat, *[v for row in s.y_nbr for v in row]]
    zf_num = sp.lambdify(fargs, [zbar, zf], modules="math")
    nu_num = sp.lambdify(fargs, nu, modules="math", cse=True)

    def filter_fn(*a):
        zb, zfv = (float(v) for v in zf_num(*a))
        # The log of the funnel is undefined outside it: NaN, as CasADi gives.
        return (float(nu_num(*a)) if abs(zfv) < 1 else math.nan), zb, zfv

    # `leader: input`: the same filter with y0..y0^(n-1) as arguments (y0^(n) is step's only).
    y0_syms = sp.symbols(f"y0ref_0:{n}")
    _, _, _, zbar_y, zf_y, nu_y = filter_law(design, agent, s, y0_syms)
    yargs = [s.t, *y0_syms, *s.yhat, *[v for row in s.y_nbr for v in row]]
    zf_num_y = sp.lambdify(yargs, [zbar_y, zf_y], modules="math")
    nu_num_y = sp.lambdify(yargs, nu_y, modules="math", cse=True)

    def filter_y0_fn(*a):
        zb, zfv = (float(v) for v in zf_num_y(*a))
        return (float(nu_num_y(*a)) if abs(zfv) < 1 else math.nan), zb, zfv

    w_syms, w_dot = (cf.w, cf.w_dot) if cf is not None else (sat_w, sat_w_dot)
    cargs = [s.t, *s.x, *s.yhat, *s.theta_hat, s.chi, s.nu, *w_syms]
    outs = [u, ubar, chi_dot, *thd, *e, *alpha, *w_dot, zeta]
    c_num = sp.lambdify(cargs, outs, modules="math", cse=True)
    zeta_num = sp.lambdify(cargs, zeta, modules="math")
    gain_num = sp.lambdify(cargs, gain, modules="math") if gain is not None else None

    def control_fn(*a):
        zt = float(zeta_num(*a))
        if not abs(zt) < 1 or (gain_num is not None and not GAIN_MIN <= abs(float(gain_num(*a))) <= GAIN_MAX):
            vals = [math.nan] * (len(outs) - 1) + [zt]
        else:
            vals = [float(v) for v in c_num(*a)]
        thd_v = np.array(vals[3:3 + d])
        e_v = np.array(vals[3 + d:3 + d + n])
        al_v = np.array(vals[3 + d + n:3 + d + n + n - 1])
        rest = (np.array(vals[3 + d + 2 * n - 1:-1]),) if w_dot else ()
        return (vals[0], vals[1], vals[2], thd_v, e_v, al_v, vals[-1]) + rest

    return SympyAgentLaw(
        index=agent.index, name=agent.name, n=n, d=d, neighbors=tuple(j for j, _ in agent.neighbors),
        weights=tuple(w for _, w in agent.neighbors), b=agent.b, c=agent.c, gamma=agent.gamma, symbols=s,
        rho=rho, y0=y0d, z=z, nu=nu, zbar=zbar, zeta_filter=zf, beta_t=beta_t, zeta_track=zeta,
        mu=mu_t, e=e, alpha=alpha, omega=tuple(tuple(T(v) for v in om) for om in raw.omega),
        tau=tuple(tuple(T(v) for v in ta) for ta in raw.tau), ubar=ubar, u=u, chi_dot=chi_dot,
        theta_hat_dot=thd, nussbaum=N, raw=raw, _filter_fn=filter_fn, _control_fn=control_fn,
        _filter_y0_fn=filter_y0_fn, w_dot=w_dot)


def derive_sympy(design: Design) -> tuple[SympyAgentLaw, ...]:
    """Derive every agent's law in SymPy (n <= 3 only; see :class:`SympyOrderError`)."""
    check_order(design.n)
    return tuple(_agent_law(design, a) for a in design.agents)


def derive_sympy_agent(design: Design, agent: int) -> SympyAgentLaw:
    """The SymPy law of one agent (0-based ``agent``), without deriving the others."""
    check_order(design.n)
    if not 0 <= agent < design.N:
        raise IndexError(f"agent index {agent} is out of range 0..{design.N - 1}")
    return _agent_law(design, design.agents[agent])


