"""The structured SymPy derivation: the tracking law with its intermediates as named symbols.

This is what the report prints; :func:`expand_structured` turns it back into explicit
expressions so tests can hold it against the explicit derivation of :mod:`synth.law.sympy_law`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import sympy as sp

from synth import families
from synth.law.sympy_common import SympySymbols, check_order, make_symbols, matvec, number, phi_exprs
from synth.spec.model import Agent, Design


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


# long: the recursion step by step, in the report's order; its closures name partials as the chain rule needs them.
def structured_law(design: Design, agent: Agent) -> StructuredLaw:
    """The tracking law of ``agent`` step by step, with named intermediates (n <= 3).

    The partials of alpha_{k-1} are named symbols whose definitions are computed by the
    chain rule through zeta, e_1, mu, e_k, omega_k and tau_k, so no expression is
    expanded more than one step deep.
    """
    n, d, i = design.n, agent.d, agent.index + 1
    check_order(n)
    s = make_symbols(n, d, len(agent.neighbors))
    names = base_latex_names(s, i, [j for j, _ in agent.neighbors])
    phi = phi_exprs(agent, s)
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
    mu: sp.Expr
    if families.get(design.law).transform == "identity":
        # e_1 = x_1 - yhat, mu = 1 and no drift: no funnel in the tracking law.
        e1 = named("e_1", rf"e_{{{i},1}}", x[0] - yh[0], "e", 1)
        mu = sp.Integer(1)
        first = [-c[0] * e1]
    else:
        zeta = named("zeta", rf"\zeta_{{{i}}}", (x[0] - yh[0]) / b0, "zeta", 1)
        cr.local[zeta] = {b0: -zeta / b0}
        # The PPC transform's derivatives in its own terms: de_1/dzeta = 2/(1-zeta^2) = beta mu,
        # dmu/dzeta = 4 zeta/(beta (1-zeta^2)^2) = beta zeta mu^2 and dmu/dbeta = -mu/beta.
        e1 = named("e_1", rf"e_{{{i},1}}", sp.log((1 + zeta) / (1 - zeta)), "e", 1)
        mu = named("mu", rf"\mu_{{{i}}}", 2 / (b0 * (1 - zeta ** 2)), "mu", 1)
        cr.local[e1] = {zeta: b0 * mu}
        cr.local[mu] = {zeta: b0 * zeta * mu ** 2, b0: -mu / b0}
        first = [-c[0] * e1 / mu]
    e = [e1]
    drift = [zeta * beta[1]] if mu != 1 else []
    alpha = [named("alpha_1", rf"\alpha_{{{i},1}}", None, "alpha", 1,
                   terms=[*first, *[-p * q for p, q in zip(th, phi[0])], *drift])]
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
        G_om = matvec(G, om)
        cross = [p * q * e[j - 1] for j in range(2, k) for p, q in zip(dth_syms[j - 2], G_om)]
        adapt = [p * q for p, q in zip(wrt_th, matvec(G, tau_k))]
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
