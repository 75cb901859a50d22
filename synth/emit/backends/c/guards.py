"""Run-time guards in a kernel's text, placed where a static analyser sees them.

The API layer tests a kernel's outputs after the call (|zeta| < 1 and every output finite),
which keeps NaN and Inf from the actuator but lets the kernel compute them first: the
logarithm of the error transform at |zeta| >= 1, an ``exp`` that overflows (the Nussbaum
gain exp(chi^2) of a large chi). A sound analysis (Frama-C Eva, docs/reliability.md) flags
every such operation. So each risky operation gets a test just before it, on the very value
it uses, and the kernel returns 1 when the test fails:

* the funnel: right after the value of an output named ``zeta*`` is computed, |zeta| < 1 is
  tested before any use, so no transform runs outside its funnel (the test is spelled as two
  comparisons, not ``fabs``, so that the analysis narrows zeta by it);
* ``exp(y)``: y <= log(largest finite real), so the result is finite;
* ``log(y)``: y > 0.

The funnel guard returns at once, writing every output: those already computed with their
values (zeta among them, so the API layer reports a funnel left as PERFORMANCE_VIOLATED as
before), the others 0. An ``exp`` or ``log`` guard that fails notes it and puts its bound in
place of y (the largest exp argument, 1 for log), and the kernel runs to its end and returns 1:
every output is then written, zeta with its own value, and the API layer's failure path
decides the status from zeta as it did when the overflow reached the outputs.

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

_OUT = re.compile(r"^\s*res\[(\d+)\]\[(\d+)\]=([^;]+);$")
_CALL = re.compile(r"^(\s*)[A-Za-z_]\w*=(exp|log)\(([A-Za-z_]\w*)\);$")
_REG = re.compile(r"[A-Za-z_]\w*")


def _assigns(line: str, reg: str) -> bool:
    return line.lstrip().startswith(reg + "=")


def guard_kernel(text: str, f: ca.Function, prec: Precision) -> str:
    """``text`` (one rewritten kernel) with the guards of the module docstring."""
    lines = text.split("\n")
    outs = [(i, m) for i, line in enumerate(lines) if (m := _OUT.match(line))]
    expected = sum(f.nnz_out(i) for i in range(f.n_out()))
    if len(outs) != expected or len({(m.group(1), m.group(2)) for _, m in outs}) != expected:
        return text
    # each output: (its line, the line that last assigned its value before it, the value)
    written = []
    for i, m in outs:
        value = m.group(3)
        reg = _REG.fullmatch(value)
        last = max((k for k in range(i) if _assigns(lines[k], value)), default=-1) if reg else -1
        written.append((i, last, f"res[{m.group(1)}][{m.group(2)}]", value))

    def exit_at(p: int, indent: str) -> list[str]:
        """The early return before line ``p``: every output not yet written."""
        body = [f"{indent}  {lhs}={value if last < p else '0.'};"
                for line, last, lhs, value in written if line >= p]
        return body + [f"{indent}  return 1;", f"{indent}}}"]

    inserts: dict[int, list[str]] = {}
    funnels = [f.index_out(name) for name in f.name_out() if name.startswith("zeta")]
    for line, last, lhs, value in written:
        if int(lhs[4:lhs.index("]")]) in funnels and last >= 0:
            p = last + 1
            indent = re.match(r"\s*", lines[last]).group(0)
            inserts.setdefault(p, []).extend(
                [f"{indent}if (!(({value} > -1.) && ({value} < 1.))) {{"] + exit_at(p, indent))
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
    end = max(k for k, line in enumerate(lines) if line.strip() == "return 0;")
    if flagged:
        lines[end] = lines[end].replace("return 0;", "return fail;")
        # the flag is the function's first declaration, after its header line
        inserts.setdefault(1, []).insert(0, "  int fail = 0;")
    out: list[str] = []
    for p, line in enumerate(lines):
        out.extend(inserts.get(p, ()))
        out.append(line)
    return "\n".join(out)
