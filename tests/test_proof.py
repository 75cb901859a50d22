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


# Each mutation removes one guard of agent 1's C: the funnel's (filter kernel) or the RK4 stage's
# box check on chi; the same harness must then report alarms.
_MUTATIONS = {
    "funnel": (r"  if \(!\(\((a\d+) > -1\.f?\) && \(\1 < 1\.f?\)\)\) \{\n(?:    [^\n]*\n)*?  \}\n", 1),
    "stage-chi": (r"    if \(!\(\(s->chi >= [^\n]*\n[^\n]*\n    \}\n", 1),
}


@needs_frama_c
@pytest.mark.slow
@pytest.mark.parametrize("mutation", sorted(_MUTATIONS))
def test_a_removed_guard_is_an_alarm(proof_package, tmp_path, mutation):
    copy = tmp_path / "pkg"
    shutil.copytree(proof_package, copy, ignore=shutil.ignore_patterns("build"))
    c = copy / "paper_agent1.c"
    pattern, count = _MUTATIONS[mutation]
    text, n = re.subn(pattern, "", c.read_text(), count=count)
    assert n == count, f"the {mutation} guard is not in the C any more; update the mutation"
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


_FACTOR_C = r"""
#include <stdio.h>
#include "paper.h"
int main(void)
{
    paper_state s = { { 0.2, 0.1 }, { BIG }, 0.5 };   /* theta_hat beyond the factors' bound */
    paper_filter_out filter;
    paper_control_out out;
    const paper_real x[2] = { 0.25, 0.1 };
    const paper_real y_nbr[2] = { 0.1, 0.0 };
    paper_status st = paper_agent1_filter(0.0, s.yhat, y_nbr, &filter);
    printf("%d ", (int)st);
    st = paper_agent1_control(0.0, x, &s, &filter, &out);
    printf("%d %g\n", (int)st, (double)out.u);
    return 0;
}
"""
# A factor guard of a proof package's kernel (synth/emit/backends/c/guards.py, bound_operands).
_FACTOR_GUARD = r"  if \(!\(\((\w+) > -1e\+\d+f?\) && \(\1 < 1e\+\d+f?\)\)\) \{\n    fail = 1;\n    \1 = 0\.0f?;\n  \}\n"


@pytest.mark.parametrize("strip", [False, True], ids=["guarded", "stripped"])
def test_factor_guard_refuses_a_factor_beyond_its_bound(proof_package, tmp_path, strip):
    """A finite theta_hat beyond the factors' bound (1e15 in float, 1e150 in double) makes the proof
    package's control nonfinite_output (3) with u = 0; the same C without its factor guards
    computes a finite u from it and says OK (0): the guard is what refuses it."""
    c = (proof_package / "paper_agent1.c").read_text()
    text, n = re.subn(_FACTOR_GUARD, "", c)
    assert n > 0, "no factor guard in the proof package's C"
    (tmp_path / "paper_agent1.c").write_text(text if strip else c)
    (tmp_path / "t.c").write_text(_FACTOR_C)
    big = "1e16f" if "float" in proof_package.name else "1e151"
    exe = tmp_path / "t"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-DBIG={big}", "-I", str(proof_package),
                    str(tmp_path / "t.c"), str(tmp_path / "paper_agent1.c"), "-lm", "-o", str(exe)], check=True)
    filt, status, u = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert filt == "0"
    assert (status, float(u) == 0) == (("0", False) if strip else ("3", True)), (status, u)
