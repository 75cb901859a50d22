"""Run-time guards in a kernel's text, placed where a static analyser sees them.

The API layer tests a kernel's outputs after the call (|zeta| < 1 and every output finite),
which keeps NaN and Inf from the actuator but lets the kernel compute them first: the
logarithm of the error transform at |zeta| >= 1, an ``exp`` that overflows (the Nussbaum
gain exp(chi^2) of a large chi). A sound analysis (Frama-C Eva, docs/reliability.md) flags
every such operation. So each risky operation gets a test just before it, on the very value
it uses:

* the funnel: right after each normalised error is computed (an output named ``zeta*``, and
  the xi of every transform log((1 + xi)/(1 - xi))), |xi| < 1 is tested before any use, so no
  transform runs outside its funnel (spelled as two comparisons, not ``fabs``, so that the
  analysis narrows xi by it);
* ``exp(y)``: y <= log(largest finite real), so the result is finite;
* ``log(y)``: y > 0.

A funnel guard returns 2 at once, writing every output: those already computed with their
values (zeta among them), a funnel output not yet computed with the value tested, the others
0; the API layer reports PERFORMANCE_VIOLATED (NONFINITE_OUTPUT for a NaN zeta), as before.
Under ``synth --proof eva`` the bound may be the spec's ``proof.zeta`` < 1: the proven funnel.

An ``exp`` or ``log`` guard that fails notes it and puts its bound in place of y (the largest
exp argument, 1 for log); the kernel runs to its end and returns 1. Every output is then
written, zeta with its own value, and the API layer's failure path decides the status from
zeta as it did when the overflow reached the outputs.

Under ``synth --proof eva`` (``bound_operands``) every register that a product or a quotient uses
(both factors of ``a*b`` and of ``casadi_sq(a)``, the numerator of ``a/b``) is tested against
:data:`OPERAND_MAX` first, once per value: a product of two such values is finite, and so are the
sums the law builds of them, which the interval analysis then bounds (docs/reliability.md: without
it, Eva's intervals lose the correlation between the factors of the law's higher derivatives and
bound them past binary32's 3.4e38 where the true values stay many orders below). A failed test is
an exp guard's: 0 in place of the value, the kernel runs to its end and returns 1.

Only CasADi's straight-line text is guarded: every output written once as
``res[i][k]=<value>;``. A kernel in another form (a split kernel's pieces) is left as it is.
"""

from __future__ import annotations

import re

import casadi as ca

from synth.emit.backends.c.config import Precision

# The largest argument whose exp is finite, rounded down: log(DBL_MAX) = 709.78..,
# log(FLT_MAX) = 88.72..
EXP_MAX = {"double": "709.78", "float": "88.72"}

# The operand bound of ``bound_operands``: its square is 1e-8 of the largest finite real (1e300 of
# DBL_MAX's 1.8e308, 1e30 of FLT_MAX's 3.4e38), the headroom for the sums of products.
OPERAND_MAX = {"double": 1e150, "float": 1e15}

_OUT = re.compile(r"^\s*res\[(\d+)\]\[(\d+)\]=([^;]+);$")
_CALL = re.compile(r"^(\s*)[A-Za-z_]\w*=(exp|log)\(([A-Za-z_]\w*)\);$")
_REG = re.compile(r"[A-Za-z_]\w*")
# A product, a quotient or a square as CasADi prints them: `a=(b*c);`, `a=(b/c);`, `a=P_casadi_sq(b);`.
_NUM = r"(?:[A-Za-z_]\w*|-?[0-9][0-9.eE+-]*f?)"
_BINARY = re.compile(rf"^(\s*)([A-Za-z_]\w*)=\(({_NUM})([*/])({_NUM})\);$")
_SQUARE = re.compile(r"^(\s*)([A-Za-z_]\w*)=\w*casadi_sq\(([A-Za-z_]\w*)\);$")
# The transform log((1 + xi)/(1 - xi)) as CasADi prints it: three lines, with `one` holding 1.
_PLUS = re.compile(r"^\s*(\w+)=\((\w+)\+(\w+)\);$")
_MINUS = re.compile(r"^\s*(\w+)=\((\w+)-(\w+)\);$")
_RATIO = re.compile(r"^\s*(\w+)=\((\w+)/(\w+)\);$")


def _assigns(line: str, reg: str) -> bool:
    return line.lstrip().startswith(reg + "=")


def _last_assignment(lines: list[str], reg: str, before: int) -> int:
    return max((k for k in range(before) if _assigns(lines[k], reg)), default=-1)


def _transforms(lines: list[str]) -> list[tuple[int, str]]:
    """The error transforms log((1 + xi)/(1 - xi)) of the text: (line of ``1 + xi``, xi's register)."""
    found = []
    for p in range(len(lines) - 2):
        m1, m2, m3 = _PLUS.match(lines[p]), _MINUS.match(lines[p + 1]), _RATIO.match(lines[p + 2])
        if not (m1 and m2 and m3):
            continue
        one, xi = m1.group(2), m1.group(3)
        if (m2.group(2), m2.group(3)) != (one, xi) or m3.groups() != (m1.group(1), m1.group(1), m2.group(1)):
            continue
        if lines[_last_assignment(lines, one, p)].strip() == f"{one}=1.;":
            found.append((p, xi))
    return found


