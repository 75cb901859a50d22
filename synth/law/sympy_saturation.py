"""The saturation strategies in SymPy, written from their definitions and not from
:mod:`synth.law.saturation`: for the cross-check of :mod:`synth.law.sympy_law` (n <= 3).

* smooth: u = u_max tanh(v / u_max).
* auxiliary: u = s v, s = 1 where |v| <= u_max else u_max/|v|; q = s ubar; chi' = L q. The states
  lambda_1..lambda_n follow lambda_k' = -c lambda_k + lambda_{k+1}, lambda_n' = -c lambda_n + ubar - q;
  the law runs on the reference yhat + lambda_1, whose derivatives are taken here as repeated Lie
  derivatives of lambda_1 along the input-free chain (the input reaches the n-th derivative only).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from synth.law.sympy_common import SympySymbols, number


@dataclass(frozen=True)
class Saturated:
    """What the strategy changes: u, chi', the states w and their rate, and the substitution
    (yhat^(j), nu -> the modified reference) to apply to every other output."""
    u: sp.Expr
    chi_dot: sp.Expr
    w: tuple[sp.Symbol, ...]
    w_dot: tuple[sp.Expr, ...]
    reference: dict


def saturate_sympy(saturation: str, s: SympySymbols, v: sp.Expr, ubar: sp.Expr, last: sp.Expr, chi_dot: sp.Expr,
                   u_max: float, c_lambda: float, nussbaum: bool) -> Saturated:
    """``v`` the designed command, ``ubar`` and ``last`` (e_n, mu e_1 at n = 1) of the unsaturated law
    in the unmodified symbols; ``chi_dot`` its chi'."""
    U = number(u_max)
    if saturation == "smooth":
        return Saturated(u=U * sp.tanh(v / U), chi_dot=chi_dot, w=(), w_dot=(), reference={})
    n = len(s.x)
    c = number(c_lambda)
    lam = sp.symbols(f"lambda_1:{n + 1}", real=True)
    drift = [-c * lam[k] + (lam[k + 1] if k + 1 < n else 0) for k in range(n)]
    derivs: list[sp.Expr] = [lam[0]]
    for _ in range(n):
        derivs.append(sp.expand(sum(sp.diff(derivs[-1], lam[k]) * drift[k] for k in range(n))))
    reference = {**{s.yhat[j]: s.yhat[j] + derivs[j] for j in range(n)}, s.nu: s.nu + derivs[n]}
    factor = sp.Piecewise((sp.Integer(1), sp.Abs(v) <= U), (U / sp.Abs(v), True))
    q = factor * ubar
    w_dot = tuple(drift[:-1]) + (drift[-1] + ubar - q,)
    return Saturated(u=factor * v, chi_dot=last * q if nussbaum else sp.Integer(0), w=lam,
                     w_dot=tuple(e.xreplace(reference) for e in w_dot), reference=reference)


def on_reference(sat: Saturated, exprs: Sequence[sp.Expr]) -> tuple[sp.Expr, ...]:
    """``exprs`` on the modified reference (unchanged when the strategy has none)."""
    return tuple(e.xreplace(sat.reference) if sat.reference else e for e in exprs)
