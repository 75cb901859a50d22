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

A kernel of more than ``split_above`` operations (the high orders) is printed as a chain
of functions, one per backstepping step (:mod:`synth.backends.c.split`), and a static
function under the kernel's name that calls them in order, with the values one step
leaves to the next in the caller's work array ``w``. Its call interface is the same.
Given a ``unit_prefix`` (the agent's C prefix), the pieces go into extra translation units
of at most ``unit_ops`` operations each (:class:`PieceUnit`, ``<agent>_k<N>.c``) with
external names under that prefix: gcc's time and memory grow with the size of a
translation unit, so that n = 10 compiles file by file (and in parallel with ``make -j``)
instead of in one 2 GB, 80 s run (benchmarks/codegen.py).

This module edits CasADi's text, so it is fenced: the CasADi versions are pinned
(:data:`SUPPORTED_CASADI`, as in pyproject.toml), tests/test_kernels.py compares the raw
dump of a tiny Function with a golden file, and each assumption above is checked on every
print, raising :class:`~synth.errors.GenerationError` that says which one failed.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import casadi as ca

from synth.emit.backends.c.casadi_text import (
    AUX_DEF,
    KERNEL_DEF,
    TABLE_DEF,
    WRAPPER,
    check_dense,
    check_plain_c,
    check_runtime_item,
    nonfinite_constant,
    rewrite_kernel,
    runtime_names,
    signature,
    top_level_items,
    uses,
    word,
)
from synth.emit.backends.c.config import Precision
from synth.emit.backends.c.guards import guard_helper, guard_kernel
from synth.emit.backends.c.split import Piece, operations, split_function
from synth.errors import GenerationError
from synth.law.backstepping import CONTROL_OUTPUTS

# The CasADi releases whose CodeGenerator text this module is written against: [low, high).
# Keep in step with pyproject.toml; tests/test_kernels.py checks both.
SUPPORTED_CASADI = ((3, 8, 2), (3, 9, 0))
# Kernels above this many operations are split by step; below it one function is faster to
# call and cheap to compile (benchmarks/codegen.py: n = 6 has ~6.6k operations, 1.6 s).
SPLIT_ABOVE = 8000
# A step longer than this is cut again: gcc -O2 is superlinear in a function's length.
PIECE_OPS = 250
# Operations per extra translation unit of a split kernel's pieces: gcc's memory follows the
# size of the unit (n = 8, 60k operations in one file: 330 MiB), so a unit this size stays
# near 200 MiB and n = 10 (580k operations) becomes 15 units that make -j compiles in parallel.
UNIT_OPS = 40000

_CODEGEN_OPTIONS = {
    "with_header": False, "with_mem": False, "with_export": False, "main": False, "mex": False,
    "cpp": False, "verbose": False, "casadi_int": "int", "casadi_real": "casadi_real",
    "static_aux": True, "include_math": False, "indent": 2,
}
@dataclass(frozen=True)
class Kernel:
    """One printed CasADi Function: how the API layer calls it."""
    function: str           # CasADi name, e.g. control_k0
    c_name: str             # static C name, e.g. paper_k_control_k0
    n_in: int
    n_out: int
    sz_w: int               # real work entries the caller puts on its stack (0: pass a null pointer)
    signature: str          # the CasADi signature, for a comment
    n_ops: int = 0          # elementary operations (the comment above the kernel's C)
    pieces: int = 1         # C functions it is printed as (> 1: split by backstepping step)


@dataclass(frozen=True)
class PieceUnit:
    """An extra translation unit: pieces of split kernels, external functions under the agent's
    prefix, with the static helpers and tables they use."""
    index: int                      # file <unit_prefix>_k<index>.c
    source: str
    prototypes: tuple[str, ...]     # declarations of its functions (for the package header)
    n_ops: int


@dataclass(frozen=True)
class PrintedKernels:
    """The C text of all kernels (static functions) and their call data, by CasADi name."""
    source: str
    kernels: tuple[Kernel, ...]
    units: tuple[PieceUnit, ...] = ()

    def __getitem__(self, function: str) -> Kernel:
        for k in self.kernels:
            if k.function == function:
                return k
        raise KeyError(function)


# The print is one pass over CasADi's dump (dedupe, plan the splits, sort, assemble units) on shared tables.
# long: one pass over shared name tables; its checks live in casadi_text.py.
def print_kernels(functions: Iterable[ca.Function], prefix: str, prec: Precision,
                  owners: dict[str, str] | None = None, split_above: int | None = None,
                  piece_ops: int | None = None, unit_prefix: str | None = None,
                  unit_ops: int | None = None, funnel_bound: float = 1.0,
                  bound_operands: bool = False) -> PrintedKernels:
    """Print ``functions`` (deduplicated by name) as static C99 in ``prefix``'s namespace.

    ``owners`` names who uses each kernel (e.g. "agent 'agent1'") for error messages; kernels
    above ``split_above`` operations are printed as one function per backstepping step, steps
    longer than ``piece_ops`` in several (defaults: :data:`SPLIT_ABOVE`, :data:`PIECE_OPS`).
    With ``unit_prefix``, the pieces are external functions ``<unit_prefix>_k_<piece>`` in
    :attr:`PrintedKernels.units` of at most ``unit_ops`` operations (default :data:`UNIT_OPS`);
    without, they are static functions in :attr:`PrintedKernels.source`.
    """
    check_casadi_version()
    split_above = SPLIT_ABOVE if split_above is None else split_above
    piece_ops = PIECE_OPS if piece_ops is None else piece_ops
    unit_ops = UNIT_OPS if unit_ops is None else unit_ops
    unique: dict[str, ca.Function] = {}
    for f in functions:
        if f.name() in unique:
            if unique[f.name()] is not f and str(unique[f.name()]) != str(f):
                raise GenerationError(f"two different kernels are both named {f.name()!r}")
            continue
        unique[f.name()] = f
    owners = owners or {}
    # What CasADi prints: each kernel whole, or the pieces of a split one.
    plans: dict[str, tuple[Piece, ...]] = {}
    printed: dict[str, ca.Function] = {}
    parent: dict[str, str] = {}
    # Operations per printed function, counted once (each count is a CasADi call per instruction)
    n_ops: dict[str, int] = {}
    gather: dict[str, tuple[int, tuple[int, ...]]] = {}     # a piece's carry input: the slots it reads
    for f in unique.values():
        check_dense(f)
        # no more operations than instructions: a short kernel is not counted twice
        if f.n_instructions() > split_above:
            n_ops[f.name()] = operations(f)
        pieces = (split_function(f, _step_markers(f), piece_ops)
                  if n_ops.get(f.name(), 0) > split_above else ())
        if len(pieces) > 1:
            plans[f.name()] = pieces
            members = [pc.function for pc in pieces]
            for pc in pieces:
                n_ops[pc.function.name()] = pc.n_ops
                gather[pc.function.name()] = (f.n_in(), pc.reads)
        else:
            members = [f]
        for g in members:
            if g.name() in printed or (g is not f and g.name() in unique):
                raise GenerationError(f"two different kernels are both named {g.name()!r}")
            printed[g.name()] = g
            parent[g.name()] = f.name()
    cgname = f"{prefix}_kernels"
    cg = ca.CodeGenerator(cgname, dict(_CODEGEN_OPTIONS))
    for g in printed.values():
        cg.add(g)
    dump = cg.dump()
    # Memory that follows the output: each copy of the text (n = 10: about 30 MB) is freed once
    # the next is made: the generator, the dump, and each raw item once it is rewritten.
    del cg
    wrapper_of = {m.group(2): m.group(1) for m in WRAPPER.finditer(dump)}
    items = top_level_items(dump)
    del dump
    items.reverse()                             # popped in CasADi's order
    runtime = runtime_names(cgname, printed)

    kept: list[str] = []
    pieces_text: dict[str, str] = {}            # printed name of a piece -> its C (to a unit)
    found: dict[str, tuple[str, int]] = {}      # printed name -> (C name, sz_w it uses)
    rename: dict[str, str] = {"casadi_real": f"{prefix}_real", "casadi_int": "int"}
    tables: dict[str, str] = {}
    aux: dict[str, str] = {}                    # CasADi's static helpers, kept where used
    while items:
        item = items.pop()
        first = item.lstrip().split("\n", 1)[0]
        m = KERNEL_DEF.match(first)
        if m:
            fname = wrapper_of.get(m.group(1))
            if fname not in printed or fname in found:
                raise GenerationError(f"cannot map CasADi's {m.group(1)} to a kernel")
            g = printed[fname]
            external = unit_prefix is not None and parent[fname] in plans
            c_name = f"{unit_prefix}_k_{fname}" if external else f"{prefix}_k_{fname}"
            rename[m.group(1)] = c_name
            m2 = nonfinite_constant(item)
            if m2:
                who = owners.get(parent[fname])
                raise GenerationError(
                    f"kernel {parent[fname]}{f' of {who}' if who else ''}: an expression of the law "
                    f"folds to a constant infinity or NaN (CasADi prints {m2.group(1)}), e.g. "
                    "1/(x2-x2) or log(x1-x1); change that phi or nussbaum expression in the spec")
            if fname not in n_ops:
                n_ops[fname] = operations(g)
            text = rewrite_kernel(item, g, gather.get(fname))
            if parent[fname] == fname:          # a whole kernel: guarded (a split one's pieces are not)
                text = guard_kernel(text, g, prec, funnel_bound, bound_operands)
            text = f"/* {fname}: {n_ops[fname]} operations */\n" + text
            if external:
                pieces_text[fname] = text
            else:
                kept.append(text)
            found[fname] = (c_name, int(g.sz_w()) if uses(item, "w") else 0)
            continue
        m = AUX_DEF.match(first)
        if m:
            rename[m.group(1)] = f"{prefix}_{m.group(1)}"
            aux[m.group(1)] = guard_helper(m.group(1), item)
            continue
        m = TABLE_DEF.match(first)
        if m:
            tables[m.group(1)] = item
            continue
        check_runtime_item(first, runtime)
    missing = [name for name in printed if name not in found]
    if missing:
        raise GenerationError(f"CasADi's generated code has no kernel body for {', '.join(missing)}")
    kernels: list[Kernel] = []
    glue: list[str] = []
    for fname, f in unique.items():
        c_name = f"{prefix}_k_{fname}"
        if fname in plans:
            text, sz_w = _chain(f, plans[fname], prefix, found, n_ops[fname])
            glue.append(text)
        else:
            sz_w = found[fname][1]
        kernels.append(Kernel(function=fname, c_name=c_name, n_in=f.n_in(), n_out=f.n_out(), sz_w=sz_w,
                              signature=signature(f), n_ops=n_ops[fname],
                              pieces=len(plans.get(fname, ())) or 1))
    # The pieces' CasADi Functions are printed: only their text is needed from here on.
    plans.clear()
    printed.clear()
    pieces, members = (), []                    # the loop's last split kernel
    for name in tables:
        rename[name] = f"{prefix}_{name}"
    # every name to rename is CasADi's (casadi_..., by KERNEL_DEF, AUX_DEF, TABLE_DEF): one
    # literal-first pattern finds them all
    pattern = re.compile(r"casadi_(?<!\wcasadi_)\w+")

    def assemble(items: list[str]) -> str:
        """``items`` with the helpers and tables they read first, renamed and converted."""
        # Only what the items mention (helpers may call helpers): an unused static helper
        # fails -Werror=unused-function, and each translation unit has its own copies.
        helpers: list[str] = []
        body = "\n".join(items)
        while True:
            more = [name for name, item in aux.items() if item not in helpers and word(name).search(body)]
            if not more:
                break
            helpers += [aux[name] for name in more]
            body = "\n".join(helpers + items)
        helpers = [item for item in aux.values() if item in helpers]        # CasADi's order
        used_tables = [tables[name] for name in sorted(tables) if word(name).search(body)]
        text = pattern.sub(lambda mm: rename.get(mm.group(0), mm.group(0)), "\n\n".join(used_tables + helpers + items))
        return prec.convert(text)

    text = "\n\n".join([assemble(kept)] + [prec.convert(g) for g in glue])
    check_plain_c(text, prefix)
    units = _units(pieces_text, n_ops, found, assemble, prefix, unit_ops)
    return PrintedKernels(source=text.strip() + "\n", kernels=tuple(kernels), units=units)


def _units(pieces_text: dict[str, str], n_ops: dict[str, int], found: dict[str, tuple[str, int]],
           assemble: Callable[[list[str]], str], prefix: str, unit_ops: int) -> tuple[PieceUnit, ...]:
    """The pieces in order, cut into translation units of at most ``unit_ops`` operations."""
    groups: list[list[str]] = []
    size = 0
    for name in pieces_text:
        ops = n_ops[name]
        if not groups or (size + ops > unit_ops and groups[-1]):
            groups.append([])
            size = 0
        groups[-1].append(name)
        size += ops
    real = f"{prefix}_real"
    units = []
    for i, names in enumerate(groups):
        text = assemble([pieces_text[name] for name in names])
        # the definitions are the only non-static functions of the unit
        text = re.sub(rf"^static int ({'|'.join(re.escape(found[n][0]) for n in names)})\(",
                      r"int \1(", text, flags=re.M)
        check_plain_c(text, prefix, external=tuple(found[n][0] for n in names))
        protos = tuple(f"int {found[n][0]}(const {real}** arg, {real}** res, {real}* w);" for n in names)
        units.append(PieceUnit(index=i, source=text.strip() + "\n", prototypes=protos,
                               n_ops=sum(n_ops[n] for n in names)))
    return tuple(units)


def check_casadi_version(version: str | None = None) -> None:
    """Refuse a CasADi outside :data:`SUPPORTED_CASADI`: its printed text may differ."""
    version = version or ca.__version__
    parts = tuple(int(p) for p in re.findall(r"\d+", version)[:3])
    low, high = SUPPORTED_CASADI
    if not low <= parts < high:
        span = f"casadi>={'.'.join(map(str, low))},<{'.'.join(map(str, high[:2]))}"
        raise GenerationError(f"CasADi {version} is not supported by synth's C backend, which edits "
                              f"CasADi's printed C; install {span}")


def _step_markers(f: ca.Function) -> list[tuple[int, int]]:
    """The output entries that end each backstepping step: alpha_1 .. alpha_{n-1} of a control
    kernel (synth.derive.CONTROL_OUTPUTS); none for other kernels (cut by length only)."""
    alpha = CONTROL_OUTPUTS[5]
    if alpha not in f.name_out():
        return []
    i = f.index_out(alpha)
    return [(i, k) for k in range(f.nnz_out(i))]


def _chain(f: ca.Function, pieces: tuple[Piece, ...], prefix: str,
           found: dict[str, tuple[str, int]], n_ops: int) -> tuple[str, int]:
    """The static function that runs a split kernel's pieces in order, and the work it needs.

    w[0 : n_carry] holds the values a piece leaves to later ones; the pieces' own work follows.
    """
    real = f"{prefix}_real"
    n_carry = pieces[-1].offset
    steps = pieces[-1].step
    lines = [f"/* {f.name()}: {n_ops} operations in {len(pieces)} functions: one per "
             f"backstepping step (n = {steps}), a long step in parts */",
             f"static int {prefix}_k_{f.name()}(const {real}** arg, {real}** res, {real}* w) {{",
             f"  const {real}* a[{f.n_in() + 1}];",
             f"  {real}* r[1];"]
    lines += [f"  a[{i}] = arg[{i}];" for i in range(f.n_in())]
    lines.append(f"  a[{f.n_in()}] = w;")
    # &w[k], not w + k: no pointer arithmetic (MISRA 18.4) and no "+ 0" (2.2, dead code)
    for pc in pieces:
        c_name, _ = found[pc.function.name()]
        if pc.n_carry:
            lines.append(f"  r[0] = &w[{pc.offset}];")
            lines.append(f"  (void){c_name}(a, r, &w[{n_carry}]);")
        else:
            lines.append(f"  (void){c_name}(a, res, &w[{n_carry}]);")
    lines += ["  return 0;", "}"]
    return "\n".join(lines), n_carry + max(found[pc.function.name()][1] for pc in pieces)
