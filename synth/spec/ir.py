"""The expression IR: the small immutable tree a whitelisted spec string becomes.

The parser (:mod:`synth.spec.expr`, which re-exports every name here) builds it; the
converters (:mod:`synth.spec.convert`) turn it into SymPy or CasADi.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

# Function name -> (sympy attribute, casadi attribute). Data, not code.
FUNCTIONS: Mapping[str, tuple[str, str]] = {
    "sin": ("sin", "sin"), "cos": ("cos", "cos"), "tan": ("tan", "tan"),
    "asin": ("asin", "asin"), "acos": ("acos", "acos"), "atan": ("atan", "atan"),
    "sinh": ("sinh", "sinh"), "cosh": ("cosh", "cosh"), "tanh": ("tanh", "tanh"),
    "exp": ("exp", "exp"), "log": ("log", "log"), "sqrt": ("sqrt", "sqrt"),
    "abs": ("Abs", "fabs"),
}
CONSTANTS: Mapping[str, float] = {"pi": math.pi, "e": math.e}


@dataclass(frozen=True)
class Num:
    value: float


@dataclass(frozen=True)
class Sym:
    """A free variable such as ``t``, ``chi``, ``x2`` or ``k``."""
    name: str


@dataclass(frozen=True)
class Const:
    """A named constant (``pi``, ``e``), kept symbolic for printing."""
    name: str


@dataclass(frozen=True)
class Indexed:
    """``x[k + offset]`` in a generic regressor; resolved by :func:`substitute_k`."""
    base: str
    offset: int


@dataclass(frozen=True)
class Neg:
    arg: Expr


@dataclass(frozen=True)
class BinOp:
    op: str          # one of + - * / **
    left: Expr
    right: Expr


@dataclass(frozen=True)
class Call:
    func: str
    arg: Expr


Expr = Num | Sym | Const | Indexed | Neg | BinOp | Call


@dataclass(frozen=True)
class ParsedExpr:
    """An expression together with the source text it came from (for messages)."""
    source: str
    tree: Expr

    def symbols(self) -> frozenset[str]:
        return free_symbols(self.tree)


def free_symbols(e: Expr) -> frozenset[str]:
    if isinstance(e, Sym):
        return frozenset({e.name})
    if isinstance(e, Indexed):
        return frozenset({f"{e.base}[k{e.offset:+d}]"})
    if isinstance(e, (Neg, Call)):
        return free_symbols(e.arg)
    if isinstance(e, BinOp):
        return free_symbols(e.left) | free_symbols(e.right)
    return frozenset()


def substitute_k(e: Expr, k: int) -> Expr:
    """Resolve ``x[k+o]`` to ``x{k+o}`` and the name ``k`` to the number ``k``."""
    if isinstance(e, Indexed):
        return Sym(f"{e.base}{k + e.offset}")
    if isinstance(e, Sym) and e.name == "k":
        return Num(float(k))
    if isinstance(e, Neg):
        return Neg(substitute_k(e.arg, k))
    if isinstance(e, Call):
        return Call(e.func, substitute_k(e.arg, k))
    if isinstance(e, BinOp):
        return BinOp(e.op, substitute_k(e.left, k), substitute_k(e.right, k))
    return e


def lift_numbers(e: Expr, prefix: str, values: list[float]) -> Expr:
    """``e`` with each number replaced by the name ``<prefix><j>``, its value appended to ``values``
    (j its index there), so that expressions that differ in their numbers only become one tree
    (a negated number is one number). A zero stays a number: it is structure (its products
    vanish, also where the other factor overflows), and a drawn number is not exactly 0.
    Exponents stay numbers: an integer power is a different operation (CasADi's constpow)."""
    number = e.arg if isinstance(e, Neg) and isinstance(e.arg, Num) else e
    if isinstance(number, Num):
        if number.value == 0:       # kept: 0 * u is 0 where u overflows (p * u would be NaN)
            return e
        # A negated number is one number: a drawn gain of either sign is then one tree.
        values.append(-float(number.value) if number is not e else float(number.value))
        return Sym(f"{prefix}{len(values) - 1}")
    if isinstance(e, Neg):
        return Neg(lift_numbers(e.arg, prefix, values))
    if isinstance(e, Call):
        return Call(e.func, lift_numbers(e.arg, prefix, values))
    if isinstance(e, BinOp):
        left = lift_numbers(e.left, prefix, values)         # left first: the numbers in reading order
        return BinOp(e.op, left, e.right if e.op == "**" else lift_numbers(e.right, prefix, values))
    return e
