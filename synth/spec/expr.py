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
import warnings
from collections.abc import Callable

from synth.errors import ExpressionError
from synth.spec.convert import nonfinite_constant, to_casadi, to_sympy
from synth.spec.ir import (
    CONSTANTS,
    FUNCTIONS,
    BinOp,
    Call,
    Const,
    Expr,
    Indexed,
    Neg,
    Num,
    ParsedExpr,
    Sym,
    free_symbols,
    lift_numbers,
    substitute_k,
)

MAX_LENGTH = 2000       # characters in one expression string
MAX_DEPTH = 200         # nesting depth of the parse tree (a flat sum of m terms nests m deep)
MAX_PAREN_DEPTH = 40    # bracket nesting, checked on the text before ast.parse
MAX_NODES = 500         # nodes in one parse tree
MAX_EXPONENT = 64       # |p| in a ** p with a numeric exponent
MAX_NUMBER = 1e12       # magnitude of a literal


# The IR and the converters live in their own modules; every name stays importable from here.
__all__ = [
    "CONSTANTS", "FUNCTIONS", "MAX_DEPTH", "MAX_EXPONENT", "MAX_LENGTH", "MAX_NODES", "MAX_NUMBER", "MAX_PAREN_DEPTH",
    "BinOp", "Call", "Const", "Expr", "Indexed", "Neg", "Num", "ParsedExpr", "Sym", "free_symbols",
    "lift_numbers", "nonfinite_constant", "parse", "substitute_k", "to_casadi", "to_sympy",
]

_BINOPS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


def parse(source: object, *, allowed: Callable[[str], bool], field: str = "",
          path: str | None = None, line: int | None = None,
          allow_indexed: bool = False, expected: str | None = None) -> ParsedExpr:
    """Parse ``source`` into the IR, accepting only names for which ``allowed`` is true.

    ``allowed`` decides which variable names a field may use (``t`` for the leader,
    ``x1..xk`` for a regressor, ...); ``expected`` describes them for error messages.
    Numbers given as YAML numbers are accepted too. Constant subexpressions are
    evaluated in floating point while parsing, so that overflow, division by zero and
    domain errors (``sqrt(-1)``) are refused here rather than met in generated code.
    """
    def fail(msg: str) -> ExpressionError:
        return ExpressionError(msg, path=path, field=field, line=line)

    if isinstance(source, bool):
        raise fail("expected an expression or a number, got a boolean")
    if isinstance(source, (int, float)):
        value = _finite_float(source)
        if value is None or abs(value) > MAX_NUMBER:
            raise fail(f"number {_short(source)} is not finite or exceeds {MAX_NUMBER:g}")
        return ParsedExpr(repr(source), Num(value))
    if not isinstance(source, str):
        raise fail(f"expected an expression string, got {type(source).__name__}")
    tree = _source_tree(source, fail)
    hint = f"; this field may use {expected}" if expected else ""
    out = _Walker(fail, allowed, allow_indexed, hint).walk(tree.body, 0)[0]
    folded = nonfinite_constant(out)
    if folded is not None:
        raise fail(f"a part of the expression simplifies to the constant {folded} (as 1/(x2-x2) or log(x1-x1) "
                   "do), which no generated code can compute; rewrite it so that it is finite")
    return ParsedExpr(source, out)


def _source_tree(source: str, fail: Callable[[str], ExpressionError]) -> ast.Expression:
    """The checks on the text itself, then ``ast.parse``: nothing reaches the parser unbounded."""
    if len(source) > MAX_LENGTH:
        raise fail(f"expression is {len(source)} characters long; the limit is {MAX_LENGTH}")
    if not source.strip():
        raise fail("expression is empty")
    if not source.isascii():
        # Python folds look-alike Unicode letters into ASCII names (NFKC); refuse them
        # so that what a reader sees is what is parsed.
        bad = next(ch for ch in source if not ch.isascii())
        raise fail(f"character {bad!r} is not allowed; write expressions in plain ASCII")
    # Cheap depth guard before ast.parse, whose C parser can itself overflow.
    depth = 0
    for ch in source:
        depth += ch in "([{"
        depth -= ch in ")]}"
        if depth > MAX_PAREN_DEPTH:
            raise fail(f"expression nests brackets deeper than {MAX_PAREN_DEPTH} levels; simplify it")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # SyntaxWarnings of refused literals
            return ast.parse(source.strip(), mode="eval")
    except (SyntaxError, ValueError, RecursionError, MemoryError, OverflowError) as exc:
        raise fail(f"not a valid expression ({type(exc).__name__}); write it like sin(x1) + 2*x2**2") from None


