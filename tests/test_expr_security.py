"""Untrusted input: spec strings and spec files are parsed, never executed.

Hostile expressions and YAML must end in a clean :class:`SpecError` (never a
RecursionError, MemoryError or any other exception), fast, and with nothing run:
every test runs in ``tmp_path`` and checks that no PWNED marker appears. The
positive half checks that the whitelisted grammar is accepted and that the SymPy
and CasADi builders agree with a hand-written numpy reference.
"""

from __future__ import annotations

import ast
import builtins
import copy
import math
import os
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import sympy as sp
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import synth.spec.expr as ex
import synth.spec.yamlio as yamlio
from synth.errors import ExpressionError, SpecError
from synth.spec.model import load_spec, loads_spec

ROOT = Path(__file__).resolve().parent.parent
SPECS = ROOT / "specs"
PAPER = yaml.safe_load((SPECS / "paper.yaml").read_text())


def states(name: str) -> bool:
    return name in {"x1", "x2", "t"}


@pytest.fixture
def jail(tmp_path, monkeypatch):
    """Run in tmp_path and record any shell command; yields the marker path."""
    monkeypatch.chdir(tmp_path)
    ran = []
    monkeypatch.setattr(os, "system", lambda cmd: ran.append(cmd) or 0)
    marker = tmp_path / "PWNED"
    yield marker
    assert not marker.exists(), "a hostile string was executed"
    assert not (ROOT / "PWNED").exists()
    assert ran == [], f"os.system was called with {ran}"


def write_paper(tmp_path: Path, mutate) -> Path:
    data = copy.deepcopy(PAPER)
    mutate(data)
    p = tmp_path / "hostile.yaml"
    p.write_text(yaml.safe_dump(data, sort_keys=False))
    return p


def refused(source, *, needle: str = "", **kw) -> ExpressionError:
    """Assert ``ex.parse`` refuses ``source`` with an ExpressionError. The needle names the check
    that refused it, which runs before anything costly (a wall time would not prove that, and a
    loaded machine outlasts any bound)."""
    with pytest.raises(ExpressionError) as info:
        ex.parse(source, allowed=states, field="phi.1[0]", path="spec.yaml", line=7, **kw)
    assert type(info.value) is ExpressionError
    msg = str(info.value)
    assert msg.startswith("spec.yaml:7, field 'phi.1[0]': "), msg
    assert needle in msg, msg
    return info.value


# ----------------------------------------------------------------------------- hostile expressions

