"""CasADi's printed C, read and checked: the fence around synth's text surgery.

The patterns below describe the items CasADi's ``CodeGenerator.dump()`` prints (kernels,
helpers, tables, its runtime API) and the null-pointer tests synth removes; the functions
check each assumption :mod:`synth.emit.backends.c.kernels` relies on and raise a
:class:`~synth.errors.GenerationError` that says which one failed.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Iterable, Sequence

import casadi as ca

from synth.errors import GenerationError

KERNEL_DEF = re.compile(r"^static int (casadi_f\d+)\(const casadi_real\*\* arg, casadi_real\*\* res, "
                         r"(?:casadi_int|int)\* iw, casadi_real\* w, int mem\) \{$")
WRAPPER = re.compile(r"^int (\w+)\(const casadi_real\*\* arg, casadi_real\*\* res, (?:casadi_int|int)\* iw, "
                      r"casadi_real\* w, int mem\)\{\n\s*return (casadi_f\d+)\(", re.M)
AUX_DEF = re.compile(r"^static (?:inline )?casadi_real (casadi_[a-z0-9_]+)\(")
TABLE_DEF = re.compile(r"^static const (?:casadi_int|casadi_real|int) (casadi_[a-z]\d+)\[")
# The patterns that scan whole kernels start with their literal and check the word boundary
# behind it ((?<!\w...) instead of a leading \b): CPython's regex engine then jumps from one
# occurrence of the literal to the next instead of trying every position, 20x faster on the
# megabytes of C of the high orders.
ARG_TEST = re.compile(r"arg(?<!\warg)\[(\d+)\]\? arg\[\1\]\[(\d+)\] : 0")
RES_TEST = re.compile(r"if(?<!\wif) \(res\[(\d+)\]!=0\) (res\[\1\]\[\d+\]=)")
NULL_TESTS = (re.compile(r"arg(?<!\warg)\[\d+\]\s*\?"), re.compile(r"res(?<!\wres)\[\d+\]\s*!="))
# The runtime API CasADi prints per function and per file, which synth's API layer replaces.
RUNTIME_API = re.compile(r"^(?:void|int|casadi_int|casadi_real|const char\*|const casadi_int\*) (\w+)\(")
RUNTIME_SUFFIXES = ("checkout", "release", "incref", "decref", "n_in", "n_out", "default_in", "name_in",
                     "name_out", "sparsity_in", "sparsity_out", "work", "work_bytes", "alloc_mem",
                     "init_mem", "free_mem")
FILE_API = ("casadi_version", "casadi_int_size", "casadi_real_size")
# A constant infinity or NaN (an expression such as 1/(x2-x2) folded by CasADi): CasADi
# prints a macro that synth's kernels do not define, so the C would not compile.
NONFINITE_WORDS = ("casadi_inf", "casadi_nan", "INFINITY", "NAN")
NONFINITE_CONSTANT = re.compile(r"\b(" + "|".join(NONFINITE_WORDS) + r")\b")
FORBIDDEN_WORDS = ("malloc", "calloc", "realloc", "free", "alloca", "printf", "fprintf", "sprintf", "puts", "exit",
                   "abort", "setjmp", "longjmp", "goto", "extern", "volatile", "rand", "time")
FORBIDDEN = re.compile(r"\b(" + "|".join(FORBIDDEN_WORDS) + r")\b")


def word(name: str) -> re.Pattern:
    """``name`` as a whole C token, literal first (see ARG_TEST)."""
    return _word(name)


@functools.lru_cache(maxsize=256)
def _word(name: str) -> re.Pattern:
    e = re.escape(name)
    lead = rf"(?<!\w{e})" if re.match(r"\w", name) else ""
    trail = r"(?!\w)" if re.match(r"\w", name[-1]) else ""
    return re.compile(e + lead + trail)


def first_word(text: str, words: Iterable[str], pattern: re.Pattern) -> re.Match | None:
    """``pattern.search(text)`` (an alternation of ``words`` between \\b), run only when one of
    the words occurs in ``text`` at all: a substring test is a fast scan, the alternation is not."""
    if not any(w in text for w in words):
        return None
    return pattern.search(text)


def nonfinite_constant(text: str) -> re.Match | None:
    """The first constant infinity or NaN CasADi printed in ``text`` (NONFINITE_CONSTANT)."""
    return first_word(text, NONFINITE_WORDS, NONFINITE_CONSTANT)


def runtime_names(cgname: str, printed: Iterable[str]) -> frozenset[str]:
    """The names of the runtime API CasADi prints for the functions ``printed`` in the file ``cgname``.

    Built once per print, so that each dropped item is one set lookup (n = 8 drops about 3400
    items of 244 functions: a scan over every function and suffix per item was 6 M steps)."""
    names = {f"{cgname}_{a}" for a in FILE_API}
    for g in printed:
        names.add(g)
        names.update(f"{g}_{s}" for s in RUNTIME_SUFFIXES)
    return frozenset(names)


def check_runtime_item(first: str, runtime: frozenset[str]) -> None:
    """A dropped item must be CasADi's runtime API (``runtime``, from :func:`runtime_names`):
    anything else is text synth does not know."""
    m = RUNTIME_API.match(first)
    if m is not None and m.group(1) in runtime:
        return
    raise GenerationError(f"CasADi's generated code has an item synth does not recognise "
                          f"({first.strip()[:80]!r}); is CasADi {ca.__version__} a supported version?")


def signature(f: ca.Function) -> str:
    ins = ", ".join(f"{f.name_in(i)}[{f.nnz_in(i)}]" for i in range(f.n_in()))
    outs = ", ".join(f"{f.name_out(i)}[{f.nnz_out(i)}]" for i in range(f.n_out()))
    return f"{f.name()}: ({ins}) -> ({outs})"


def uses(item: str, name: str) -> bool:
    """Whether the body of the C definition ``item`` mentions the token ``name``."""
    return word(name).search(item, item.index("{") + 1) is not None


def check_dense(f: ca.Function) -> None:
    """The API passes and receives dense arrays and relies on the kernel writing every output entry."""
    for i in range(f.n_in()):
        if not f.sparsity_in(i).is_dense():
            raise GenerationError(f"kernel {f.name()}: input {f.name_in(i)} is not dense")
    for i in range(f.n_out()):
        if not f.sparsity_out(i).is_dense():
            raise GenerationError(f"kernel {f.name()}: output {f.name_out(i)} is not dense")


def rewrite_kernel(item: str, f: ca.Function, gather: tuple[int, Sequence[int]] | None = None) -> str:
    """Drop the unused CasADi runtime parameters (iw, mem), keep w only where used, and remove
    the null-pointer tests on arguments and results (see the module docstring).

    ``gather = (i, slots)``: input i of ``f`` holds only the entries ``slots`` of the array the
    caller passes (a split kernel's piece reads a few values of the carry), so its k-th entry
    is printed as ``arg[i][slots[k]]``."""
    fname = f.name()
    if uses(item, "iw") or uses(item, "mem"):
        raise GenerationError(f"kernel {fname} needs CasADi's integer work or memory objects, "
                              "which synth's C backend does not provide")
    header, body = item.split("\n", 1)
    params = "const casadi_real** arg, casadi_real** res, casadi_real* w"
    m = KERNEL_DEF.match(header)
    if m is None:
        raise GenerationError(f"kernel {fname}: CasADi's function header is not in the expected form")
    name = m.group(1)
    lines = [f"static int {name}({params}) {{"]
    if not uses(item, "w"):
        lines.append("  (void)w;")
    if gather is None:
        body = ARG_TEST.sub(r"arg[\1][\2]", body)
    else:
        i, slots = gather
        # every mention of the gathered input must be a read that is re-indexed here
        if len(word(f"arg[{i}]").findall(body)) != 2 * sum(m.group(1) == str(i) for m in ARG_TEST.finditer(body)):
            raise GenerationError(f"kernel {fname}: CasADi reads input {i} in a form synth does not "
                                  "re-index; is the CasADi version supported?")
        body = ARG_TEST.sub(lambda m: f"arg[{m.group(1)}]"
                                      f"[{slots[int(m.group(2))] if m.group(1) == str(i) else m.group(2)}]", body)
    body = RES_TEST.sub(r"\2", body)
    if any(t.search(body) for t in NULL_TESTS):
        raise GenerationError(f"kernel {fname}: CasADi's null-pointer tests are not in the form synth "
                              "removes; is the CasADi version supported?")
    for i in range(f.n_in()):
        if f.nnz_in(i) == 0 and word(f"arg[{i}]").search(body):
            raise GenerationError(f"kernel {fname} reads its empty input {f.name_in(i)}, "
                                  "which the API passes as a null pointer")
    return "\n".join(lines) + "\n" + body


def top_level_items(source: str) -> list[str]:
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


def check_plain_c(text: str, prefix: str, external: tuple[str, ...] = ()) -> None:
    """The kernels may use <math.h> only, allocate nothing and keep no mutable state; the
    functions of ``external`` are the only ones with external linkage."""
    m = first_word(text, FORBIDDEN_WORDS, FORBIDDEN)
    if m:
        raise GenerationError(f"CasADi's kernel code uses '{m.group(1)}', which synth's C API forbids")
    if "#include" in text:
        raise GenerationError("CasADi's kernel code includes a header beyond <math.h>")
    for line in _lines_with(text, ("static", "int ")):      # the only lines the checks can refuse
        m = re.match(r"^int (\w+)\(", line)
        if m and m.group(1) not in external:
            raise GenerationError(f"CasADi's kernel code defines an unexpected external function {m.group(1)}")
        if line.startswith("static") and not (line.startswith("static const ")
                                              or line.startswith(f"static int {prefix}_k_")
                                              or line.startswith(f"static {prefix}_real {prefix}_casadi_")
                                              or line.startswith(f"static inline {prefix}_real {prefix}_casadi_")):
            raise GenerationError(f"CasADi's kernel code defines unexpected static state: {line.strip()}")
        if re.match(r"^\s+static\b", line):
            raise GenerationError("CasADi's kernel code keeps a static variable inside a function")


def _lines_with(text: str, needles: tuple[str, ...]) -> list[str]:
    """The lines of ``text`` that contain one of ``needles``, in order, each once (found with
    str.find: a fast scan, where splitting megabytes into lines and matching each is not)."""
    starts: set[int] = set()
    for needle in needles:
        i = text.find(needle)
        while i >= 0:
            start = text.rfind("\n", 0, i) + 1
            starts.add(start)
            end = text.find("\n", i)
            if end < 0:
                break
            i = text.find(needle, end)
    lines = []
    for start in sorted(starts):
        end = text.find("\n", start)
        lines.append(text[start:] if end < 0 else text[start:end])
    return lines
