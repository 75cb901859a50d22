"""Split one large SX Function into a chain of pieces, one per backstepping step.

gcc's optimiser is superlinear in the length of a straight-line function: the n = 8 law as
one C function took 87 s and 2.4 GB at -O2 (benchmarks/codegen.py). The pieces compute the
same instruction sequence, cut where the law's steps end, so that each C function stays
small.

A step is given by marker outputs (for the control law: alpha_1 .. alpha_{n-1}, in order).
Instruction i belongs to step s, the first marker whose cone contains i; what no marker
needs (ubar, u, the adaptation) is the last step. A step longer than ``max_ops`` operations
is cut again, in instruction order. Because every dependency of a marker lies in its cone,
values only flow forward: from earlier pieces to later ones.

Each piece is a CasADi SX Function ``(the inputs of f..., carry[reads]) -> carry_out`` that
reads the values earlier pieces left in one carry array and writes its own, contiguous
slots ``carry[offset : offset + n_carry]``; the last piece writes f's outputs instead.
Its carry input holds only the slots it reads (``Piece.reads``), and its printed C reads
them from the caller's whole array (:func:`~synth.emit.backends.c.casadi_text.rewrite_kernel`),
so that the pieces together are as large as the law, not quadratic in it (a carry input
of every earlier slot took 4.9 GB at n = 10). Inputs and constants are not carried: each
piece reads them itself.

The pieces are rebuilt from f's instruction list (CasADi's public ``instruction_*`` API), so
the derivation is not repeated and the arithmetic is the law's, operation for operation.
"""

from __future__ import annotations

from array import array
from dataclasses import dataclass

import casadi as ca
import numpy as np

from synth.errors import GenerationError

_NOT_OPERATIONS = frozenset((ca.OP_INPUT, ca.OP_OUTPUT, ca.OP_CONST))


@dataclass(frozen=True)
class Piece:
    """One C function of a split kernel."""
    function: ca.Function
    step: int               # 1-based backstepping step (the last step folds into ubar)
    offset: int             # first carry slot written (the slots below are earlier pieces')
    n_carry: int            # carry slots written (0 for the last piece, which writes f's outputs)
    n_ops: int              # operations in this piece
    # The carry slots it reads, ascending: its last input holds carry[reads[k]] at k, so that a
    # piece's size follows what it reads, not how much was carried before it (printed C reads
    # carry[reads[k]] itself: see casadi_text.rewrite_kernel's ``gather``).
    reads: tuple[int, ...] = ()


def operations(f: ca.Function) -> int:
    """Elementary operations of ``f``: its instructions other than input, output and constant."""
    return _count_operations([f.instruction_id(k) for k in range(f.n_instructions())])


def _count_operations(ops: list[int]) -> int:
    return sum(1 for op in ops if op not in _NOT_OPERATIONS)


def split_function(f: ca.Function, markers: list[tuple[int, int]], max_ops: int) -> tuple[Piece, ...]:
    """Cut ``f`` into pieces at the cones of ``markers`` ((output index, nonzero) per step)."""
    g = _dependencies(f)
    step, last_step = _steps(f, markers, g)
    piece, piece_steps = _assign_pieces(g.ops, step, last_step, max_ops)
    final = len(piece_steps) - 1
    for k in g.output_of.values():
        piece[k] = final
    carried, members_of, slot, offsets = _carry_slots(g, piece, len(piece_steps))
    # f's input symbols, shared by every piece (a leaf is the same in any Function), and their
    # nonzeros, split once: CasADi calls per read were a quarter of the split's time at n = 8
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    arg_nz = [ca.vertsplit(ca.vec(a), 1) if f.nnz_in(i) else [] for i, a in enumerate(args)]
    pieces = []
    for p, s in enumerate(piece_steps):
        pieces.append(_build_piece(f, p, s, final, g, piece, carried, members_of[p], slot, offsets[p],
                                   args, arg_nz))
    _check_same(f, tuple(pieces))
    return tuple(pieces)


@dataclass(frozen=True)
class _Graph:
    """f's instructions as flat arrays (n = 10: 650k instructions; lists of lists of Python ints
    took about 200 MB, these about 10 MB)."""
    ops: list[int]                          # opcode per instruction (small ints, shared)
    dep0: array                             # the instruction whose result is the first operand, -1: none
    dep1: array                             # the same for the second operand
    inputs: dict[int, tuple[int, int]]      # an input instruction -> (input index, nonzero)
    output_of: dict[tuple[int, int], int]   # (output index, nonzero) -> the output instruction

    def deps(self, k: int) -> tuple[int, ...]:
        """The instructions whose results instruction k reads."""
        a, b = self.dep0[k], self.dep1[k]
        return () if a < 0 else (a,) if b < 0 else (a, b)


