"""Converters of the expression IR to SymPy and CasADi, and the CasADi probe for constants
that fold to inf or NaN. Table-driven walkers: nothing from a spec is ever evaluated by Python."""

from __future__ import annotations

import math
from collections.abc import Mapping

from synth.spec.ir import CONSTANTS, FUNCTIONS, BinOp, Call, Const, Expr, Indexed, Neg, Num, Sym, free_symbols


def nonfinite_constant(e: Expr) -> str | None:
    """'inf', '-inf' or 'nan' if CasADi folds ``e`` or its first partials to such a constant.

    The parser folds numbers only; CasADi also folds x-x to 0 and so turns 1/(x2-x2)
    into a literal inf, which C99 cannot spell (the code printer emits an undeclared
    ``casadi_inf``). The derivation differentiates every expression once per step, so
    the partials are checked as well. Every free name, x[k] and k included, is a symbol.
    """
    import casadi as ca

    names = sorted(free_symbols(e))
    syms = [ca.SX.sym(f"s{i}") for i in range(len(names))]
    value = to_casadi(_indexed_as_names(e), dict(zip(names, syms)))
    outs = [value] + ([ca.jacobian(value, ca.vertcat(*syms))] if syms else [])
    f = ca.Function("probe", syms, outs)
    for i in range(f.n_instructions()):
        if f.instruction_id(i) == ca.OP_CONST and not math.isfinite(f.instruction_constant(i)):
            return repr(f.instruction_constant(i))
    return None


def _indexed_as_names(e: Expr) -> Expr:
    """``x[k+o]`` and ``k`` as plain symbols named as in :func:`free_symbols`."""
    if isinstance(e, Indexed):
        return Sym(f"{e.base}[k{e.offset:+d}]")
    if isinstance(e, Neg):
        return Neg(_indexed_as_names(e.arg))
    if isinstance(e, Call):
        return Call(e.func, _indexed_as_names(e.arg))
    if isinstance(e, BinOp):
        return BinOp(e.op, _indexed_as_names(e.left), _indexed_as_names(e.right))
    return e


def _numeric(e: Expr) -> float | None:
    if isinstance(e, Num):
        return e.value
    if isinstance(e, Neg):
        inner = _numeric(e.arg)
        return None if inner is None else -inner
    return None


def _num_value(v: float):
    return int(v) if float(v).is_integer() else v


def to_sympy(e: Expr, env: Mapping[str, object]):
    """Build a SymPy expression from the IR; ``env`` maps variable names to SymPy symbols."""
    import sympy as sp

    if isinstance(e, Num):
        v = _num_value(e.value)
        return sp.Integer(v) if isinstance(v, int) else sp.Float(v)
    if isinstance(e, Const):
        return sp.pi if e.name == "pi" else sp.E
    if isinstance(e, Sym):
        return env[e.name]
    if isinstance(e, Neg):
        return -to_sympy(e.arg, env)
    if isinstance(e, Call):
        return getattr(sp, FUNCTIONS[e.func][0])(to_sympy(e.arg, env))
    if isinstance(e, BinOp):
        a, b = to_sympy(e.left, env), to_sympy(e.right, env)
        return {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
                "/": lambda: a / b, "**": lambda: a ** b}[e.op]()
    raise TypeError(f"unresolved expression node {e!r}")


def to_casadi(e: Expr, env: Mapping[str, object]):
    """Build a CasADi SX expression from the IR; ``env`` maps names to SX scalars."""
    import casadi as ca

    if isinstance(e, Num):
        return ca.SX(e.value)
    if isinstance(e, Const):
        return ca.SX(CONSTANTS[e.name])
    if isinstance(e, Sym):
        return env[e.name]
    if isinstance(e, Neg):
        return -to_casadi(e.arg, env)
    if isinstance(e, Call):
        return getattr(ca, FUNCTIONS[e.func][1])(to_casadi(e.arg, env))
    if isinstance(e, BinOp):
        a, b = to_casadi(e.left, env), to_casadi(e.right, env)
        if e.op == "**":
            p = _numeric(e.right)
            if p is not None and float(p).is_integer():
                return ca.constpow(a, ca.SX(p))
            return a ** b
        return {"+": lambda: a + b, "-": lambda: a - b, "*": lambda: a * b,
                "/": lambda: a / b}[e.op]()
    raise TypeError(f"unresolved expression node {e!r}")
