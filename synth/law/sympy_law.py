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

from synth.errors import SynthError
from synth.spec import expr as ex
from synth.spec.model import Agent, Design

MAX_SYMPY_ORDER = 3


class SympyOrderError(SynthError, ValueError):
    """The SymPy derivation was asked for an order it is not meant for (n > 3)."""


# ----------------------------------------------------------------------------- symbols

@dataclass(frozen=True)
class SympySymbols:
    """The free symbols of one agent's law.

    ``yhat[m]`` is yhat_i^(m); ``y_nbr[s][m]`` is yhat_j^(m) of the s-th in-neighbour;
    ``beta[j]`` is beta_2^(j), an independent input of the raw law.
    """
    t: sp.Symbol
    x: tuple[sp.Symbol, ...]
    yhat: tuple[sp.Symbol, ...]
    y_nbr: tuple[tuple[sp.Symbol, ...], ...]
    theta_hat: tuple[sp.Symbol, ...]
    chi: sp.Symbol
    nu: sp.Symbol
    beta: tuple[sp.Symbol, ...]


def make_symbols(n: int, d: int, m: int) -> SympySymbols:
    """The base symbols of an agent of order n with d parameters and m in-neighbours."""
    real = {"real": True}
    return SympySymbols(
        t=sp.Symbol("t", **real),
        x=tuple(sp.Symbol(f"x{k}", **real) for k in range(1, n + 1)),
        yhat=tuple(sp.Symbol(f"yhat{k}", **real) for k in range(n)),
        y_nbr=tuple(tuple(sp.Symbol(f"ynbr{s}_{k}", **real) for k in range(n)) for s in range(m)),
        theta_hat=tuple(sp.Symbol(f"theta_hat{l}", **real) for l in range(1, d + 1)),
        chi=sp.Symbol("chi", **real),
        nu=sp.Symbol("nu", **real),
        beta=tuple(sp.Symbol(f"beta{j}", **real) for j in range(n + 1)),
    )


def number(v: float) -> sp.Expr:
    """A spec number as SymPy: integers stay exact so that the report reads 4, not 4.0."""
    return sp.Integer(int(v)) if float(v).is_integer() else sp.Float(v)


def performance_t(p0: float, pinf: float, iota: float, t: sp.Symbol, count: int) -> tuple[sp.Expr, ...]:
    """p(t), p'(t), ..., p^(count-1)(t) of p(t) = (p0 - pinf) exp(-iota t) + pinf, in closed form."""
    decay = number(p0 - pinf) * sp.exp(-number(iota) * t)
    return tuple(decay * (-number(iota)) ** j + (number(pinf) if j == 0 else 0) for j in range(count))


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

    def filter(self, t: float, yhat: Sequence[float], y_nbr: Sequence[float]) -> tuple[float, float, float]:
        """(nu, zbar, zeta_filter) at one point; y_nbr stacks the in-neighbours' filter
        states in ``neighbors`` order, as synth.derive's filter does. Outside the funnel
        (|zeta_filter| >= 1) nu is NaN, like the CasADi Function."""
        yh = np.asarray(yhat, dtype=float).reshape(self.n)
        yn = np.asarray(y_nbr, dtype=float).reshape(len(self.neighbors) * self.n)
        return self._filter_fn(float(t), *yh, *yn)

    def control(self, t: float, x: Sequence[float], yhat: Sequence[float], theta_hat: Sequence[float],
                chi: float, nu: float):
        """(u, ubar, chi_dot, theta_hat_dot[d], e[n], alpha[n-1], zeta_track) at one point.

        Mirrors synth.derive's ``control`` Function; outside the funnel (|zeta_track| >= 1)
        every output but zeta_track is NaN.
        """
        args = [float(t), *np.asarray(x, dtype=float).reshape(self.n),
                *np.asarray(yhat, dtype=float).reshape(self.n),
                *np.asarray(theta_hat, dtype=float).reshape(self.d), float(chi), float(nu)]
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