HOSTILE = [
    ("__import__('os').system('touch PWNED')", "only plain function calls"),
    ("__import__('os')", "unknown function '__import__'"),
    ("eval('1')", "unknown function 'eval'"),
    ("exec('open(\"PWNED\", \"w\")')", "unknown function 'exec'"),
    ("open('PWNED', 'w')", "unknown function 'open'"),
    ("().__class__.__bases__[0].__subclasses__()", "only plain function calls"),
    ("().__class__", "attribute access"),
    ("x1.real", "attribute access"),
    ("sin.__call__(x1)", "only plain function calls"),
    ("__builtins__", "unknown symbol '__builtins__'"),
    ("lambda: 1", "lambda is not allowed"),
    ("(lambda x1: x1)(2)", "only plain function calls"),
    ("[x1 for x1 in (1, 2)]", "comprehensions are not allowed"),
    ("sum(x1 for x1 in (1, 2))", "unknown function 'sum'"),
    ("sin(x1 for x1 in (1, 2))", "generator expressions are not allowed"),
    ("{x1: 1 for x1 in (1,)}", "comprehensions are not allowed"),
    ("f'{x1}'", "f-strings are not allowed"),
    ("f'{__import__(\"os\").system(\"touch PWNED\")}'", "f-strings are not allowed"),
    ("(x1 := 3)", "':=' is not allowed"),
    ("sin(*x1)", "exactly one plain argument"),
    ("sin(*[x1])", "exactly one plain argument"),
    ("sin(x=x1)", "exactly one plain argument"),
    ("sin(**{'x': 1})", "exactly one plain argument"),
    ("sin(x1, x2)", "exactly one plain argument"),
    ("sin()", "exactly one plain argument"),
    ("x1 if x2 else 0", "'if ... else' is not allowed"),
    ("x1 < x2", "comparisons are not allowed"),
    ("x1 and x2", "'and'/'or' are not allowed"),
    ("x1 % 2", "this operator is"),
    ("x1 // 2", "this operator is"),
    ("x1 @ x2", "this operator is"),
    ("x1 ^ 2", "use ** for powers"),
    ("~x1", "this operator is"),
    ("not x1", "this operator is"),
    ("x1[0]", "indexing such as x[k] is only allowed"),
    ("(x1, x2)", "tuples are not allowed"),
    ("[x1]", "lists are not allowed"),
    ("'x1'", "is not a real number"),
    ("b'x1'", "is not a real number"),
    ("1j", "is not a real number"),
    ("True", "is not a real number"),
    ("None", "is not a real number"),
    ("...", "is not a real number"),
    ("sin", "must be called"),
    ("x1 = 2", "not a valid expression"),
    ("import os", "not a valid expression"),
    ("x1; x2", "not a valid expression"),
    ("x1\nx2", "not a valid expression"),
    ("\x00", "not a valid expression"),
    ("await x1", "'await' is not allowed"),
    ("yield x1", "not a valid expression"),
    ("s\u0131n(x1)", "plain ASCII"),           # dotless i
    ("x\uff11", "plain ASCII"),                # fullwidth 1, NFKC-folds to x1
    ("", "expression is empty"),
    ("   ", "expression is empty"),
]


@pytest.mark.parametrize("source, needle", HOSTILE)
def test_hostile_expression_is_refused(jail, source, needle):
    refused(source, needle=needle)


@pytest.mark.parametrize("source, needle", [
    ("x1**999999999", "exponent 1e+09 is larger than 64"),
    ("x1**-999999999", "exponent -1e+09 is larger than 64"),
    ("9**9**9**9", "larger than 64"),
    ("x1**(1000*1000)", "exponent 1e+06 is larger than 64"),
    ("x1**(10**3)", "larger than 64"),
    ("((9**64)**64)**64", "overflows double precision"),
    ("(10**12)**64", "overflows double precision"),
    ("x1**x2**x1", "nested symbolic exponents"),
    ("1e999", "not finite"),
    ("-1e999", "not finite"),
    ("1e13", "exceeds 1e+12"),
    ("9" * 400, "<huge integer>"),
    ("1/0", "division by zero"),
    ("x1/(1-1)", "division by zero"),
    ("0**-1", "division by zero"),
    ("(-8)**(1/3)", "is not real"),
    ("sqrt(-1)", "outside the domain of sqrt"),
    ("log(0)", "outside the domain of log"),
    ("asin(2)", "outside the domain of asin"),
    ("exp(1000)", "overflows double precision"),
    ("cosh(1e6)", "overflows double precision"),
])
def test_huge_or_undefined_constants_are_refused(jail, source, needle):
    refused(source, needle=needle)


@pytest.mark.parametrize("source, needle", [
    ("(" * 100_000 + "x1" + ")" * 100_000, "characters long; the limit is 2000"),
    ("x1+" * 100_000 + "x1", "characters long"),
    ("-" * 100_000 + "x1", "characters long"),
    ("(" * 41 + "x1" + ")" * 41, "nests brackets deeper than 40"),
    ("sin(" * 50 + "x1" + ")" * 50, "nests brackets deeper than 40"),
    ("[" * 999 + "]" * 999, "nests brackets deeper than 40"),
    ("-" * 1500 + "x1", "nests deeper than 200"),
    ("x1**" * 300 + "x1", "nests deeper than 200"),
    ("x1**" * 3 + "x1", "nested symbolic exponents"),
    ("+".join(["x1"] * 501), "nests deeper than 200"),
    ("*".join(["(x1+x1+x1+x1)"] * 100), "more than 500 terms"),
])
def test_huge_nesting_and_length_are_refused(jail, source, needle):
    refused(source, needle=needle)


