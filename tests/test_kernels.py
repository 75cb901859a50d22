"""The fence around synth.emit.backends.c.kernels (issue 8, sections 5 and 6) and the step split.

* The raw CodeGenerator.dump() of a tiny Function is golden (tests/casadi_dump/tiny.c): a
  CasADi upgrade that changes the text synth edits fails here with a readable diff.
  Regenerate after checking the new text: ``python tests/test_kernels.py``.
* The pinned CasADi range is the same in pyproject.toml and kernels.SUPPORTED_CASADI.
* Each assumption of the module docstring is checked and fails with a clear GenerationError.
* A kernel above kernels.SPLIT_ABOVE operations is printed one function per backstepping
  step; the split C computes the law (compiled at n = 3 with a forced split, to stay fast).
"""

from __future__ import annotations

import difflib
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import synth
from synth import emit
from synth.emit.backends.c import kernels as K
from synth.emit.backends.c.config import precision
from synth.emit.backends.c.split import compose, operations, split_function
from synth.emit.backends.python.loader import load_wrapper
from synth.errors import GenerationError

sys.path.insert(0, str(Path(__file__).parent))
from codegen_points import random_points  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = Path(__file__).parent / "casadi_dump" / "tiny.c"
CHAIN = ROOT / "specs" / "bench_chain.yaml"
DOUBLE = precision("double")


def tiny() -> ca.Function:
    """Every shape of text kernels.py edits: argument and result null tests, helpers
    (casadi_sq, casadi_sign), a constant, two outputs and an empty input."""
    x = ca.SX.sym("x", 2)
    y = ca.SX.sym("y")
    z = ca.SX.sym("z", 0)
    return ca.Function("tiny", [x, y, z], [ca.sin(x[0]) * y + 3, ca.vertcat(x[1] ** 2, ca.sign(y))],
                       ["x", "y", "z"], ["a", "b"])


def tiny_dump() -> str:
    cg = ca.CodeGenerator("tiny_kernels", dict(K._CODEGEN_OPTIONS))
    cg.add(tiny())
    return cg.dump()


def test_raw_casadi_dump_is_golden():
    want = GOLDEN.read_text()
    got = tiny_dump()
    diff = "".join(difflib.unified_diff(want.splitlines(True), got.splitlines(True),
                                        "tests/casadi_dump/tiny.c", f"casadi {ca.__version__}"))
    assert got == want, ("CasADi's printed C changed; check synth/backends/c/kernels.py against it, "
                         "then run `python tests/test_kernels.py` to accept:\n" + diff)


def test_tiny_kernel_prints_clean():
    printed = K.print_kernels([tiny()], "p", DOUBLE)
    body = printed.source[printed.source.index("static int p_k_tiny("):]
    assert "?" not in body and "!=0" not in body and "arg[0][1]" in body and "res[1][1]=" in body
    assert "/* tiny: 5 operations */" in printed.source and printed["tiny"].n_ops == 5


def test_pinned_casadi_range_matches_pyproject():
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (spec,) = [d for d in deps if d.startswith("casadi")]
    low, high = K.SUPPORTED_CASADI
    assert spec == f"casadi>={'.'.join(map(str, low))},<{'.'.join(map(str, high[:2]))}"
    K.check_casadi_version()                    # the installed one is inside


@pytest.mark.parametrize("version", ["3.6.7", "3.8.1", "3.9.0", "4.0.0"])
def test_unsupported_casadi_is_refused(version):
    with pytest.raises(GenerationError, match=rf"CasADi {re.escape(version)} is not supported.*install casadi>="):
        K.check_casadi_version(version)


class _Edited(ca.CodeGenerator):
    """A CodeGenerator whose text is edited, as a future CasADi might print it."""
    edit = staticmethod(lambda text: text)

    def dump(self):
        return self.edit(super().dump())