def _check_order(n: int) -> None:
    if n > MAX_SYMPY_ORDER:
        raise SympyOrderError(f"the SymPy derivation is for cross-checks at n <= {MAX_SYMPY_ORDER}; "
                              f"n = {n} is too large for it (use synth.derive, which handles any n)")


def _phi(agent: Agent, s: SympySymbols) -> list[list[sp.Expr]]:
    env = {f"x{k + 1}": s.x[k] for k in range(len(s.x))}
    return [[ex.to_sympy(p, env) for p in row] for row in agent.phi]


def _dot(a: Sequence, b: Sequence) -> sp.Expr:
    return sp.Add(*[p * q for p, q in zip(a, b)])


def _matvec(G: Sequence[Sequence], v: Sequence) -> list[sp.Expr]:
    return [_dot(row, v) for row in G]


# ----------------------------------------------------------------------------- explicit derivation

def _raw_tracking(agent: Agent, n: int, s: SympySymbols) -> RawTracking:
    """Table I (corrected), one explicit expression per quantity, partials by sympy.diff."""
    phi = _phi(agent, s)
    c = [number(v) for v in agent.c]
    G = [[number(v) for v in row] for row in agent.gamma]
    x, yh, beta, th = s.x, s.yhat, s.beta, s.theta_hat

    zeta = (x[0] - yh[0]) / beta[0]
    e = [sp.log((1 + zeta) / (1 - zeta))]
    mu = 2 / (beta[0] * (1 - zeta ** 2))
    alpha = [-c[0] * e[0] / mu - _dot(th, phi[0]) + zeta * beta[1]]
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
        known = (_dot(da_dx, x[1:k]) + _dot(da_dy, yh[1:k]) + _dot(da_db, beta[1:k + 1]))
        couple = mu * e[0] if k == 2 else e[k - 2]
        G_om = _matvec(G, om)
        cross = sp.Add(*[_dot(dalpha_dth[j - 2], G_om) * e_j
                         for j, e_j in zip(range(2, k), e[1:k - 1])])
        adapt = _dot(da_dth, _matvec(G, tau_k))
        e.append(e_k)
        omega.append(tuple(om))
        tau.append(tuple(tau_k))
        if k < n:
            alpha.append(-c[k - 1] * e_k - couple - _dot(th, om) + known + adapt + cross)
        else:
            # The last step: ubar plays -alpha_n, and the cross term flips sign with it.
            ubar = c[k - 1] * e_k + couple + _dot(th, om) - known - adapt - cross - s.nu
            alpha.append(-ubar - s.nu)
    if n == 1:
        ubar = -alpha[0] - s.nu
    return RawTracking(zeta=zeta, mu=mu, e=tuple(e), alpha=tuple(alpha), omega=tuple(omega),
                       tau=tuple(tau), ubar=ubar)


def filter_law(design: Design, agent: Agent, s: SympySymbols):
    """(y0^(m)(t), z^(m), rho(t), zbar, zbar/rho, nu) of eqs. 3, 4 and 7, in t, yhat and y_nbr."""
    n, t = design.n, s.t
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


