"""LaTeX helpers of the report: printing SymPy expressions in the paper's notation and
breaking long displays over aligned lines."""

from __future__ import annotations

import numpy as np
import sympy as sp
from sympy.printing.latex import LatexPrinter

from synth.law.sympy_law import Definition, number, performance_t
from synth.spec.model import Agent

LINE_CHARS = 420          # LaTeX characters per line of a broken display


def latex_of(expr, names: dict | None = None) -> str:
    return sp.latex(expr, symbol_names=names or {}, ln_notation=True)


def display(lhs: str, rhs_terms: list[str]) -> str:
    """``$$lhs = t1 + t2 ...$$``, broken over aligned lines when it is long."""
    pieces = []
    for k, term in enumerate(rhs_terms):
        if k == 0:
            pieces.append(term)
        elif term.startswith("-"):
            pieces.append("- " + term[1:].lstrip())
        else:
            pieces.append("+ " + term)
    if sum(len(p) for p in pieces) <= LINE_CHARS:
        return f"$$\n{lhs} = {' '.join(pieces) if pieces else '0'}\n$$\n"
    lines, cur = [], ""
    for p in pieces:
        if cur and len(cur) + len(p) > LINE_CHARS:
            lines.append(cur)
            cur = ""
        cur = f"{cur} {p}".strip()
    lines.append(cur)
    body = " \\\\\n  &\\quad ".join(lines)
    return f"$$\n\\begin{{aligned}}\n{lhs} = {{}} & {body}\n\\end{{aligned}}\n$$\n"


def latex_terms(expr, names: dict) -> list[str]:
    printer = LatexPrinter({"symbol_names": names, "ln_notation": True})
    if not isinstance(expr, sp.Basic):  # a plain number (never a string)
        expr = sp.Integer(expr) if isinstance(expr, int) else sp.Float(expr)
    if expr.is_Add:
        return [printer.doprint(t) for t in printer._as_ordered_terms(expr)]
    return [printer.doprint(expr)]


def definition_tex(df: Definition, names: dict) -> str:
    terms = [t for term in df.terms for t in latex_terms(term, names)] if df.terms else latex_terms(df.expr, names)
    return display(df.latex_name, terms)


def perf_tex(p0: float, pinf: float, iota: float) -> str:
    t = sp.Symbol("t")
    return latex_of(performance_t(p0, pinf, iota, t, 1)[0])


def num_tex(v: float) -> str:
    return latex_of(number(v))


def gamma_tex(a: Agent) -> str:
    G = np.array(a.gamma)
    if a.d == 1:
        return num_tex(G[0, 0])
    if np.allclose(G, np.diag(np.diag(G))):
        return r"\operatorname{diag}(" + ", ".join(num_tex(v) for v in np.diag(G)) + ")"
    return latex_of(sp.Matrix([[number(v) for v in row] for row in a.gamma]))



def vec_tex(items, names) -> str:
    if len(items) == 1:
        return latex_of(items[0], names)
    return latex_of(sp.Matrix(items), names)



def vector_display(vector: str, comps: list[Definition], names: dict) -> str:
    rows = [" ".join(join_terms([t for term in (c.terms or (c.expr,)) for t in latex_terms(term, names)])) for c in comps]
    if sum(len(r) for r in rows) > 2 * LINE_CHARS:
        return "\n".join(definition_tex(c, names) for c in comps)
    body = r" \\ ".join(rows)
    return f"$$\n{vector} = \\begin{{bmatrix}} {body} \\end{{bmatrix}}\n$$\n"


def join_terms(terms: list[str]) -> list[str]:
    return [t if k == 0 else ("- " + t[1:].lstrip() if t.startswith("-") else "+ " + t) for k, t in enumerate(terms)]