def _operand_guards(lines: list[str], prec: Precision, inserts: dict[int, list[str]]) -> bool:
    """Insert the ``bound_operands`` test of every register a product or quotient uses, once per
    value (a register is tested again only after it is reassigned); whether any was inserted."""
    bound = f"{OPERAND_MAX[prec.name]:.0e}{prec.suffix}"
    tested: set[str] = set()
    count = 0
    for p, line in enumerate(lines):
        m, sq = _BINARY.match(line), _SQUARE.match(line)
        if m:
            indent, lhs = m.group(1), m.group(2)
            used = [m.group(3), m.group(5)] if m.group(4) == "*" else [m.group(3)]
        elif sq:
            indent, lhs, used = sq.group(1), sq.group(2), [sq.group(3)]
        else:
            lhs, _, value = line.partition("=")
            # a register holding a constant needs no test: mark it tested
            (tested.add if re.fullmatch(rf"{_NUM};", value.strip()) and _REG.fullmatch(lhs.strip()) and
             not _REG.fullmatch(value.strip()[:-1]) else tested.discard)(lhs.strip())
            continue
        for reg in dict.fromkeys(used):
            if _REG.fullmatch(reg) and reg not in tested:
                tested.add(reg)
                count += 1
                inserts.setdefault(p, []).extend([f"{indent}if (!(({reg} > -{bound}) && ({reg} < {bound}))) {{",
                                                  f"{indent}  fail = 1;", f"{indent}  {reg} = {prec.literal(0.0)};",
                                                  f"{indent}}}"])
        tested.discard(lhs)
    return count > 0


def guard_kernel(text: str, f: ca.Function, prec: Precision, funnel_bound: float = 1.0,
                 bound_operands: bool = False) -> str:
    """``text`` (one rewritten kernel) with the guards of the module docstring; the funnel guards
    test |zeta| < ``funnel_bound`` (1: the funnel itself); ``bound_operands`` adds the operand
    bounds of synth --proof eva."""
    bound = "1." if funnel_bound == 1.0 else repr(float(funnel_bound))
    lines = text.split("\n")
    outs = [(i, m) for i, line in enumerate(lines) if (m := _OUT.match(line))]
    expected = sum(f.nnz_out(i) for i in range(f.n_out()))
    if len(outs) != expected or len({(m.group(1), m.group(2)) for _, m in outs}) != expected:
        return text
    funnels = {str(f.index_out(name)) for name in f.name_out() if name.startswith("zeta")}
    # each output: (its line, the line that last assigned its value before it, lhs, value, a funnel's)
    written = [(i, _last_assignment(lines, m.group(3), i) if _REG.fullmatch(m.group(3)) else -1,
                f"res[{m.group(1)}][{m.group(2)}]", m.group(3), m.group(1) in funnels) for i, m in outs]
    inserts: dict[int, list[str]] = {}
    guarded: set[tuple[str, int]] = set()

    def funnel_guard(reg: str, defined: int) -> None:
        """|reg| < 1 tested right after line ``defined``, else return with every output written:
        those computed with their values, a funnel output not yet computed with reg, the rest 0."""
        if (reg, defined) in guarded:
            return
        guarded.add((reg, defined))
        p = defined + 1
        indent = lines[defined][:len(lines[defined]) - len(lines[defined].lstrip())]
        body = [f"{indent}  {lhs}={value if last < p else (reg if funnel else '0.')};"
                for line, last, lhs, value, funnel in written if line >= p]
        inserts.setdefault(p, []).extend([f"{indent}if (!(({reg} > -{bound}) && ({reg} < {bound}))) {{", *body,
                                          f"{indent}  return 2;", f"{indent}}}"])

    for _line, last, _lhs, value, funnel in written:
        if funnel and last >= 0:
            funnel_guard(value, last)
    for p, xi in _transforms(lines):
        defined = _last_assignment(lines, xi, p)
        if defined >= 0:
            funnel_guard(xi, defined)
    flagged = False
    for p, line in enumerate(lines):
        m = _CALL.match(line)
        if m:
            indent, func, arg = m.groups()
            bound = EXP_MAX[prec.name] if func == "exp" else "1."
            test = f"{arg} <= {bound}" if func == "exp" else f"{arg} > 0."
            inserts.setdefault(p, []).extend([f"{indent}if (!({test})) {{", f"{indent}  fail = 1;",
                                              f"{indent}  {arg} = {bound};", f"{indent}}}"])
            flagged = True
    if bound_operands and _operand_guards(lines, prec, inserts):
        flagged = True
    if flagged:
        end = max(k for k, line in enumerate(lines) if line.strip() == "return 0;")
        lines[end] = lines[end].replace("return 0;", "return fail;")
        # the flag is the function's first declaration, after its header line
        inserts.setdefault(1, []).insert(0, "  int fail = 0;")
    out: list[str] = []
    for p, line in enumerate(lines):
        out.extend(inserts.get(p, ()))
        out.append(line)
    return "\n".join(out)


# CasADi's fmax helper, spelled with comparisons: C99's fmax (a NaN argument gives the other) for
# every input, but a test that Frama-C Eva narrows by, where its contract of <math.h>'s fmax bounds
# nothing (the saturation's u_max / max(|v|, u_max) was a possible division by 0 to it).
FMAX_HELPER = """static casadi_real casadi_fmax(casadi_real x, casadi_real y) {
  /* fmax by comparisons (synth/emit/backends/c/guards.py): the analysis narrows by them */
  return (x > y) ? x : (isnan(y) ? x : y);
}"""


def guard_helper(name: str, item: str) -> str:
    """CasADi's helper ``name`` (its text ``item``), with :data:`FMAX_HELPER` for ``casadi_fmax``."""
    return FMAX_HELPER if name == "casadi_fmax" else item