def _agent_law(design: Design, agent: Agent) -> SympyAgentLaw:
    n, d = design.n, agent.d
    s = make_symbols(n, d, len(agent.neighbors))
    raw = _raw_tracking(agent, n, s)
    beta_t = performance_t(design.beta2.p0, design.beta2.pinf, design.iota, s.t, n + 1)
    in_t = dict(zip(s.beta, beta_t))

    def T(e):
        return e.xreplace(in_t)

    G = [[number(v) for v in row] for row in agent.gamma]
    N = ex.to_sympy(design.nussbaum, {"chi": s.chi})
    ubar = T(raw.ubar)
    e = tuple(T(v) for v in raw.e)
    chi_dot = (T(raw.mu) * e[0] if n == 1 else e[-1]) * ubar
    thd = tuple(T(v) for v in _matvec(G, raw.tau[-1]))
    alpha = tuple(T(v) for v in raw.alpha[:-1])
    zeta = T(raw.zeta)
    u = N * ubar
    y0d, z, rho, zbar, zf, nu = filter_law(design, agent, s)

    fargs = [s.t, *s.yhat, *[v for row in s.y_nbr for v in row]]
    zf_num = sp.lambdify(fargs, [zbar, zf], modules="math")
    nu_num = sp.lambdify(fargs, nu, modules="math", cse=True)

    def filter_fn(*a):
        zb, zfv = (float(v) for v in zf_num(*a))
        # The log of the funnel is undefined outside it: NaN, as CasADi gives.
        return (float(nu_num(*a)) if abs(zfv) < 1 else math.nan), zb, zfv

    cargs = [s.t, *s.x, *s.yhat, *s.theta_hat, s.chi, s.nu]
    outs = [u, ubar, chi_dot, *thd, *e, *alpha, zeta]
    c_num = sp.lambdify(cargs, outs, modules="math", cse=True)
    zeta_num = sp.lambdify(cargs, zeta, modules="math")

    def control_fn(*a):
        zt = float(zeta_num(*a))
        if not abs(zt) < 1:
            vals = [math.nan] * (len(outs) - 1) + [zt]
        else:
            vals = [float(v) for v in c_num(*a)]
        thd_v = np.array(vals[3:3 + d])
        e_v = np.array(vals[3 + d:3 + d + n])
        al_v = np.array(vals[3 + d + n:3 + d + n + n - 1])
        return vals[0], vals[1], vals[2], thd_v, e_v, al_v, vals[-1]

    return SympyAgentLaw(
        index=agent.index, name=agent.name, n=n, d=d, neighbors=tuple(j for j, _ in agent.neighbors),
        weights=tuple(w for _, w in agent.neighbors), b=agent.b, c=agent.c, gamma=agent.gamma, symbols=s,
        rho=rho, y0=y0d, z=z, nu=nu, zbar=zbar, zeta_filter=zf, beta_t=beta_t, zeta_track=zeta,
        mu=T(raw.mu), e=e, alpha=alpha, omega=tuple(tuple(T(v) for v in om) for om in raw.omega),
        tau=tuple(tuple(T(v) for v in ta) for ta in raw.tau), ubar=ubar, u=u, chi_dot=chi_dot,
        theta_hat_dot=thd, nussbaum=N, raw=raw, _filter_fn=filter_fn, _control_fn=control_fn)


def derive_sympy(design: Design) -> tuple[SympyAgentLaw, ...]:
    """Derive every agent's law in SymPy (n <= 3 only; see :class:`SympyOrderError`)."""
    _check_order(design.n)
    return tuple(_agent_law(design, a) for a in design.agents)


def derive_sympy_agent(design: Design, agent: int) -> SympyAgentLaw:
    """The SymPy law of one agent (0-based ``agent``), without deriving the others."""
    _check_order(design.n)
    if not 0 <= agent < design.N:
        raise IndexError(f"agent index {agent} is out of range 0..{design.N - 1}")
    return _agent_law(design, design.agents[agent])


# ----------------------------------------------------------------------------- structured derivation

@dataclass(frozen=True)
class Definition:
    """One named quantity of the structured law: ``symbol = expr``.

    ``expr`` may use the base symbols and the symbols of earlier definitions. ``kind`` says
    what it is (zeta, e, mu, alpha, partial, omega, tau, ubar, ...), ``step`` the backstepping
    step it belongs to (0 for the filter).
    """
    symbol: sp.Symbol
    expr: sp.Expr
    kind: str
    step: int
    latex_name: str
    vector: str = ""            # LaTeX of the whole vector when this is one of its d components
    component: int = 0          # 1-based component index within ``vector``
    terms: tuple = ()           # the summands of expr in the paper's order, for printing