def test_deep_but_legal_expressions_are_accepted():
    ex.parse("(" * 40 + "x1" + ")" * 40, allowed=states)
    e = ex.parse("+".join(["x1"] * 150), allowed=states)           # a flat sum nests 150 deep in ast
    assert float(ex.to_sympy(e.tree, {"x1": sp.Integer(1)})) == 150


@pytest.mark.parametrize("value, needle", [
    (True, "got a boolean"), (None, "got NoneType"), ([1], "got list"), ({"a": 1}, "got dict"),
    (float("inf"), "not finite"), (float("nan"), "not finite"), (10 ** 400, "not finite"),
])
def test_non_string_sources(value, needle):
    refused(value, needle=needle)


def test_symbols_outside_the_field_are_refused():
    refused("x3", needle="unknown symbol 'x3'")
    err = refused("y", needle="unknown symbol 'y'; this field may use x1 and x2", expected="x1 and x2")
    assert err.field == "phi.1[0]" and err.line == 7 and err.path == "spec.yaml"


@pytest.mark.parametrize("where", ["phi", "leader", "nussbaum", "g", "name", "description"])
@pytest.mark.parametrize("source", ["__import__('os').system('touch PWNED')",
                                    "().__class__.__bases__[0].__subclasses__()",
                                    "(" * 100_000 + ")" * 100_000,
                                    "x1**999999999"])
def test_hostile_strings_in_every_spec_field(jail, tmp_path, where, source):
    def mutate(d):
        if where == "phi":
            d["agents"][0]["phi"][1] = [source]
        elif where == "g":
            d["simulation"]["cases"]["case1"]["agent2"] = source
        else:
            d[where] = source
    p = write_paper(tmp_path, mutate)
    if where == "description":                   # free text: stored, never parsed or executed
        load_spec(p).at_order()
        return
    with pytest.raises(SpecError) as info:
        load_spec(p).at_order()
    assert str(p) in str(info.value)


# ----------------------------------------------------------------------------- hostile YAML

PYTHON_TAGS = [
    "!!python/object/apply:os.system [\"touch PWNED\"]",
    "!!python/object/apply:os.system\n  args: [\"touch PWNED\"]",
    "!!python/object/new:os.system [\"touch PWNED\"]",
    "!!python/name:os.system",
    "!!python/module:os",
    "!!python/object:subprocess.Popen {args: [touch, PWNED]}",
    "!!python/tuple [1, 2]",
    "!custom {a: 1}",
]


@pytest.mark.parametrize("tag", PYTHON_TAGS)
@pytest.mark.parametrize("key", ["name", "leader", "description"])
def test_yaml_python_tags_are_refused(jail, tmp_path, tag, key):
    text = (SPECS / "paper.yaml").read_text()
    head, sep, rest = text.partition(f"\n{key}: ")
    assert sep
    rest = rest.split("\n", 1)[1]
    p = tmp_path / "tagged.yaml"
    p.write_text(f"{head}\n{key}: {tag}\n{rest}")
    with pytest.raises(SpecError, match="malformed YAML: could not determine a constructor") as info:
        load_spec(p)
    assert info.value.line == head.count("\n") + 2