def _dependencies(f: ca.Function) -> _Graph:
    """Per instruction: its opcode and the instructions whose results it reads (work entries are
    reused, so each read is resolved to the instruction that last wrote the entry)."""
    count = f.n_instructions()
    op_of, input_of, output_at = f.instruction_id, f.instruction_input, f.instruction_output
    ops = [op_of(k) for k in range(count)]
    dep0 = array("i", [-1]) * count
    dep1 = array("i", [-1]) * count
    current: dict[int, int] = {}
    inputs: dict[int, tuple[int, int]] = {}
    output_of: dict[tuple[int, int], int] = {}
    for k, op in enumerate(ops):
        if op == ca.OP_CONST:               # its value is asked for when a piece reads it
            current[output_at(k)[0]] = k
            continue
        w = input_of(k)
        if op == ca.OP_INPUT:
            inputs[k] = (w[0], w[1])
            current[output_at(k)[0]] = k
            continue
        if not 1 <= len(w) <= 2:
            raise GenerationError(f"kernel {f.name()}: cannot split CasADi operation {op} "
                                  f"with {len(w)} operands")
        dep0[k] = current[w[0]]
        if len(w) == 2:
            dep1[k] = current[w[1]]
        if op == ca.OP_OUTPUT:
            o = output_at(k)
            output_of[(o[0], o[1])] = k
        else:
            current[output_at(k)[0]] = k
    return _Graph(ops, dep0, dep1, inputs, output_of)


def _steps(f: ca.Function, markers: list[tuple[int, int]], g: _Graph) -> tuple[list[int], int]:
    """The step of every instruction: the first marker whose cone holds it."""
    last_step = len(markers) + 1
    step = [last_step] * len(g.ops)
    dep0, dep1 = g.dep0, g.dep1
    for s, marker in enumerate(markers, start=1):
        if marker not in g.output_of:
            raise GenerationError(f"kernel {f.name()}: step marker {marker} is not an output entry")
        stack = [g.output_of[marker]]
        while stack:
            k = stack.pop()
            if step[k] <= s:
                continue
            step[k] = s
            for d in (dep0[k], dep1[k]):
                if d >= 0 and step[d] > s:
                    stack.append(d)
    return step, last_step


def _assign_pieces(ops: list[int], step: list[int], last_step: int, max_ops: int) -> tuple[array, list[int]]:
    """Pieces: each step's operations in instruction order, cut every max_ops."""
    piece = array("i", [-1]) * len(ops)
    piece_steps: list[int] = []
    by_step = [array("i") for _ in range(last_step + 1)]
    for k, op in enumerate(ops):
        if op not in _NOT_OPERATIONS:
            by_step[step[k]].append(k)
    for s in range(1, last_step + 1):
        members = by_step[s]
        for start in range(0, len(members), max_ops):
            p = len(piece_steps)
            for k in members[start:start + max_ops]:
                piece[k] = p
            piece_steps.append(s)
    if not piece_steps:
        piece_steps.append(last_step)
    return piece, piece_steps


def _carry_slots(g: _Graph, piece: array, n_pieces: int):
    """Carry slots: every operation read by a later piece, laid out piece by piece."""
    count = len(g.ops)
    carried = bytearray(count)
    dep0, dep1 = g.dep0, g.dep1
    for k in range(count):
        pk = piece[k]
        for d in (dep0[k], dep1[k]):
            if d >= 0 and 0 <= piece[d] < pk:
                carried[d] = 1
    members_of = [array("i") for _ in range(n_pieces)]     # in instruction order
    for k in range(count):
        if piece[k] >= 0:
            members_of[piece[k]].append(k)
    slot = array("i", [-1]) * count
    offsets: list[int] = []
    n = 0
    for p in range(n_pieces):
        offsets.append(n)
        for k in members_of[p]:
            if carried[k]:
                slot[k] = n
                n += 1
    return carried, members_of, slot, offsets