@dataclass(frozen=True)
class StructuredLaw:
    """One agent's tracking law with its intermediate quantities kept as named symbols."""
    agent: Agent
    n: int
    symbols: SympySymbols
    definitions: tuple[Definition, ...]
    names: dict                          # Symbol -> LaTeX, for sympy.latex(symbol_names=...)
    ubar: sp.Symbol
    tau_n: tuple[sp.Symbol, ...]


def base_latex_names(s: SympySymbols, i: int, neighbors: Sequence[int]) -> dict:
    """LaTeX names of the base symbols of agent i (1-based), in the paper's notation."""
    names = {s.t: "t", s.chi: rf"\chi_{{{i}}}", s.nu: rf"\nu_{{{i}}}"}
    for k, v in enumerate(s.x, 1):
        names[v] = rf"x_{{{i},{k}}}"
    for m, v in enumerate(s.yhat):
        names[v] = _yhat_latex(i, m)
    for slot, row in enumerate(s.y_nbr):
        for m, v in enumerate(row):
            names[v] = _yhat_latex(neighbors[slot] + 1, m)
    d = len(s.theta_hat)
    for l, v in enumerate(s.theta_hat, 1):
        names[v] = rf"\hat{{\theta}}_{{{i}}}" if d == 1 else rf"\hat{{\theta}}_{{{i},{l}}}"
    for j, v in enumerate(s.beta):
        names[v] = r"\beta_{2}" if j == 0 else r"\dot{\beta}_{2}" if j == 1 else \
            r"\ddot{\beta}_{2}" if j == 2 else rf"\beta_{{2}}^{{({j})}}"
    return names


def _yhat_latex(i: int, m: int) -> str:
    return {0: rf"\hat{{y}}_{{{i}}}", 1: rf"\dot{{\hat{{y}}}}_{{{i}}}",
            2: rf"\ddot{{\hat{{y}}}}_{{{i}}}"}.get(m, rf"\hat{{y}}_{{{i}}}^{{({m})}}")


class _ChainRule:
    """Total partial derivatives through named intermediate symbols, by the chain rule."""

    def __init__(self, hook: Callable | None = None) -> None:
        self.defs: dict = {}
        self.local: dict = {}       # q -> {symbol: d def(q)/d symbol}, written in named symbols
        self.cache: dict = {}
        # hook(q, v, dq/dv) may replace a derivative by a named symbol (second partials)
        self.hook = hook or (lambda q, v, expr: expr)

    def name(self, sym: sp.Symbol, expr: sp.Expr, local: dict | None = None) -> sp.Symbol:
        self.defs[sym] = expr
        self.local[sym] = local or {}
        return sym

    def d(self, F: sp.Expr, v: sp.Symbol, local: dict | None = None) -> sp.Expr:
        """dF/dv with every named symbol q in F contributing (dF/dq)(dq/dv).

        ``local`` overrides the explicit partials of F by shorter equal forms
        (such as de_1/dzeta = beta mu), so that the printed law stays readable.
        """
        local = local or {}
        out = local[v] if v in local else sp.diff(F, v)
        for q in F.free_symbols:
            if q in self.defs:
                dq = self.dq(q, v)
                if dq != 0:
                    out += (local[q] if q in local else sp.diff(F, q)) * dq
        return out

    def dq(self, q: sp.Symbol, v: sp.Symbol) -> sp.Expr:
        key = (q, v)
        if key not in self.cache:
            self.cache[key] = self.hook(q, v, self.d(self.defs[q], v, self.local[q]))
        return self.cache[key]