def test_yaml_alias_bomb_is_refused_at_the_first_alias(jail, tmp_path):
    rows = ['a0: &a0 ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for i in range(1, 10):
        prev = f"*a{i - 1}"
        rows.append(f"a{i}: &a{i} [{', '.join([prev] * 9)}]")
    p = tmp_path / "laughs.yaml"
    p.write_text("\n".join(rows) + "\n")
    with pytest.raises(SpecError, match=r"aliases \(\*name\) are not allowed") as info:
        load_spec(p)
    assert info.value.line == 2 and str(info.value).startswith(f"{p}:2: ")


def test_yaml_merge_key_alias_is_refused(tmp_path):
    p = tmp_path / "merge.yaml"
    p.write_text("base: &b {d: 1}\nagent: {<<: *b, name: a}\n")
    with pytest.raises(SpecError, match="aliases"):
        load_spec(p)


def test_anchor_without_alias_is_harmless(tmp_path):
    text = (SPECS / "paper.yaml").read_text().replace("performance:", "performance: &perf", 1)
    assert loads_spec(text, "anchor.yaml").at_order().lam == 2


def test_non_utf8_bytes(tmp_path):
    p = tmp_path / "latin1.yaml"
    p.write_bytes("name: caf\u00e9\n".encode("latin-1"))
    with pytest.raises(SpecError, match=r"not UTF-8 text \(bad byte at offset 9\); save it as UTF-8"):
        load_spec(p)


def test_random_binary_garbage(tmp_path):
    rng = np.random.default_rng(7)
    for i in range(20):
        p = tmp_path / f"garbage{i}.yaml"
        p.write_bytes(rng.integers(0, 256, size=4096, dtype=np.uint8).tobytes())
        with pytest.raises(SpecError):
            load_spec(p)


def test_five_megabyte_file_is_refused_without_being_parsed(tmp_path, monkeypatch):
    p = tmp_path / "big.yaml"
    p.write_bytes(b"name: paper\n" + b"# padding " * 500_000)
    assert p.stat().st_size > 5_000_000
    monkeypatch.setattr(yaml, "load", lambda *a, **k: pytest.fail("a huge file reached the YAML parser"))
    with pytest.raises(SpecError, match="spec file is larger than 1000000 bytes"):
        load_spec(p)


def test_reading_is_bounded(tmp_path, monkeypatch):
    """Only MAX_BYTES + 1 bytes are read, so a file that never ends (one that grows while it is
    read) cannot exhaust memory."""
    asked = []

    def endless(fd, size):
        asked.append(size)
        assert size > 0, "the whole file was requested"
        return b"#" * size

    p = tmp_path / "endless.yaml"
    p.write_text("name: paper\n")
    monkeypatch.setattr(os, "read", endless)
    with pytest.raises(SpecError, match="larger than"):
        load_spec(p)
    assert sum(asked) == yamlio.MAX_BYTES + 1


def test_deeply_nested_yaml(tmp_path):
    p = tmp_path / "deep.yaml"
    p.write_text("name: " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(SpecError, match="YAML nests too deeply"):
        load_spec(p)


@pytest.mark.parametrize("value, needle", [
    ("1" * 5000, r"cannot read '1111.*' as a YAML int"),
    ("2001-13-45", r"cannot read '2001-13-45' as a YAML timestamp"),
    ("!!binary 'not base64!'", r"malformed YAML|cannot read"),
    ("!!float abc", r"cannot read 'abc' as a YAML float"),
])
def test_yaml_values_that_break_constructors(tmp_path, value, needle):
    p = tmp_path / "values.yaml"
    p.write_text(f"name: paper\norder: {value}\n")
    with pytest.raises(SpecError, match=needle) as info:
        load_spec(p)
    assert info.value.line == 2


def test_unhashable_key(tmp_path):
    p = tmp_path / "key.yaml"
    p.write_text("? [a, b]\n: 1\n")
    with pytest.raises(SpecError, match="mapping keys must be plain scalars"):
        load_spec(p)


# ----------------------------------------------------------------------------- nothing is evaluated

@pytest.fixture
def string_parsers(monkeypatch):
    """Record every eval/exec of a *string* and every SymPy string parse (sympify(str) goes through it)."""
    import sympy.parsing.sympy_parser as parser
    calls = []
    real_eval, real_exec, real_parse = builtins.eval, builtins.exec, parser.parse_expr

    def spy(name, real):
        def wrapper(*args, **kwargs):
            if name == "parse_expr" or (args and isinstance(args[0], str)):
                calls.append((name, str(args[0])[:80] if args else ""))
            return real(*args, **kwargs)
        return wrapper
    monkeypatch.setattr(builtins, "eval", spy("eval", real_eval))
    monkeypatch.setattr(builtins, "exec", spy("exec", real_exec))
    monkeypatch.setattr(parser, "parse_expr", spy("parse_expr", real_parse))
    return calls


def test_the_string_spy_sees_sympify_and_eval(string_parsers):
    sp.sympify("x + 1")                             # parse_expr, which itself exec/evals strings
    assert string_parsers[0] == ("parse_expr", "x + 1")
    string_parsers.clear()
    eval("1 + 1")                                   # noqa: S307 - the spy's own self-check
    assert string_parsers == [("eval", "1 + 1")]
    sp.sympify(2) + sp.Symbol("y")                  # not strings: not recorded
    assert len(string_parsers) == 1


def test_loading_never_evaluates_a_string(string_parsers):
    load_spec(SPECS / "paper.yaml").at_order()
    load_spec(SPECS / "bench_chain.yaml").at_order(6)
    assert string_parsers == []


def _pipeline():
    import importlib

    import synth
    design = load_spec(SPECS / "paper.yaml").at_order()
    synth.derive(design)
    importlib.import_module("synth.analysis").render_report(design, samples=5)
    importlib.import_module("synth.emit").render(synth.derive(design))


@pytest.fixture(scope="module")
def warm_pipeline():
    _pipeline()         # first imports exec module code (dataclasses build methods from strings)


def test_the_pipeline_never_evaluates_a_string(warm_pipeline, string_parsers):
    """Spec -> derive -> report -> rendered C never parses a spec string (Jinja's exec of its own
    compiled code objects is not a string and is not recorded)."""
    _pipeline()
    assert string_parsers == []


# sympify is left to the runtime check above: sympify(str) always reaches parse_expr.
FORBIDDEN_CALLS = {"eval", "exec", "__import__", "parse_expr", "unsafe_load", "full_load",
                   "load_all", "unsafe_load_all"}


def test_no_module_of_synth_evaluates_strings():
    """Static guard for the team rule: no eval/exec/__import__/parse_expr, and YAML only through the
    safe, alias-free loader."""
    offenders = []
    for path in sorted((ROOT / "synth").rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) else ""
                if name in FORBIDDEN_CALLS:
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}: {name}()")
                if name == "load" and isinstance(f, ast.Attribute) and getattr(f.value, "id", "") == "yaml":
                    loader = {kw.arg: kw.value for kw in node.keywords}.get("Loader")
                    if not (isinstance(loader, ast.Name) and loader.id == "_Loader"):
                        offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}: yaml.load without _Loader")
    assert offenders == []
    assert issubclass(yamlio._Loader, yaml.SafeLoader)


