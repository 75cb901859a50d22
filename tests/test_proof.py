"""synth --proof eva: the spec's proof: box, the kernels' guards, and Frama-C Eva's verdict on
the generated step() (docs/reliability.md).

The analysis tests need frama-c (Debian: frama-c-base; .ci/run installs it) and are skipped
without it. One of them removes a guard from a copy of the C and sees the analysis fail, so
that "0 alarms" is shown to be a verdict the analysis can refuse.
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from synth.emit import generate
from synth.errors import SpecError
from synth.spec.model import loads_spec
from synth.spec.proof import DEFAULTS

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "specs" / "paper.yaml"
needs_frama_c = pytest.mark.skipif(shutil.which("frama-c") is None, reason="frama-c not installed (frama-c-base)")


def _paper_with(extra: str):
    return loads_spec(PAPER.read_text() + extra + "\n", "paper.yaml")


def test_proof_box_defaults_and_overrides():
    assert _paper_with("").proof["chi"] == DEFAULTS["chi"]
    box = _paper_with("proof: {chi: [-3, 3], t: [0, 20]}").proof
    assert box["chi"] == (-3.0, 3.0) and box["t"] == (0.0, 20.0) and box["x"] == DEFAULTS["x"]


@pytest.mark.parametrize("extra, field, says", [
    ("proof: {chi: [3, -3]}", "proof.chi", "lo < hi"),
    ("proof: {chii: [1, 2]}", "proof.chii", "did you mean 'chi'"),
    ("proof: {dt: [0, 0.01]}", "proof.dt", "positive"),
    ("proof: {x: [-1, 2, 3]}", "proof.x", "interval [lo, hi]"),
    ("proof: {x: [a, 1]}", "proof.x", "expected a number"),
    ("proof: {x: [-1e40, 1]}", "proof.x", "magnitude at most"),
    ("proof: [1, 2]", "proof", "expected a mapping"),
])
def test_proof_box_refusals_name_the_field(extra, field, says):
    with pytest.raises(SpecError) as exc:
        _paper_with(extra)
    assert exc.value.field == field and says in str(exc.value)


def test_cli_refuses_an_unknown_proof_kind(tmp_path):
    r = subprocess.run([str(ROOT / ".venv" / "bin" / "synth"), "--plant", str(PAPER), "--proof", "coq",
                        "--out", str(tmp_path / "p")], capture_output=True, text=True)
    assert r.returncode == 2 and "--proof" in r.stderr and not (tmp_path / "p").exists()


def test_kernels_guard_the_funnel_before_the_transform():
    """The paper's filter kernel tests zeta_filter right where it is computed, before the log."""
    c = (ROOT / "generated" / "paper" / "paper_agent1.c").read_text()
    body = c[c.index("static int paper_k_filter_k0"):c.index("/* control_k0")]
    m = re.search(r"(a\d+)=\((a\d+)/(a\d+)\);\n  if \(!\(\(\1 > -1\.\) && \(\1 < 1\.\)\)\) \{", body)
    assert m, "no funnel guard after zeta_filter's division"
    assert body.index(m.group(0)) < body.index("log(")


@pytest.fixture(scope="module", params=["double", "float"])
def proof_package(request, tmp_path_factory):
    out = tmp_path_factory.mktemp("proof") / request.param
    generate(PAPER, out=out, precision=request.param, proof="eva")
    return out


def test_harness_is_plain_c_and_runs(proof_package, tmp_path):
    """Without __FRAMAC__ the harness is a C99 program (every input its midpoint)."""
    exe = tmp_path / "h"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion",
                    "-I", str(proof_package), str(proof_package / "paper_agent1_eva.c"),
                    str(proof_package / "paper_agent1.c"), str(proof_package / "paper_status.c"),
                    "-lm", "-o", str(exe)], check=True)
    assert subprocess.run([str(exe)]).returncode in (0, 1, 2, 3)


def _prove(folder: Path, *targets: str) -> subprocess.CompletedProcess:
    return subprocess.run(["make", "-s", "prove", *targets] if not targets else ["make", "-s", *targets],
                          cwd=folder, capture_output=True, text=True, timeout=1800)


@needs_frama_c
@pytest.mark.slow
def test_make_prove_paper_has_no_alarm(proof_package):
    r = _prove(proof_package)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.split("\n")[:4] == [f"agent{k}: 0 alarms" for k in range(1, 5)], r.stdout


# A factor guard of a proof package's kernel (synth/emit/backends/c/guards.py, bound_operands).
_FACTOR_GUARD = (r"  if \(!\(\((\w+) > -1e\+\d+f?\) && \(\1 < 1e\+\d+f?\)\)\) \{\n"
                 r"    fail = 1;\n    \1 = 0\.0f?;\n  \}\n")
