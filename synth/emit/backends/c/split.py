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

Each piece is a CasADi SX Function ``(the inputs of f..., carry[offset]) -> carry_out`` that
reads the values earlier pieces left in one carry array and writes its own, contiguous
slots ``carry[offset : offset + n_carry]``; the last piece writes f's outputs instead.
Inputs and constants are not carried: each piece reads them itself.

The pieces are rebuilt from f's instruction list (CasADi's public ``instruction_*`` API), so
the derivation is not repeated and the arithmetic is the law's, operation for operation.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from synth.errors import GenerationError

_FREE = (ca.OP_INPUT, ca.OP_CONST)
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
    count = f.n_instructions()
    ops, ins, deps, output_of = _dependencies(f)
    step, last_step = _steps(f, markers, deps, output_of)
    piece, piece_steps = _assign_pieces(ops, step, last_step, max_ops)
    final = len(piece_steps) - 1
    for k in range(count):
        if ops[k] == ca.OP_OUTPUT:
            piece[k] = final
    carried, members_of, slot, offsets = _carry_slots(deps, piece, piece_steps)
    # f's input symbols, shared by every piece (a leaf is the same in any Function), and their
    # nonzeros, split once: CasADi calls per read were a quarter of the split's time at n = 8
    args = [ca.SX.sym(f.name_in(i), f.sparsity_in(i)) for i in range(f.n_in())]
    arg_nz = [ca.vertsplit(ca.vec(a), 1) if f.nnz_in(i) else [] for i, a in enumerate(args)]
    pieces = []
    for p, s in enumerate(piece_steps):
        pieces.append(_build_piece(f, p, s, final, ops, ins, deps, output_of, piece, carried, members_of,
                                   slot, offsets[p], args, arg_nz))
    _check_same(f, tuple(pieces))
    return tuple(pieces)


def _dependencies(f: ca.Function):
    """Per instruction: its opcode, its work inputs and (deps) the instructions whose results it
    reads; and the instruction writing each output entry."""
    count = f.n_instructions()
    ops = [f.instruction_id(k) for k in range(count)]
    ins = [list(f.instruction_input(k)) for k in range(count)]
    outs = [list(f.instruction_output(k)) for k in range(count)]
    # deps[k]: the instructions whose results instruction k reads (work entries are reused).
    current: dict[int, int] = {}
    deps: list[list[int]] = []
    output_of: dict[tuple[int, int], int] = {}
    for k in range(count):
        if ops[k] in _FREE:
            deps.append([])
        else:
            deps.append([current[w] for w in ins[k]])
        if ops[k] == ca.OP_OUTPUT:
            output_of[(outs[k][0], outs[k][1])] = k
        else:
            current[outs[k][0]] = k
    return ops, ins, deps, output_of


def _steps(f: ca.Function, markers: list[tuple[int, int]], deps: list[list[int]],
           output_of: dict[tuple[int, int], int]) -> tuple[list[int], int]:
    """The step of every instruction: the first marker whose cone holds it."""
    count = f.n_instructions()
    last_step = len(markers) + 1
    step = [last_step] * count
    for s, marker in enumerate(markers, start=1):
        if marker not in output_of:
            raise GenerationError(f"kernel {f.name()}: step marker {marker} is not an output entry")
        stack = [output_of[marker]]
        while stack:
            k = stack.pop()
            if step[k] <= s:
                continue
            step[k] = s
            stack.extend(d for d in deps[k] if step[d] > s)
    return step, last_step


def _assign_pieces(ops: list[int], step: list[int], last_step: int, max_ops: int) -> tuple[list[int], list[int]]:
    """Pieces: each step's operations in instruction order, cut every max_ops."""
    count = len(ops)
    piece = [-1] * count
    piece_steps: list[int] = []
    by_step: list[list[int]] = [[] for _ in range(last_step + 1)]
    for k in range(count):
        if ops[k] not in _FREE and ops[k] != ca.OP_OUTPUT:
            by_step[step[k]].append(k)
    for s in range(1, last_step + 1):
        members = by_step[s]
        for start in range(0, len(members), max_ops):
            for k in members[start:start + max_ops]:
                piece[k] = len(piece_steps)
            piece_steps.append(s)
    if not piece_steps:
        piece_steps.append(last_step)
    return piece, piece_steps


def _carry_slots(deps: list[list[int]], piece: list[int], piece_steps: list[int]):
    """Carry slots: every operation read by a later piece, laid out piece by piece."""
    count = len(deps)
    carried = [False] * count
    for k in range(count):
        for d in deps[k]:
            if piece[d] >= 0 and piece[d] < piece[k]:
                carried[d] = True
    members_of: list[list[int]] = [[] for _ in piece_steps]     # in instruction order
    for k in range(count):
        if piece[k] >= 0:
            members_of[piece[k]].append(k)
    slot: dict[int, int] = {}
    offsets: list[int] = []
    for p in range(len(piece_steps)):
        offsets.append(len(slot))
        for k in members_of[p]:
            if carried[k]:
                slot[k] = len(slot)
    return carried, members_of, slot, offsets


def _build_piece(f: ca.Function, p: int, s: int, final: int, ops, ins, deps, output_of, piece, carried,
                 members_of, slot, offset: int, args: list[ca.SX], arg_nz: list[list[ca.SX]]) -> Piece:
    """Piece p as a CasADi Function of f's inputs (the symbols ``args``, shared by all pieces;
    ``arg_nz`` their nonzeros) and of the carry slots it reads."""
    members = members_of[p]
    reads = sorted({slot[d] for k in members for d in deps[k] if piece[d] >= 0 and piece[d] != p})
    carry = ca.SX.sym("carry", len(reads))
    carry_nz = ca.vertsplit(carry, 1) if reads else []
    at = {r: j for j, r in enumerate(reads)}
    value: dict[int, ca.SX] = {}

    def read(d: int) -> ca.SX:
        if ops[d] == ca.OP_INPUT:
            return arg_nz[ins[d][0]][ins[d][1]]
        if ops[d] == ca.OP_CONST:
            # a new constant node per use, as the pieces have always been built: one node read
            # twice would change CasADi's instruction order and so the printed C
            return ca.SX(f.instruction_constant(d))
        if piece[d] == p:
            return value[d]
        return carry_nz[at[slot[d]]]

    for k in members:
        if ops[k] == ca.OP_OUTPUT:
            continue
        a = [read(d) for d in deps[k]]
        if len(a) == 1:
            value[k] = ca.SX.unary(ops[k], a[0])
        elif len(a) == 2:
            value[k] = ca.SX.binary(ops[k], a[0], a[1])
        else:
            raise GenerationError(f"kernel {f.name()}: cannot split CasADi operation {ops[k]} "
                                  f"with {len(a)} operands")
    n_ops = len(value)
    name = f"{f.name()}_s{p}"
    if p < final:
        written = [k for k in members if carried[k]]
        g = ca.Function(name, [*args, carry], [ca.vertcat(*[value[k] for k in written])],
                        [*f.name_in(), "carry"], ["carry_out"])
        return Piece(g, s, offset, len(written), n_ops, tuple(reads))
    results = []
    for o in range(f.n_out()):
        nz = [read(deps[output_of[(o, j)]][0]) if (o, j) in output_of else ca.SX(0)
              for j in range(f.nnz_out(o))]
        results.append(ca.reshape(ca.vertcat(*nz), f.size_out(o)) if nz
                       else ca.SX(f.size_out(o)))
    g = ca.Function(name, [*args, carry], results, [*f.name_in(), "carry"], f.name_out())
    return Piece(g, s, offset, 0, n_ops, tuple(reads))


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