# ----------------------------------------------------------------------------- property tests

EXPRESSION_ALPHABET = "x12k t+-*/().,[]e9_ sincoexplgqrtabhpi=:'\"!@%^~<>{}\\\n"


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(st.text(max_size=120), st.text(alphabet=EXPRESSION_ALPHABET, max_size=120)))
@pytest.mark.slow
def test_random_text_parses_or_raises_expression_error(source):
    try:
        out = ex.parse(source, allowed=lambda s: s in {"x1", "x2", "t", "k"}, allow_indexed=True)
    except ExpressionError:
        return
    assert isinstance(out, ex.ParsedExpr)
    assert out.symbols() <= {"x1", "x2", "t", "k", "x[k+0]"} | {f"x[k{o:+d}]" for o in range(-64, 65)}


_ATOMS = st.sampled_from(["x1", "x2", "t", "2", "0.5", "pi", "e", "1e-3"])


def _grow(children):
    unary = st.builds(lambda f, a: f"{f}({a})", st.sampled_from(sorted(ex.FUNCTIONS)), children)
    binary = st.builds(lambda a, op, b: f"({a}){op}({b})", children, st.sampled_from(["+", "-", "*", "/"]),
                       children)
    power = st.builds(lambda a, p: f"({a})**{p}", children, st.sampled_from(["2", "3", "-1", "0.5"]))
    neg = st.builds(lambda a: f"-({a})", children)
    return st.one_of(unary, binary, power, neg)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.recursive(_ATOMS, _grow, max_leaves=12))