# Each mutation removes guards of agent 1's C, as (pattern, how many; 0: every one): the funnel's
# (filter kernel), or the RK4 stage's box check on chi with the factor guards (either alone still
# bounds the Nussbaum gain's product at a stage); the same harness must then report alarms.
_MUTATIONS = {
    "funnel": [(r"  if \(!\(\((a\d+) > -1\.f?\) && \(\1 < 1\.f?\)\)\) \{\n(?:    [^\n]*\n)*?  \}\n", 1)],
    "stage-chi-and-factors": [(r"    if \(!\(\(s->chi >= [^\n]*\n[^\n]*\n    \}\n", 1), (_FACTOR_GUARD, 0)],
}


@needs_frama_c
@pytest.mark.slow
@pytest.mark.parametrize("mutation", sorted(_MUTATIONS))
def test_a_removed_guard_is_an_alarm(proof_package, tmp_path, mutation):
    copy = tmp_path / "pkg"
    shutil.copytree(proof_package, copy, ignore=shutil.ignore_patterns("build"))
    c = copy / "paper_agent1.c"
    text = c.read_text()
    for pattern, count in _MUTATIONS[mutation]:
        text, n = re.subn(pattern, "", text, count=count)
        assert n == count or (count == 0 and n > 0), f"the {mutation} guards are not in the C any more; update it"
    c.write_text(text)
    r = _prove(copy, "build/prove/paper_agent1_eva.alarms")
    assert r.returncode == 0, r.stdout + r.stderr
    line = (copy / "build" / "prove" / "paper_agent1_eva.alarms").read_text().strip()
    m = re.fullmatch(r"agent1: (\d+) alarms", line)
    assert m and int(m.group(1)) > 0, line
    assert _prove(copy).returncode != 0


_STAGE_C = r"""
#include <stdio.h>
#include <string.h>
#include "paper.h"
int main(void)
{
    paper_state s = { { 0.2, 0.1 }, { 0.5 }, 7.0 };   /* chi = 7: outside the default box [-5, 5] */
    paper_state before;
    paper_control_out out;
    const paper_real x[2] = { 0.25, 0.1 };
    const paper_real y_nbr[2] = { 0.1, 0.0 };
    paper_status st;
    before = s;
    st = paper_agent1_step(0.0, 1e-3, x, y_nbr, &s, &out);
    printf("%d %d %g\n", (int)st, memcmp(&s, &before, sizeof s) == 0, out.u);
    s.chi = 0.5;                                    /* inside: an ordinary step */
    st = paper_agent1_step(0.0, 1e-3, x, y_nbr, &s, &out);
    printf("%d\n", (int)st);
    return 0;
}
"""


def test_stage_guard_refuses_a_state_outside_the_box(tmp_path):
    """With --proof eva a controller state outside the proof box is nonfinite_output (3), u = 0 and
    the state unchanged; inside it the step is OK."""
    out = tmp_path / "pkg"
    generate(PAPER, out=out, proof="eva")
    (tmp_path / "t.c").write_text(_STAGE_C)
    exe = tmp_path / "t"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-I", str(out), str(tmp_path / "t.c"),
                    str(out / "paper_agent1.c"), "-lm", "-o", str(exe)], check=True)
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert lines == ["3", "1", "0", "0"], lines




def test_factor_guards_only_in_proof_packages(proof_package):
    """Under --proof eva the kernels test their factors against the bound; the golden package
    (no --proof) has none of those tests."""
    assert re.search(_FACTOR_GUARD, (proof_package / "paper_agent1.c").read_text())
    assert not re.search(_FACTOR_GUARD, (ROOT / "generated" / "paper" / "paper_agent1.c").read_text())


@pytest.fixture(scope="module")
def chain3_float(tmp_path_factory):
    """bench_chain at n = 3 in float, the smallest case whose proof needs the factor guards."""
    out = tmp_path_factory.mktemp("chain3") / "float"
    generate(ROOT / "specs" / "bench_chain.yaml", order=3, out=out, precision="float", proof="eva")
    return out


@needs_frama_c
@pytest.mark.slow
@pytest.mark.parametrize("strip", [False, True], ids=["guarded", "without-factor-guards"])
def test_factor_guards_make_bench_chain_n3_float_provable(chain3_float, tmp_path, strip):
    """0 alarms with the factor guards; without them, the same C has alarms (17 measured: products
    in the law's higher derivatives that Eva's intervals bound past 3.4e38)."""
    copy = tmp_path / "pkg"
    shutil.copytree(chain3_float, copy, ignore=shutil.ignore_patterns("build"))
    if strip:
        c = copy / "bench_chain_chain.c"
        text, n = re.subn(_FACTOR_GUARD, "", c.read_text())
        assert n > 0, "no factor guard in the C any more; update the mutation"
        c.write_text(text)
    r = _prove(copy, "build/prove/bench_chain_chain_eva.alarms")
    assert r.returncode == 0, r.stdout + r.stderr
    line = (copy / "build" / "prove" / "bench_chain_chain_eva.alarms").read_text().strip()
    m = re.fullmatch(r"chain: (\d+) alarms", line)
    assert m and (int(m.group(1)) > 0) == strip, line