def structured_law(design: Design, agent: Agent) -> StructuredLaw:
    """The tracking law of ``agent`` step by step, with named intermediates (n <= 3).

    The partials of alpha_{k-1} are named symbols whose definitions are computed by the
    chain rule through zeta, e_1, mu, e_k, omega_k and tau_k, so no expression is
    expanded more than one step deep.
    """
    n, d, i = design.n, agent.d, agent.index + 1
    _check_order(n)
    s = make_symbols(n, d, len(agent.neighbors))
    names = base_latex_names(s, i, [j for j, _ in agent.neighbors])
    phi = _phi(agent, s)
    c = [number(v) for v in agent.c]
    G = [[number(v) for v in row] for row in agent.gamma]
    x, yh, beta, th = s.x, s.yhat, s.beta, s.theta_hat
    defs: list[Definition] = []
    partial_of: dict = {}           # symbol of d alpha_j/d a -> (j, a)
    second: dict = {}               # (j, {a, b}) -> symbol of d^2 alpha_j/(d a d b)

    def second_partial(q, v, expr):
        """Name d^2 alpha_j/(d a d v) when the chain rule needs it, so step 3 stays readable."""
        if q not in partial_of or expr == 0 or expr.is_Atom:
            return expr
        j, a_var = partial_of[q]
        key = (j, frozenset((a_var, v)))
        if key not in second:
            an, va, vv = rf"\alpha_{{{i},{j}}}", names[a_var], names[v]
            den = rf"\partial {va}^{{2}}" if a_var == v else rf"\partial {va} \, \partial {vv}"
            second[key] = named(f"d2alpha_{j}_d{a_var.name}_d{v.name}",
                                rf"\frac{{\partial^{{2}} {an}}}{{{den}}}", _tidy(expr), "partial2", j + 2)
        return second[key]

    cr = _ChainRule(second_partial)

    def named(label: str, latex: str, expr, kind: str, step: int, local: dict | None = None,
              vector: str = "", component: int = 0, terms: Sequence = ()) -> sp.Symbol:
        sym = sp.Symbol(label, real=True)
        if terms:
            terms = tuple(t for t in terms if t != 0)
            expr = sp.Add(*terms)
        cr.name(sym, expr, local)
        names[sym] = latex
        defs.append(Definition(sym, expr, kind, step, latex, vector, component, tuple(terms)))
        return sym

    def vec(label: str, index: str, exprs, kind: str, step: int) -> tuple[sp.Symbol, ...]:
        """A d-vector quantity such as omega_{i,k}: one symbol, or one per component.

        An entry of ``exprs`` may be a list of summands, kept in that order for printing."""
        whole = rf"\{kind}_{{{index}}}"
        parts = [(None, list(v)) if isinstance(v, list) else (v, ()) for v in exprs]
        if d == 1:
            return (named(label, whole, parts[0][0], kind, step, terms=parts[0][1]),)
        return tuple(named(f"{label}_{l}", rf"\{kind}_{{{index},{l}}}", ex_, kind, step, vector=whole,
                           component=l, terms=tm) for l, (ex_, tm) in enumerate(parts, 1))

    b0 = beta[0]
    zeta = named("zeta", rf"\zeta_{{{i}}}", (x[0] - yh[0]) / b0, "zeta", 1)
    cr.local[zeta] = {b0: -zeta / b0}
    # The PPC transform's derivatives in its own terms: de_1/dzeta = 2/(1-zeta^2) = beta mu,
    # dmu/dzeta = 4 zeta/(beta (1-zeta^2)^2) = beta zeta mu^2 and dmu/dbeta = -mu/beta.
    e1 = named("e_1", rf"e_{{{i},1}}", sp.log((1 + zeta) / (1 - zeta)), "e", 1)
    mu = named("mu", rf"\mu_{{{i}}}", 2 / (b0 * (1 - zeta ** 2)), "mu", 1)
    cr.local[e1] = {zeta: b0 * mu}
    cr.local[mu] = {zeta: b0 * zeta * mu ** 2, b0: -mu / b0}
    e = [e1]
    alpha = [named("alpha_1", rf"\alpha_{{{i},1}}", None, "alpha", 1,
                   terms=[-c[0] * e1 / mu, *[-p * q for p, q in zip(th, phi[0])], zeta * beta[1]])]
    omega = [tuple(phi[0])]
    tau = [vec("tau_1", f"{i},1", [mu * e1 * p for p in phi[0]], "tau", 1)]
    dth_syms: list[tuple[sp.Symbol, ...]] = []
    ubar_sym = None
    for k in range(2, n + 1):
        a = alpha[-1]
        an = rf"\alpha_{{{i},{k - 1}}}"

        def partial(v, vname):
            sym = named(f"d{a.name}_d{v.name}", rf"\frac{{\partial {an}}}{{\partial {vname}}}",
                        _tidy(cr.d(cr.defs[a], v, cr.local[a])), "partial", k)
            partial_of[sym] = (k - 1, v)
            return sym
        wrt_x = [partial(x[j], names[x[j]]) for j in range(k - 1)]
        wrt_y = [partial(yh[j], names[yh[j]]) for j in range(k - 1)]
        wrt_b = [partial(beta[j], names[beta[j]]) for j in range(k)]
        wrt_th = [partial(v, names[v]) for v in th]
        dth_syms.append(tuple(wrt_th))
        e_k = named(f"e_{k}", rf"e_{{{i},{k}}}", None, "e", k, terms=[x[k - 1], -a, -yh[k - 1]])
        om = vec(f"omega_{k}", f"{i},{k}",
                 [[phi[k - 1][l], *[-wrt_x[j] * phi[j][l] for j in range(k - 1)]] for l in range(d)],
                 "omega", k)
        tau_k = vec(f"tau_{k}", f"{i},{k}", [[tau[-1][l], om[l] * e_k] for l in range(d)], "tau", k)
        known = [p * q for p, q in zip([*wrt_x, *wrt_y, *wrt_b], [*x[1:k], *yh[1:k], *beta[1:k + 1]])]
        couple = mu * e1 if k == 2 else e[-1]
        G_om = _matvec(G, om)
        cross = [p * q * e[j - 1] for j in range(2, k) for p, q in zip(dth_syms[j - 2], G_om)]
        adapt = [p * q for p, q in zip(wrt_th, _matvec(G, tau_k))]
        th_om = [p * q for p, q in zip(th, om)]
        e.append(e_k)
        omega.append(om)
        tau.append(tau_k)
        if k < n:
            alpha.append(named(f"alpha_{k}", rf"\alpha_{{{i},{k}}}", None, "alpha", k,
                               terms=[-c[k - 1] * e_k, -couple, *[-v for v in th_om], *known, *adapt, *cross]))
        else:
            ubar_sym = named("ubar", rf"\bar{{u}}_{{{i}}}", None, "ubar", k,
                             terms=[c[k - 1] * e_k, couple, *th_om, *[-v for v in known],
                                    *[-v for v in adapt], *[-v for v in cross], -s.nu])
    if n == 1:
        ubar_sym = named("ubar", rf"\bar{{u}}_{{{i}}}", None, "ubar", 1, terms=[-alpha[0], -s.nu])
    return StructuredLaw(agent=agent, n=n, symbols=s, definitions=tuple(defs), names=names,
                         ubar=ubar_sym, tau_n=tau[-1])


def _tidy(expr: sp.Expr) -> sp.Expr:
    """The shorter of an expression and its expansion (the chain rule leaves nested products)."""
    expanded = sp.expand(expr)
    return expanded if sp.count_ops(expanded) < sp.count_ops(expr) else expr


def expand_structured(law: StructuredLaw, expr: sp.Expr) -> sp.Expr:
    """Replace every named symbol in ``expr`` by its definition, down to the base symbols."""
    full: dict = {}
    for df in law.definitions:                 # definitions only use earlier ones
        full[df.symbol] = df.expr.xreplace(full)
    return expr.xreplace(full)