@pytest.mark.parametrize("edit, message", [
    (lambda t: t + "\nint tiny_new_api(void) {\n  return 0;\n}\n", "does not recognise.*tiny_new_api"),
    (lambda t: t.replace("arg[0]? arg[0][0] : 0", "arg[0] ? arg[0][0] : 0"), "null-pointer tests"),
    (lambda t: t.replace("if (res[1]!=0) res[1][0]", "if (res[1] != 0) res[1][0]"), "null-pointer tests"),
    (lambda t: t.replace("static int casadi_f0(", "static inline int casadi_f0("),
     "does not recognise.*casadi_f0"),
])
def test_changed_casadi_text_is_refused(monkeypatch, edit, message):
    monkeypatch.setattr(_Edited, "edit", staticmethod(edit))
    monkeypatch.setattr(K.ca, "CodeGenerator", _Edited)
    with pytest.raises(GenerationError, match=message):
        K.print_kernels([tiny()], "p", DOUBLE)


@settings(max_examples=200, deadline=None)
@given(parts=st.lists(st.sampled_from(["w", "iw", "w2", "_w", "casadi_sq", "xcasadi_sq", "casadi_sq2", " ", "[",
                                       "]", "(", "*", "\n", "0", "arg[1]", "arg[12]", "warg[1]"]), max_size=12))
def test_literal_first_word_matches_like_word_boundaries(parts):
    """casadi_text.word(name) finds ``name`` as a whole token exactly where \\b...\\b does."""
    from synth.emit.backends.c.casadi_text import word
    text = "".join(parts)
    for name in ("w", "iw", "casadi_sq", "arg[1]"):
        want = [m.start() for m in re.finditer(rf"\b{re.escape(name)}" + (r"\b" if name[-1].isalnum() else ""), text)]
        assert [m.start() for m in word(name).finditer(text)] == want


@pytest.mark.parametrize("text, message", [
    ("static int p_k_f(void) { return 0; }\nint p_leak(void) { return 1; }", "unexpected external function p_leak"),
    ("static int p_k_f(void) { return 0; }\nstatic double counter;\n", "unexpected static state: static double"),
    ("static int p_k_f(void) {\n  static int calls = 0;\n  return calls;\n}\n", "static variable inside a function"),
    ("static int p_k_f(void) { return (int)time(0); }\n", "uses 'time'"),
    ("#include <stdio.h>\nstatic int p_k_f(void) { return 0; }\n", "includes a header"),
])
def test_plain_c_check_refuses_each_unsafe_form(text, message):
    """check_plain_c finds the lines it refuses by searching, not by reading every line: each
    form is still refused, on the last line without a newline too."""
    from synth.emit.backends.c.casadi_text import check_plain_c
    with pytest.raises(GenerationError, match=message):
        check_plain_c(text, "p")
    # what the kernels are made of passes, as do the unit's own external functions
    check_plain_c("static const int casadi_s0[3] = {1, 1, 1};\nstatic int p_k_f(void) { return 0; }\n"
                  "static p_real p_casadi_sq(p_real x) { return x*x; }\nint p_a_k_g(void) { return 0; }",
                  "p", external=("p_a_k_g",))


@pytest.mark.parametrize("expr", [lambda x: 1 / (x[1] - x[1]), lambda x: ca.log(x[0] - x[0]),
                                  lambda x: x[0] * (ca.inf - ca.inf)])
def test_constant_inf_or_nan_names_the_kernel_and_agent(expr):
    """Issue 7 item 2: CasADi folds these to casadi_inf / casadi_nan, which do not compile."""
    x = ca.SX.sym("x", 2)
    f = ca.Function("control_k3", [x], [x[0] + expr(x)])
    with pytest.raises(GenerationError, match=r"kernel control_k3 of agent 'a7': .*constant infinity or NaN"):
        K.print_kernels([f], "p", DOUBLE, owners={"control_k3": "agent 'a7'"})


def test_every_kernel_carries_its_operation_count():
    law = synth.derive(ROOT / "specs" / "paper.yaml")
    package = emit.render(law)
    for a in law.agents:                    # each agent's file: its filter and its control kernel
        c = package.files[f"paper_{a.name}.c"]
        for f in (a.filter, a.control):
            assert f"/* {f.name()}: {operations(f)} operations */\nstatic int paper_k_{f.name()}(" in c
        assert len(re.findall(r"^/\* \w+: \d+ operations \*/\nstatic int paper_k_", c, re.M)) == 2


