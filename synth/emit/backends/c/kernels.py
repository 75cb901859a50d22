"""The math kernels, printed by CasADi's CodeGenerator and trimmed to plain C99.

Every distinct CasADi Function of the derived law (agents with identical data share one,
see :func:`synth.derive.derive`) is added once to a ``casadi.CodeGenerator``. Its output
carries a runtime API per function (names, sparsity patterns, checkout/release, version
queries) that synth's own API layer replaces, so only three kinds of top-level items are
kept:

* the auxiliary helpers (``casadi_sq``, ``casadi_sign``, ...), static already;
* the static kernel bodies ``casadi_f<k>``;
* ``static const`` tables that a kept item references (read-only, so reentrant).

Everything kept is renamed into the plant's prefix, retyped to ``<prefix>_real`` and,
for float, converted by :class:`~synth.backends.c.config.Precision`. The kept text is
then checked: no allocation, no I/O, no include, no mutable static state.

CasADi guards every read of an argument and every write of a result with a null-pointer
test (``arg[i] ? arg[i][k] : 0``, ``if (res[i]!=0) ...``), because its callers may omit
any of them. synth's API layer always passes every non-empty argument and every result,
so the tests are removed: they cost branches and duplicated code paths on the hot path
(benchmarks/codegen.py). An empty input (``y_nbr`` of an agent without in-neighbours)
may still be a null pointer; the kernel must not mention it, which is checked.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Iterable

import casadi as ca

from synth.errors import GenerationError
from synth.emit.backends.c.config import Precision

_CODEGEN_OPTIONS = {
    "with_header": False, "with_mem": False, "with_export": False, "main": False, "mex": False,
    "cpp": False, "verbose": False, "casadi_int": "int", "casadi_real": "casadi_real",
    "static_aux": True, "include_math": False, "indent": 2,
}
_KERNEL_DEF = re.compile(r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, "
                         r"(?:casadi_int|int)\* iw, casadi_real\* w, int mem\) \{$")
_WRAPPER = re.compile(r"^int (\w+)\(const casadi_real\*\* arg, casadi_real\*\* res, (?:casadi_int|int)\* iw, "
                      r"casadi_real\* w, int mem\)\{\n\s*return (casadi_f\d+)\(", re.M)
_AUX_DEF = re.compile(r"^static (?:inline )?casadi_real (casadi_[a-z0-9_]+)\(")
_TABLE_DEF = re.compile(r"^static const (?:casadi_int|casadi_real|int) (casadi_[a-z]\d+)\[")
_ARG_TEST = re.compile(r"\barg\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
_RES_TEST = re.compile(r"\bif \(res\[(\d+)\]!=0\) (res\[\1\]\[\d+\]=)")
_FORBIDDEN = re.compile(r"\b(malloc|calloc|realloc|free|alloca|printf|fprintf|sprintf|puts|exit|abort|"
                        r"setjmp|longjmp|goto|extern|volatile|rand|time)\b")


@dataclass(frozen=True)
class Kernel:
    """One printed CasADi Function: how the API layer calls it."""
    function: str           # CasADi name, e.g. control_k0
    c_name: str             # static C name, e.g. paper_k_control_k0
    n_in: int
    n_out: int
    sz_w: int               # real work entries the caller puts on its stack (0: pass a null pointer)
    signature: str          # the CasADi signature, for a comment


@dataclass(frozen=True)
class PrintedKernels:
    """The C text of all kernels (static functions) and their call data, by CasADi name."""
    source: str
    kernels: tuple[Kernel, ...]

    def __getitem__(self, function: str) -> Kernel:
        for k in self.kernels:
            if k.function == function:
                return k
        raise KeyError(function)


def print_kernels(functions: Iterable[ca.Function], prefix: str, prec: Precision) -> PrintedKernels:
    """Print ``functions`` (deduplicated by name) as static C99 in ``prefix``'s namespace."""
    unique: dict[str, ca.Function] = {}
    for f in functions:
        if f.name() in unique:
            if unique[f.name()] is not f and str(unique[f.name()]) != str(f):
                raise GenerationError(f"two different kernels are both named {f.name()!r}")
            continue
        unique[f.name()] = f
    cg = ca.CodeGenerator(f"{prefix}_kernels", dict(_CODEGEN_OPTIONS))
    for f in unique.values():
        cg.add(f)
    dump = cg.dump()
    wrapper_of = {m.group(2): m.group(1) for m in _WRAPPER.finditer(dump)}
    items = _top_level_items(dump)

    kept: list[str] = []
    kernels: list[Kernel] = []
    rename: dict[str, str] = {"casadi_real": f"{prefix}_real", "casadi_int": "int"}
    tables: dict[str, str] = {}
    for item in items:
        first = item.lstrip().split("\n", 1)[0]
        m = _KERNEL_DEF.match(first)
        if m:
            fname = wrapper_of.get(m.group(1))
            if fname not in unique:
                raise GenerationError(f"cannot map CasADi's {m.group(1)} to a kernel")
            f = unique[fname]
            c_name = f"{prefix}_k_{fname}"
            rename[m.group(1)] = c_name
            _check_dense(f)
            kept.append(_rewrite_kernel(item, f))
            kernels.append(Kernel(function=fname, c_name=c_name, n_in=f.n_in(), n_out=f.n_out(),
                                  sz_w=int(f.sz_w()) if _uses(item, "w") else 0,
                                  signature=_signature(f)))
            continue
        m = _AUX_DEF.match(first)
        if m:
            rename[m.group(1)] = f"{prefix}_{m.group(1)}"
            kept.append(item)
            continue
        m = _TABLE_DEF.match(first)
        if m:
            tables[m.group(1)] = item
    body = "\n\n".join(kept)
    # Read-only tables survive only where a kept kernel or helper reads them.
    used_tables = [name for name in sorted(tables) if re.search(rf"\b{name}\b", body)]
    for name in used_tables:
        rename[name] = f"{prefix}_{name}"
    text = "\n\n".join([tables[t] for t in used_tables] + kept)
    text = re.sub(r"\b(" + "|".join(sorted(rename, key=len, reverse=True)) + r")\b",
                  lambda mm: rename[mm.group(1)], text)
    text = prec.convert(text)
    _check_plain_c(text, prefix)
    order = {f: i for i, f in enumerate(unique)}
    kernels.sort(key=lambda k: order[k.function])
    return PrintedKernels(source=text.strip() + "\n", kernels=tuple(kernels))