def test_random_grammar_expressions_parse_or_are_refused_cleanly(source):
    """Well-formed sentences of the grammar parse, unless a constant part is undefined (sqrt(-2))."""
    try:
        out = ex.parse(source, allowed=states)
    except ExpressionError as err:
        assert any(w in err.reason for w in ("undefined", "division by zero", "overflows", "not real",
                                              "larger than", "nested symbolic", "simplifies to the constant")), \
            err.reason
        return
    env_s = {"x1": sp.Symbol("x1"), "x2": sp.Symbol("x2"), "t": sp.Symbol("t")}
    env_c = {k: ca.SX.sym(k) for k in env_s}
    ex.to_sympy(out.tree, env_s)
    ex.to_casadi(out.tree, env_c)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(st.data())
def test_mutated_paper_spec_loads_or_raises_spec_error(data):
    """Random edits of specs/paper.yaml either load (and resolve) or give a SpecError."""
    text = (SPECS / "paper.yaml").read_text()
    for _ in range(data.draw(st.integers(1, 3))):
        i = data.draw(st.integers(0, len(text)))
        j = data.draw(st.integers(i, min(len(text), i + 8)))
        text = text[:i] + data.draw(st.text(alphabet="-:[]{}&*!|>'\"#,. x1209\n", max_size=4)) + text[j:]
    try:
        loads_spec(text, "mutated.yaml").at_order()
    except SpecError:
        pass


# ----------------------------------------------------------------------------- the grammar, positively

VALID = [
    ("sin(x1) + cos(x2)", lambda x1, x2: np.sin(x1) + np.cos(x2)),
    ("exp(-x1**2)*tanh(x2)", lambda x1, x2: np.exp(-x1 ** 2) * np.tanh(x2)),
    ("log(1 + x1**2) - sqrt(x2**2 + 1)", lambda x1, x2: np.log(1 + x1 ** 2) - np.sqrt(x2 ** 2 + 1)),
    ("abs(x1 - x2)", lambda x1, x2: abs(x1 - x2)),
    ("pi*x1 + e", lambda x1, x2: np.pi * x1 + np.e),
    ("-x1**2", lambda x1, x2: -(x1 ** 2)),                     # unary minus binds weaker than **
    ("-x1 * -x2", lambda x1, x2: x1 * x2),
    ("+x1 - -x2", lambda x1, x2: x1 + x2),
    ("x1**-2 + x2**3", lambda x1, x2: x1 ** -2.0 + x2 ** 3),
    ("2**x1 * x2**0.5", lambda x1, x2: 2.0 ** x1 * np.sqrt(x2)),
    ("x1/x2 - 1/3", lambda x1, x2: x1 / x2 - 1 / 3),
    ("atan(x1) + asin(x1/10) + acos(x2/10)",
     lambda x1, x2: np.arctan(x1) + np.arcsin(x1 / 10) + np.arccos(x2 / 10)),
    ("sinh(x1) - cosh(x2) + tan(x1/3)", lambda x1, x2: np.sinh(x1) - np.cosh(x2) + np.tan(x1 / 3)),
    ("1e-3*x1 + 2.5e2", lambda x1, x2: 1e-3 * x1 + 250.0),
    ("x1**3 - 3*x1*x2**2", lambda x1, x2: x1 ** 3 - 3 * x1 * x2 ** 2),
    ("exp(x1**2)*sin(pi*x1/2)", lambda x1, x2: np.exp(x1 ** 2) * np.sin(np.pi * x1 / 2)),
    ("sqrt(2)*x1 + log(e)", lambda x1, x2: np.sqrt(2) * x1 + 1.0),
    ("((x1))", lambda x1, x2: x1),
    ("3", lambda x1, x2: 3.0),
]


