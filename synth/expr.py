"""Whitelisted expressions from untrusted spec strings.

A spec string is parsed with :func:`ast.parse` and walked node by node. Only
numbers, names, ``+ - * / **``, unary minus/plus, subscripts ``x[k]``/``x[k-1]``
and calls to the functions in :data:`FUNCTIONS` are accepted; everything else is
refused with an :class:`ExpressionError`. Nothing is ever evaluated by Python:
the parse tree becomes a small immutable IR (:class:`Expr`) that is converted to
SymPy or CasADi by table-driven walkers.
"""

from __future__ import annotations

import ast
import math
from dataclasses import dataclass
from typing import Callable, Mapping, Union

from .errors import ExpressionError

MAX_LENGTH = 2000       # characters in one expression string
MAX_DEPTH = 40          # nesting depth of the parse tree
MAX_NODES = 500         # nodes in one parse tree
MAX_EXPONENT = 64       # |p| in a ** p with a numeric exponent
MAX_NUMBER = 1e12       # magnitude of a literal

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
    arg: "Expr"


@dataclass(frozen=True)
class BinOp:
    op: str          # one of + - * / **
    left: "Expr"
    right: "Expr"


@dataclass(frozen=True)
class Call:
    func: str
    arg: "Expr"


Expr = Union[Num, Sym, Const, Indexed, Neg, BinOp, Call]

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


@dataclass(frozen=True)
class ParsedExpr:
    """An expression together with the source text it came from (for messages)."""
    source: str
    tree: Expr

    def symbols(self) -> frozenset[str]:
        return free_symbols(self.tree)


def parse(source: object, *, allowed: Callable[[str], bool], field: str = "",
          path: str | None = None, line: int | None = None,
          allow_indexed: bool = False) -> ParsedExpr:
    """Parse ``source`` into the IR, accepting only names for which ``allowed`` is true.

    ``allowed`` decides which variable names a field may use (``t`` for the leader,
    ``x1..xk`` for a regressor, ...). Numbers given as YAML numbers are accepted too.
    """
    def fail(msg: str) -> ExpressionError:
        return ExpressionError(msg, path=path, field=field, line=line)

    if isinstance(source, bool):
        raise fail("expected an expression or a number, got a boolean")
    if isinstance(source, (int, float)):
        if not math.isfinite(source) or abs(source) > MAX_NUMBER:
            raise fail(f"number {source!r} is not finite or exceeds {MAX_NUMBER:g}")
        return ParsedExpr(repr(source), Num(float(source)))
    if not isinstance(source, str):
        raise fail(f"expected an expression string, got {type(source).__name__}")
    if len(source) > MAX_LENGTH:
        raise fail(f"expression is {len(source)} characters long; the limit is {MAX_LENGTH}")
    if not source.strip():
        raise fail("expression is empty")
    # Cheap depth guard before ast.parse, whose C parser can itself overflow.
    depth = 0
    for ch in source:
        depth += ch in "([{"
        depth -= ch in ")]}"
        if depth > MAX_DEPTH:
            raise fail(f"expression nests deeper than {MAX_DEPTH} levels")
    try:
        tree = ast.parse(source.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError) as exc:
        raise fail(f"not a valid expression ({type(exc).__name__}); write it like sin(x1) + 2*x2**2") from None

    count = 0

    def walk(node: ast.AST, level: int) -> Expr:
        nonlocal count
        count += 1
        if count > MAX_NODES:
            raise fail(f"expression has more than {MAX_NODES} terms")
        if level > MAX_DEPTH:
            raise fail(f"expression nests deeper than {MAX_DEPTH} levels")
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise fail(f"literal {value!r} is not a real number")
            if not math.isfinite(float(value)) or abs(value) > MAX_NUMBER:
                raise fail(f"number {value!r} exceeds {MAX_NUMBER:g}")
            return Num(float(value))
        if isinstance(node, ast.Name):
            if node.id in CONSTANTS:
                return Const(node.id)
            if node.id in FUNCTIONS:
                raise fail(f"function '{node.id}' must be called, as in {node.id}(x1)")
            if not allowed(node.id):
                raise fail(f"unknown symbol '{node.id}'")
            return Sym(node.id)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            arg = walk(node.operand, level + 1)
            return Neg(arg) if isinstance(node.op, ast.USub) else arg
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            op = _BINOPS[type(node.op)]
            left, right = walk(node.left, level + 1), walk(node.right, level + 1)
            if op == "**":
                _check_exponent(right, fail)
            return BinOp(op, left, right)
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise fail("only plain function calls such as sin(x1) are allowed")
            if node.func.id not in FUNCTIONS:
                raise fail(f"unknown function '{node.func.id}'; allowed: {', '.join(sorted(FUNCTIONS))}")
            if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
                raise fail(f"function '{node.func.id}' takes exactly one argument")
            return Call(node.func.id, walk(node.args[0], level + 1))
        if isinstance(node, ast.Subscript) and allow_indexed:
            return _indexed(node, fail, allowed)
        if isinstance(node, ast.Attribute):
            raise fail("attribute access is not allowed")
        raise fail(f"'{type(node).__name__}' is not allowed; use numbers, variables, + - * / ** and "
                   f"functions {', '.join(sorted(FUNCTIONS))}")

    return ParsedExpr(source, walk(tree.body, 0))


def _check_exponent(exponent: Expr, fail: Callable[[str], ExpressionError]) -> None:
    value = _numeric(exponent)
    if value is not None and abs(value) > MAX_EXPONENT:
        raise fail(f"exponent {value:g} is larger than {MAX_EXPONENT}")
    if value is None and _has_power(exponent):
        raise fail("nested symbolic exponents (a**b**c) are not allowed")


def _has_power(e: Expr) -> bool:
    if isinstance(e, BinOp):
        return e.op == "**" or _has_power(e.left) or _has_power(e.right)
    if isinstance(e, (Neg, Call)):
        return _has_power(e.arg)
    return False


def _numeric(e: Expr) -> float | None:
    if isinstance(e, Num):
        return e.value
    if isinstance(e, Neg):
        inner = _numeric(e.arg)
        return None if inner is None else -inner
    return None


def _indexed(node: ast.Subscript, fail: Callable[[str], ExpressionError],
             allowed: Callable[[str], bool]) -> Indexed:
    if not (isinstance(node.value, ast.Name) and node.value.id == "x"):
        raise fail("only x[...] may be indexed, as in x[k] or x[k-1]")
    idx = node.slice
    if isinstance(idx, ast.Name) and idx.id == "k":
        return Indexed("x", 0)
    if (isinstance(idx, ast.BinOp) and isinstance(idx.op, (ast.Add, ast.Sub))
            and isinstance(idx.left, ast.Name) and idx.left.id == "k"
            and isinstance(idx.right, ast.Constant) and type(idx.right.value) is int
            and 0 <= idx.right.value <= 64):
        off = idx.right.value
        return Indexed("x", off if isinstance(idx.op, ast.Add) else -off)
    raise fail("an index must be k, k+N or k-N with a small integer N, as in x[k-1]")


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
