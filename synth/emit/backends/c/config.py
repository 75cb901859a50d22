"""Printer configuration of the C backend: the arithmetic type and how to spell it.

CasADi prints double-precision C. For ``--precision float`` every math call gets its
C99 float variant (``sin`` -> ``sinf``) and every floating literal an ``f`` suffix, so
the code compiles clean with ``-Wdouble-promotion -Werror`` and never computes in double
behind the firmware's back (a Cortex-M4 has a single-precision FPU only).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from synth.errors import GenerationError

PRECISIONS = ("double", "float")

# C99 <math.h> functions CasADi may print for the whitelisted expression language and
# its derivatives. Data, not code: each maps to its float variant by the suffix "f".
MATH_FUNCTIONS = ("sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh", "tanh",
                  "asinh", "acosh", "atanh", "exp", "expm1", "log", "log1p", "log10", "sqrt",
                  "cbrt", "fabs", "pow", "fmin", "fmax", "floor", "ceil", "fmod", "erf", "hypot",
                  "round", "trunc", "copysign")

_MATH_CALL = re.compile(r"\b(" + "|".join(MATH_FUNCTIONS) + r")\s*\(")
# A C floating literal as CasADi prints it: 4.  2.5  1.9700000000000000e+00  1e-05
_FLOAT_LITERAL = re.compile(r"(?<![\w.])(\d+\.\d*(?:[eE][+-]?\d+)?|\.\d+(?:[eE][+-]?\d+)?|\d+[eE][+-]?\d+)"
                            r"(?![\w.])")


@dataclass(frozen=True)
class Precision:
    """How one precision spells C: the type, the math-call suffix and the literal suffix."""
    name: str           # "double" | "float"
    c_type: str         # "double" | "float"
    suffix: str         # "" | "f": for both math calls and literals

    def math(self, function: str) -> str:
        """The C name of a <math.h> function in this precision (fabs -> fabsf)."""
        return function + self.suffix

    def literal(self, value: float) -> str:
        """A finite real constant as a C literal, exactly round-tripping through double."""
        if value != value or value in (float("inf"), float("-inf")):
            raise GenerationError(f"cannot print the non-finite constant {value!r} as C")
        text = repr(float(value))
        if "e" not in text and "." not in text:
            text += ".0"
        return text + self.suffix

    def convert(self, c_source: str) -> str:
        """Rewrite CasADi's double-precision C text into this precision."""
        if not self.suffix:
            return c_source
        out = _MATH_CALL.sub(lambda m: m.group(1) + self.suffix + "(", c_source)
        return _FLOAT_LITERAL.sub(lambda m: m.group(1) + self.suffix, out)


def precision(name: str) -> Precision:
    """The printer configuration for ``name`` ("double" or "float")."""
    if name == "double":
        return Precision("double", "double", "")
    if name == "float":
        return Precision("float", "float", "f")
    raise GenerationError(f"unknown precision {name!r}; use one of: {', '.join(PRECISIONS)}")


def check_precision(name: str) -> None:
    """Refuse an unknown precision before any work (a GenerationError naming the choices)."""
    precision(name)
