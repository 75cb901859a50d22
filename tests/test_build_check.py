"""The compile check that guards every write of a package (synth.emit.build).

Large files (the pieces of the high orders' kernels) are checked at -O0, with -flto where the
compiler takes it, and all files in parallel: the check must still refuse what the Makefile's
warning flags refuse, and name the same file whichever compiler finishes first.
"""

from __future__ import annotations

import shutil

import pytest

from synth.emit import build
from synth.errors import GenerationError

pytestmark = pytest.mark.skipif(build.compiler() is None, reason="no C compiler")

CLEAN_FUNCTION = "int f{k}(const double* x, double* y) {{ y[0] = x[0] * {k}.0 + x[1]; return 0; }}\n"


def _large(body: str) -> str:
    """``body`` padded with clean functions past build.LARGE_SOURCE."""
    pad, k = [], 0
    while sum(map(len, pad)) < build.LARGE_SOURCE:
        pad.append(CLEAN_FUNCTION.format(k=k))
        k += 1
    return "".join(pad) + body


def test_a_large_clean_file_passes_at_the_cheap_level(tmp_path):
    (tmp_path / "big.c").write_text(_large(""))
    cmd = build._check_command(build.compiler(), tmp_path, "big.c")
    assert "-O0" in cmd and "-O2" not in cmd
    assert build.check_compiles(tmp_path, "big.c")


@pytest.mark.parametrize("defect, warning", [
    # both are issued after parsing: -fsyntax-only would let them through
    ("static double unused_helper(double x) { return x * x; }\n", "unused"),
    ("int g(void) { int a; return a; }\n", "uninitialized"),
    ("int h(void) { return 1.0f * 2.0 > 0; }\n", "double-promotion"),
])
def test_a_large_file_is_checked_with_every_warning(tmp_path, defect, warning):
    (tmp_path / "big.c").write_text(_large(defect))
    with pytest.raises(GenerationError, match=rf"does not compile(.|\n)*{warning}"):
        build.check_compiles(tmp_path, "big.c")


def test_parallel_check_names_the_first_bad_file_in_order(tmp_path):
    (tmp_path / "a.c").write_text("int a(void) { return 0; }\n")
    (tmp_path / "b.c").write_text(_large("int b(void) { int u; return 0; }\n"))    # slow to check
    (tmp_path / "c.c").write_text("int c(void) { int v; return 0; }\n")
    assert build.check_all_compile(tmp_path, ["a.c"], jobs=2)
    for _ in range(3):
        with pytest.raises(GenerationError, match=r"-c b\.c .*\n(.|\n)*unused variable .u."):
            build.check_all_compile(tmp_path, ["a.c", "b.c", "c.c"], jobs=3)


def test_no_compiler_skips_the_check(tmp_path, monkeypatch):
    monkeypatch.setattr(build, "compiler", lambda: None)
    assert build.check_all_compile(tmp_path, ["missing.c"]) is False


def test_flto_probe_refuses_a_compiler_without_it():
    false = shutil.which("false")
    assert false is not None and build._has_flto(false) is False