def _signature(f: ca.Function) -> str:
    ins = ", ".join(f"{f.name_in(i)}[{f.nnz_in(i)}]" for i in range(f.n_in()))
    outs = ", ".join(f"{f.name_out(i)}[{f.nnz_out(i)}]" for i in range(f.n_out()))
    return f"{f.name()}: ({ins}) -> ({outs})"


def _uses(item: str, name: str) -> bool:
    body = item.split("{", 1)[1]
    return re.search(rf"\b{name}\b", body) is not None


def _check_dense(f: ca.Function) -> None:
    """The API passes and receives dense arrays and relies on the kernel writing every output entry."""
    for i in range(f.n_in()):
        if not f.sparsity_in(i).is_dense():
            raise GenerationError(f"kernel {f.name()}: input {f.name_in(i)} is not dense")
    for i in range(f.n_out()):
        if not f.sparsity_out(i).is_dense():
            raise GenerationError(f"kernel {f.name()}: output {f.name_out(i)} is not dense")


def _rewrite_kernel(item: str, f: ca.Function) -> str:
    """Drop the unused CasADi runtime parameters (iw, mem), keep w only where used, and remove
    the null-pointer tests on arguments and results (see the module docstring)."""
    fname = f.name()
    if _uses(item, "iw") or _uses(item, "mem"):
        raise GenerationError(f"kernel {fname} needs CasADi's integer work or memory objects, "
                              "which synth's C backend does not provide")
    header, body = item.split("\n", 1)
    params = "const casadi_real** arg, casadi_real** res, casadi_real* w"
    name = _KERNEL_DEF.match(header).group(1)
    lines = [f"static int {name}({params}) {{"]
    if not _uses(item, "w"):
        lines.append("  (void)w;")
    body = _RES_TEST.sub(r"\2", _ARG_TEST.sub(r"arg[\1][\2]", body))
    for i in range(f.n_in()):
        if f.nnz_in(i) == 0 and re.search(rf"\barg\[{i}\]", body):
            raise GenerationError(f"kernel {fname} reads its empty input {f.name_in(i)}, "
                                  "which the API passes as a null pointer")
    return "\n".join(lines) + "\n" + body


def _top_level_items(source: str) -> list[str]:
    """Split C text into top-level items: preprocessor lines, comments and definitions."""
    items: list[str] = []
    current: list[str] = []
    depth = 0
    for line in source.split("\n"):
        stripped = line.strip()
        if depth == 0 and not current:
            if not stripped or stripped.startswith("#"):
                continue
            if stripped.startswith("/*") and stripped.endswith("*/"):
                continue
        current.append(line)
        if not stripped.startswith("#"):
            depth += line.count("{") - line.count("}")
        if depth == 0 and (stripped.endswith("}") or stripped.endswith(";")):
            items.append("\n".join(current))
            current = []
        elif depth < 0:
            raise GenerationError("unbalanced braces in CasADi's generated code")
    if current:
        raise GenerationError("CasADi's generated code ends inside a definition")
    return items


def _check_plain_c(text: str, prefix: str) -> None:
    """The kernels may use <math.h> only, allocate nothing and keep no mutable state."""
    m = _FORBIDDEN.search(text)
    if m:
        raise GenerationError(f"CasADi's kernel code uses '{m.group(1)}', which synth's C API forbids")
    if "#include" in text:
        raise GenerationError("CasADi's kernel code includes a header beyond <math.h>")
    for line in text.split("\n"):
        if line.startswith("static") and not (line.startswith("static const ")
                                              or line.startswith(f"static int {prefix}_k_")
                                              or line.startswith(f"static {prefix}_real {prefix}_casadi_")
                                              or line.startswith(f"static inline {prefix}_real {prefix}_casadi_")):
            raise GenerationError(f"CasADi's kernel code defines unexpected static state: {line.strip()}")
        if re.match(r"^\s+static\b", line):
            raise GenerationError("CasADi's kernel code keeps a static variable inside a function")
