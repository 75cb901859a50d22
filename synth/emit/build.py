"""Compile generated packages: a compile check before anything is written, and ``make``.

The generated Makefile is the build; this module only runs it (or the compiler with the
same warning flags), and turns failures into :class:`~synth.errors.GenerationError`
with the compiler's own message.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

from synth.errors import GenerationError

LARGE_SOURCE = 256 * 1024      # bytes of C
WARNINGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wdouble-promotion")


def compiler() -> str | None:
    """The C compiler to use: $CC, else cc/gcc/clang from PATH, else None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


def check_compiles(folder: Path, source: str) -> bool:
    """Compile ``folder/source`` with the generated Makefile's warning flags into nothing.

    Returns False when no C compiler is installed (the check is then skipped); raises
    GenerationError with the compiler's output when the code does not compile clean.
    """
    cc = compiler()
    if cc is None:
        return False
    # -O2 also runs the warnings that need the optimiser, but gcc's register allocator takes
    # minutes on the single huge kernels of high orders (n = 8: about 2 MB of C); those are
    # checked at -O0, and the Makefile's -O2 build remains the full check.
    size = (Path(folder) / source).stat().st_size
    cmd = [cc, *WARNINGS, "-O2" if size < LARGE_SOURCE else "-O0", "-c", source, "-o", os.devnull]
    proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    if proc.returncode != 0:
        raise GenerationError(f"the generated C does not compile ({' '.join(cmd)}):\n"
                              + proc.stderr.strip()[-4000:])
    return True


def make(folder: str | Path, target: str = "shared", *, extra: tuple[str, ...] = ()) -> str:
    """Run ``make <target>`` in a generated folder; return make's output."""
    if shutil.which("make") is None:
        raise GenerationError(f"`make` is not installed; cannot build {folder}")
    proc = subprocess.run(["make", "-C", str(folder), target, *extra], capture_output=True, text=True)
    if proc.returncode != 0:
        raise GenerationError(f"`make -C {folder} {target}` failed:\n{(proc.stdout + proc.stderr).strip()[-4000:]}")
    return proc.stdout
