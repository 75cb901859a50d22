"""The pieces both SymPy derivations share: the order limit, the base symbols and small helpers.

Split out of :mod:`synth.law.sympy_law` (which re-exports the public names) so the explicit
and the structured derivation can live in modules of their own.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import sympy as sp

from synth.errors import SynthError
from synth.spec import expr as ex
from synth.spec.model import Agent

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



def check_order(n: int) -> None:
    if n > MAX_SYMPY_ORDER:
        raise SympyOrderError(f"the SymPy derivation is for cross-checks at n <= {MAX_SYMPY_ORDER}; "
                              f"n = {n} is too large for it (use synth.derive, which handles any n)")


def phi_exprs(agent: Agent, s: SympySymbols) -> list[list[sp.Expr]]:
    env = {f"x{k + 1}": s.x[k] for k in range(len(s.x))}
    return [[ex.to_sympy(p, env) for p in row] for row in agent.phi]


def dot(a: Sequence, b: Sequence) -> sp.Expr:
    return sp.Add(*[p * q for p, q in zip(a, b)])


def matvec(G: Sequence[Sequence], v: Sequence) -> list[sp.Expr]:
    return [dot(row, v) for row in G]