# ----------------------------------------------------------------------------- the split

@pytest.fixture(scope="module")
def chain3():
    return synth.derive(synth.load_spec(CHAIN).at_order(3))


@settings(max_examples=15, deadline=None)
@given(max_ops=st.integers(1, 400))
def test_split_pieces_compute_the_law(chain3, max_ops):
    f = chain3.agents[0].control
    pieces = split_function(f, K._step_markers(f), max_ops)
    assert max(p.n_ops for p in pieces) <= max_ops
    assert sum(p.n_ops for p in pieces) == operations(f)
    assert [p.step for p in pieces] == sorted(p.step for p in pieces) and pieces[-1].step == 3
    g = compose(f, pieces)
    rng = np.random.default_rng(max_ops)
    point = [0.5, rng.normal(size=3) * 0.1, rng.normal(size=3) * 0.1, rng.normal(size=2), 0.3, 0.2]
    for a, b in zip(f.call(point), g.call(point)):
        np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-13, atol=1e-14)


def test_split_pieces_read_only_the_carry_they_use(chain3):
    """A piece's carry input holds the slots it reads, ascending, each one used: not every slot
    written before it, which made the pieces' total size quadratic in the law's (n = 10: 4.9 GB)."""
    f = chain3.agents[0].control
    pieces = split_function(f, K._step_markers(f), 20)
    for pc in pieces:
        g = pc.function
        assert list(pc.reads) == sorted(set(pc.reads)) and all(0 <= r < pc.offset for r in pc.reads)
        assert g.name_in(g.n_in() - 1) == "carry" and g.nnz_in(g.n_in() - 1) == len(pc.reads)
        assert all(g.which_depends("carry", list(g.name_out()), 1, False))
    assert sum(len(pc.reads) for pc in pieces) < sum(pc.offset for pc in pieces) / 2


def test_rewrite_gathers_a_compact_input_from_its_slots():
    """The printed piece reads entry k of its compact input at slot reads[k] of the caller's
    array; a read of that input in any other form is refused, not left unmapped."""
    from synth.emit.backends.c.casadi_text import KERNEL_DEF, rewrite_kernel, top_level_items
    [item] = [it for it in top_level_items(tiny_dump()) if KERNEL_DEF.match(it.lstrip().split("\n", 1)[0])]
    assert "arg[1]? arg[1][0] : 0" in item
    text = rewrite_kernel(item, tiny(), (1, (7,)))
    assert "arg[1][7]" in text and "arg[1][0]" not in text and "arg[0][1]" in text
    edited = item.replace("  return 0;", "  w[0] = *arg[1];\n  return 0;")
    with pytest.raises(GenerationError, match="reads input 1 in a form synth does not re-index"):
        rewrite_kernel(edited, tiny(), (1, (7,)))


def test_high_order_kernel_is_one_function_per_step():
    """n = 7 has ~20k operations: printed whole it took gcc -O2 10 s and 440 MB (n = 8: 87 s,
    2.4 GB); split, no C function has more than PIECE_OPS operations."""
    law = synth.derive(synth.load_spec(CHAIN).at_order(7))
    f = law.agents[0].control
    assert operations(f) > K.SPLIT_ABOVE
    printed = K.print_kernels([law.agents[0].filter, f], "bc", DOUBLE)
    k = printed[f.name()]
    counts = [int(m) for m in re.findall(r"^/\* control_k0_s\d+: (\d+) operations \*/$", printed.source, re.M)]
    assert k.pieces == len(counts) >= 7 and max(counts) <= K.PIECE_OPS and sum(counts) == k.n_ops
    assert f"/* control_k0: {k.n_ops} operations in {k.pieces} functions: one per backstepping step" \
        in printed.source
    assert printed["filter_k0"].pieces == 1