class _Walker:
    """The whitelist walk of one expression's parse tree, counting its nodes."""

    def __init__(self, fail: Callable[[str], ExpressionError], allowed: Callable[[str], bool],
                 allow_indexed: bool, hint: str) -> None:
        self.fail, self.allowed, self.allow_indexed, self.hint = fail, allowed, allow_indexed, hint
        self.count = 0

    def walk(self, node: ast.AST, level: int) -> tuple[Expr, float | None]:
        """Return the IR of ``node`` and its value when it is a constant."""
        fail, walk = self.fail, self.walk
        self.count += 1
        if self.count > MAX_NODES:
            raise fail(f"expression has more than {MAX_NODES} terms; simplify it")
        if level > MAX_DEPTH:
            raise fail(f"expression nests deeper than {MAX_DEPTH} levels; simplify it")
        if isinstance(node, (ast.Constant, ast.Name)):
            return self.leaf(node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)):
            arg, val = walk(node.operand, level + 1)
            if isinstance(node.op, ast.UAdd):
                return arg, val
            return Neg(arg), (None if val is None else -val)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitXor):
            raise fail("'^' is not a power here (it is bitwise xor in this syntax); use ** for powers, "
                       "as in x1**2")
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            op = _BINOPS[type(node.op)]
            (left, lval), (right, rval) = walk(node.left, level + 1), walk(node.right, level + 1)
            if op == "**":
                _check_exponent(right, rval, fail)
            if op == "/" and rval == 0.0:
                raise fail("division by zero")
            value = None
            if lval is not None and rval is not None:
                value = _fold(op, lval, rval, fail)
            return BinOp(op, left, right), value
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name):
                raise fail("only plain function calls such as sin(x1) are allowed")
            if node.func.id not in FUNCTIONS:
                raise fail(f"unknown function '{node.func.id}'; allowed: {', '.join(sorted(FUNCTIONS))}")
            if node.keywords or len(node.args) != 1 or isinstance(node.args[0], ast.Starred):
                raise fail(f"function '{node.func.id}' takes exactly one plain argument, as in "
                           f"{node.func.id}(x1)")
            arg, val = walk(node.args[0], level + 1)
            value = None if val is None else _fold_call(node.func.id, val, fail)
            return Call(node.func.id, arg), value
        if isinstance(node, ast.Subscript):
            if self.allow_indexed:
                return _indexed(node, fail, self.allowed), None
            raise fail("indexing such as x[k] is only allowed in a generic 'k' regressor; "
                       "write the state by name, as in x2")
        if isinstance(node, ast.Attribute):
            raise fail("attribute access (a.b) is not allowed; use plain names and functions such as abs(x1)")
        what = _REFUSED.get(type(node).__name__, f"'{type(node).__name__}'")
        raise fail(f"{what} not allowed; use numbers, variables, + - * / ** and "
                   f"functions {', '.join(sorted(FUNCTIONS))}")

    def leaf(self, node: ast.Constant | ast.Name) -> tuple[Expr, float | None]:
        """A number, a constant (pi, e) or an allowed variable name."""
        fail = self.fail
        if isinstance(node, ast.Constant):
            value = node.value
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise fail(f"literal {_short(value)} is not a real number")
            num = _finite_float(value)
            if num is None or abs(num) > MAX_NUMBER:
                raise fail(f"number {_short(value)} is not finite or exceeds {MAX_NUMBER:g}")
            return Num(num), num
        if node.id in CONSTANTS:
            return Const(node.id), CONSTANTS[node.id]
        if node.id in FUNCTIONS:
            raise fail(f"function '{node.id}' must be called, as in {node.id}(x1)")
        if not self.allowed(node.id):
            raise fail(f"unknown symbol '{node.id}'{self.hint}")
        return Sym(node.id), None


# Names for the refused Python constructs in messages (users need not know ast).
_REFUSED = {
    "Compare": "comparisons are", "BoolOp": "'and'/'or' are", "IfExp": "'if ... else' is",
    "Lambda": "lambda is", "ListComp": "comprehensions are", "SetComp": "comprehensions are",
    "DictComp": "comprehensions are", "GeneratorExp": "generator expressions are",
    "JoinedStr": "f-strings are", "FormattedValue": "f-strings are", "NamedExpr": "':=' is",
    "Starred": "'*' unpacking is", "Tuple": "tuples are", "List": "lists are", "Dict": "dicts are",
    "Set": "sets are", "Await": "'await' is", "Yield": "'yield' is", "YieldFrom": "'yield' is",
    "Slice": "slices are", "BinOp": "this operator is (only + - * / ** are)",
    "UnaryOp": "this operator is (only unary minus is)",
}


def _short(value: object, limit: int = 40) -> str:
    text = repr(value) if not isinstance(value, int) or value.bit_length() < 200 else "<huge integer>"
    return text if len(text) <= limit else text[:limit] + "..."


def _finite_float(value: int | float) -> float | None:
    try:
        out = float(value)
    except OverflowError:
        return None
    return out if math.isfinite(out) else None


def _fold(op: str, a: float, b: float, fail: Callable[[str], ExpressionError]) -> float:
    """Evaluate a constant binary operation in floating point, refusing what C could not hold."""
    try:
        if op == "+":
            out = a + b
        elif op == "-":
            out = a - b
        elif op == "*":
            out = a * b
        elif op == "/":
            out = a / b
        else:
            if a == 0.0 and b < 0:
                raise fail("0 raised to a negative power (division by zero)")
            if a < 0 and not float(b).is_integer():
                raise fail(f"a negative number raised to the non-integer power {b:g} is not real")
            out = a ** b
    except (OverflowError, ZeroDivisionError):
        out = math.inf
    if isinstance(out, complex) or not math.isfinite(out):
        raise fail("a constant part of the expression overflows double precision; simplify it")
    return out


_MATH: dict[str, Callable[[float], float]] = {
         "sin": math.sin, "cos": math.cos, "tan": math.tan, "asin": math.asin, "acos": math.acos,
         "atan": math.atan, "sinh": math.sinh, "cosh": math.cosh, "tanh": math.tanh, "exp": math.exp,
         "log": math.log, "sqrt": math.sqrt, "abs": abs}


def _fold_call(func: str, arg: float, fail: Callable[[str], ExpressionError]) -> float:
    try:
        out = _MATH[func](arg)
    except ValueError:
        raise fail(f"{func}({arg:g}) is undefined (outside the domain of {func})") from None
    except OverflowError:
        out = math.inf
    if not math.isfinite(out):
        raise fail(f"{func}({arg:g}) overflows double precision")
    return out


def _check_exponent(exponent: Expr, value: float | None, fail: Callable[[str], ExpressionError]) -> None:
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