def _points(n: int = 25) -> np.ndarray:
    rng = np.random.default_rng(2024)
    pts = rng.uniform(0.2, 2.0, size=(n, 2))           # positive x2 for sqrt/power; x1 away from 0
    pts[:, 0] *= rng.choice([-1, 1], size=n)
    return pts


@pytest.mark.parametrize("source, reference", VALID, ids=[s for s, _ in VALID])
def test_sympy_casadi_and_numpy_agree(source, reference):
    tree = ex.parse(source, allowed=states).tree
    xs, xc = sp.symbols("x1 x2", real=True), ca.SX.sym("x", 2)
    f_sym = ex.to_sympy(tree, {"x1": xs[0], "x2": xs[1]})
    f_ca = ca.Function("f", [xc], [ex.to_casadi(tree, {"x1": xc[0], "x2": xc[1]})])
    for x1, x2 in _points():
        want = reference(x1, x2)
        got_sym = complex(f_sym.subs({xs[0]: x1, xs[1]: x2}).evalf(17))
        got_ca = float(f_ca([x1, x2]))
        assert got_sym.imag == 0
        assert math.isclose(got_sym.real, want, rel_tol=1e-12, abs_tol=1e-12), (source, x1, x2)
        assert math.isclose(got_ca, want, rel_tol=1e-12, abs_tol=1e-12), (source, x1, x2)


def test_constants_stay_symbolic_in_sympy():
    tree = ex.parse("pi*x1 + e", allowed=states).tree
    x1 = sp.Symbol("x1")
    assert ex.to_sympy(tree, {"x1": x1}) == sp.pi * x1 + sp.E
    assert ex.to_sympy(ex.parse("2*x1", allowed=states).tree, {"x1": x1}).args[0] == sp.Integer(2)


def test_generic_index_substitution():
    src = "k*x[k]*x1 + x[k-1]**2 + sin(x[k - 2])"
    parsed = ex.parse(src, allowed=lambda s: s == "k" or s == "x1", allow_indexed=True)
    assert parsed.symbols() == {"k", "x1", "x[k+0]", "x[k-1]", "x[k-2]"}
    at3 = ex.substitute_k(parsed.tree, 3)
    assert ex.free_symbols(at3) == {"x1", "x2", "x3"}
    env = {f"x{i}": sp.Symbol(f"x{i}") for i in (1, 2, 3)}
    x1, x2, x3 = env["x1"], env["x2"], env["x3"]
    assert sp.simplify(ex.to_sympy(at3, env) - (3 * x3 * x1 + x2 ** 2 + sp.sin(x1))) == 0
    xc = ca.SX.sym("x", 3)
    f = ca.Function("f", [xc], [ex.to_casadi(at3, {"x1": xc[0], "x2": xc[1], "x3": xc[2]})])
    assert float(f([0.3, -0.7, 1.1])) == pytest.approx(3 * 1.1 * 0.3 + 0.49 + math.sin(0.3), rel=1e-14)


@pytest.mark.parametrize("index", ["x[1]", "x[k*2]", "x[k+999]", "y[k]", "x[k][k]", "x[k:1]", "x[-k]"])
def test_bad_generic_indices(index):
    with pytest.raises(ExpressionError, match=r"an index must be k|only x\[\.\.\.\] may be indexed"):
        ex.parse(index, allowed=lambda s: s == "k", allow_indexed=True)


def test_indexed_nodes_must_be_resolved_before_building():
    tree = ex.parse("x[k]", allowed=lambda s: False, allow_indexed=True).tree
    with pytest.raises(TypeError, match="unresolved"):
        ex.to_sympy(tree, {})
    with pytest.raises(TypeError, match="unresolved"):
        ex.to_casadi(tree, {})


def test_yaml_numbers_are_expressions():
    assert ex.parse(2, allowed=states).tree == ex.Num(2.0)
    assert ex.parse(-0.5, allowed=states).source == "-0.5"