def _build_piece(f: ca.Function, p: int, s: int, final: int, g: _Graph, piece: array, carried: bytearray,
                 members: array, slot: array, offset: int, args: list[ca.SX], arg_nz: list[list[ca.SX]]) -> Piece:
    """Piece p (its instructions ``members``) as a CasADi Function of f's inputs (the symbols
    ``args``, shared by all pieces; ``arg_nz`` their nonzeros) and of the carry slots it reads."""
    ops, deps, inputs = g.ops, g.deps, g.inputs
    reads = sorted({slot[d] for k in members for d in deps(k) if piece[d] >= 0 and piece[d] != p})
    carry = ca.SX.sym("carry", len(reads))
    carry_nz = ca.vertsplit(carry, 1) if reads else []
    at = {r: j for j, r in enumerate(reads)}
    value: dict[int, ca.SX] = {}
    unary, binary = ca.SX.unary, ca.SX.binary

    def read(d: int) -> ca.SX:
        op = ops[d]
        if op == ca.OP_INPUT:
            i, nz = inputs[d]
            return arg_nz[i][nz]
        if op == ca.OP_CONST:
            # a new constant node per use, as the pieces have always been built: one node read
            # twice would change CasADi's instruction order and so the printed C
            return ca.SX(f.instruction_constant(d))
        if piece[d] == p:
            return value[d]
        return carry_nz[at[slot[d]]]

    for k in members:
        op = ops[k]
        if op == ca.OP_OUTPUT:
            continue
        a = [read(d) for d in deps(k)]
        value[k] = unary(op, a[0]) if len(a) == 1 else binary(op, a[0], a[1])
    n_ops = len(value)
    name = f"{f.name()}_s{p}"
    if p < final:
        written = [k for k in members if carried[k]]
        fn = ca.Function(name, [*args, carry], [ca.vertcat(*[value[k] for k in written])],
                         [*f.name_in(), "carry"], ["carry_out"])
        return Piece(fn, s, offset, len(written), n_ops, tuple(reads))
    results = []
    for o in range(f.n_out()):
        nz = [read(g.dep0[g.output_of[(o, j)]]) if (o, j) in g.output_of else ca.SX(0)
              for j in range(f.nnz_out(o))]
        results.append(ca.reshape(ca.vertcat(*nz), f.size_out(o)) if nz
                       else ca.SX(f.size_out(o)))
    fn = ca.Function(name, [*args, carry], results, [*f.name_in(), "carry"], f.name_out())
    return Piece(fn, s, offset, 0, n_ops, tuple(reads))


def _gather(carry, reads: tuple[int, ...]):
    """``carry[reads]`` (SX or numpy), or an empty column when nothing is read."""
    if not reads:
        return ca.SX(0, 1) if isinstance(carry, ca.SX) else np.zeros(0)
    return carry[list(reads)]


def compose(f: ca.Function, pieces: tuple[Piece, ...]) -> ca.Function:
    """The pieces called in sequence, as one CasADi Function with f's signature (for checks)."""
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    carry = ca.SX(0, 1)
    results: list = []
    for pc in pieces:
        r = pc.function(*args, _gather(carry, pc.reads))
        r = r if isinstance(r, (list, tuple)) else [r]
        if pc.n_carry:
            carry = ca.vertcat(carry, r[0])
        elif pc is pieces[-1]:
            results = list(r)
    return ca.Function(f.name(), args, results, f.name_in(), f.name_out())


def run_chain(pieces: tuple[Piece, ...], point: list[np.ndarray]) -> list[np.ndarray]:
    """The pieces evaluated in sequence at ``point`` (f's inputs), as the C chain calls them:
    each reads its slots of one carry array and writes its own."""
    carry = np.zeros(pieces[-1].offset)
    for pc in pieces[:-1]:
        out = pc.function.call([*point, _gather(carry, pc.reads)])
        carry[pc.offset:pc.offset + pc.n_carry] = np.asarray(out[0], dtype=float).ravel()
    last = pieces[-1]
    return [np.asarray(v, dtype=float) for v in last.function.call([*point, _gather(carry, last.reads)])]


def _check_same(f: ca.Function, pieces: tuple[Piece, ...]) -> None:
    """The chain must compute f: compare both on fixed pseudo-random points (NaN equal to NaN)."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        point = [rng.uniform(-0.4, 0.4, f.nnz_in(i)) for i in range(f.n_in())]
        for i, (a, b) in enumerate(zip(f.call(point), run_chain(pieces, point))):
            a = np.asarray(a, dtype=float)
            if not np.allclose(a, b, rtol=1e-12, atol=1e-12, equal_nan=True):
                raise GenerationError(f"kernel {f.name()}: the split pieces differ from the law "
                                      f"in output {f.name_out(i)}")