def test_split_kernel_pieces_go_to_units_of_bounded_size():
    """With a unit prefix, the pieces are external functions in translation units of at most
    unit_ops operations, declared by the prototypes; the agent's file keeps the chain only."""
    law = synth.derive(synth.load_spec(CHAIN).at_order(3))
    f = law.agents[0].control
    printed = K.print_kernels([f], "bc", DOUBLE, split_above=0, piece_ops=20,
                              unit_prefix="bc_a", unit_ops=70)
    units = printed.units
    assert len(units) >= 3 and [u.index for u in units] == list(range(len(units)))
    assert sum(u.n_ops for u in units) == operations(f) and max(u.n_ops for u in units) <= 70
    assert not re.search(r"^static int bc_k_control_k0_s\d+\(", printed.source, re.M)
    assert "static int bc_k_control_k0(" in printed.source
    defined = []
    for u in units:
        names = re.findall(r"^int (bc_a_k_control_k0_s\d+)\(", u.source, re.M)
        assert [p.split("(")[0].split()[-1] for p in u.prototypes] == names
        assert not re.search(r"^static int ", u.source, re.M)          # only helpers are static
        defined += names
    called = re.findall(r"\(void\)(bc_a_k_control_k0_s\d+)\(", printed.source)
    assert called == defined and len(defined) == printed[f.name()].pieces
    # without a unit prefix (and for the unsplit filter) nothing moves
    assert not K.print_kernels([f], "bc", DOUBLE, split_above=0, piece_ops=20).units
    assert not K.print_kernels([law.agents[0].filter], "bc", DOUBLE, unit_prefix="bc_a").units


def test_split_c_matches_casadi(tmp_path, monkeypatch):
    """The split C, compiled and called through the wrapper, is the law to 1e-12; the agent's
    own files (its file and its kernel's units) link alone, with libm only."""
    monkeypatch.setattr(K, "SPLIT_ABOVE", 0)
    monkeypatch.setattr(K, "PIECE_OPS", 40)
    monkeypatch.setattr(K, "UNIT_OPS", 100)
    design = synth.load_spec(CHAIN).at_order(3)
    r = emit.generate(design, out=tmp_path / "chain")
    m = re.search(r"control_k0: \d+ operations in (\d+) functions: one per backstepping step \(n = 3\)",
                  (r.out_dir / "bench_chain_chain.c").read_text())
    assert m and int(m.group(1)) >= 6
    units = sorted(r.out_dir.glob("bench_chain_chain_k*.c"))
    assert len(units) >= 2
    assert all(u.name in (r.out_dir / "Makefile").read_text() for u in units)
    # `make UNIT_OPT=-O1` lowers the units' optimisation only
    plan = subprocess.run(["make", "-n", "shared", "UNIT_OPT=-O1"], cwd=r.out_dir, check=True,
                          capture_output=True, text=True).stdout.splitlines()
    for src in [*units, r.out_dir / "bench_chain_chain.c"]:
        [line] = [ln for ln in plan if f" -c {src.name} " in ln]
        assert (" -O1 " in line) == (src in units) and (" -O2 " in line) == (src not in units)
    node = [r.out_dir / "bench_chain_chain.c", *units]
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O1", "-fPIC", "-shared",
                    "-Wl,--no-undefined", *map(str, node), "-o", str(tmp_path / "node.so"), "-lm"],
                   check=True, capture_output=True, text=True)
    module = load_wrapper(r.out_dir)
    a = synth.derive(design).agents[0]
    for t, yhat, y_nbr, x, th, chi in random_points(design, a, 200, 5, 0.95):
        flt = module.AGENTS[0].filter(t, yhat, y_nbr)
        c = module.AGENTS[0].control(t, x, yhat, th, chi, flt)
        ref = a.control(t, x, yhat, th, chi, flt.nu)
        got = np.concatenate([[c.u, c.ubar, c.chi_dot], c.theta_hat_dot, c.e, c.alpha, [c.zeta_track]])
        want = np.concatenate([np.asarray(v, float).ravel() for v in ref])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-300)


if __name__ == "__main__":
    GOLDEN.parent.mkdir(exist_ok=True)
    GOLDEN.write_text(tiny_dump())
    print(f"wrote {GOLDEN} from casadi {ca.__version__}")
