"""Compile generated packages: a compile check before anything is written, and ``make``.

The generated Makefile is the build; this module only runs it (or the compiler with the
same warning flags), and turns failures into :class:`~synth.errors.GenerationError`
with the compiler's own message.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from synth.errors import GenerationError

LARGE_SOURCE = 256 * 1024      # bytes of C
# Compilers the check runs at once by default: one per CPU, but no more than this, so that the
# check's memory stays bounded on a many-core machine (a high order's file takes gcc ~200 MB).
MAX_CHECK_JOBS = 4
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
    cmd = _check_command(cc, Path(folder), source)
    proc = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    if proc.returncode != 0:
        raise GenerationError(f"the generated C does not compile ({' '.join(cmd)}):\n"
                              + proc.stderr.strip()[-4000:])
    return True


def check_all_compile(folder: Path, sources: Iterable[str], jobs: int | None = None) -> bool:
    """:func:`check_compiles` for every file of ``sources``, ``jobs`` compilers at a time
    (default: one per CPU, at most :data:`MAX_CHECK_JOBS`). The first failure in the order of
    ``sources`` is raised, so the message does not depend on which compiler finished first."""
    sources = list(sources)
    if compiler() is None:
        return False
    jobs = max(1, min(jobs or min(os.cpu_count() or 1, MAX_CHECK_JOBS), len(sources) or 1))
    with ThreadPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(check_compiles, Path(folder), s) for s in sources]
        for future in futures:          # in order; a failure propagates once all are done
            future.result()
    return True


def _check_command(cc: str, folder: Path, source: str) -> list[str]:
    # -O2 also runs the warnings that need the optimiser. A large file (the pieces of the high
    # orders' kernels, about 1.3 MB of C each) is checked at -O0, and, where the compiler has
    # it, with -flto: that stops after the GIMPLE passes, which issue every warning -O0 gives
    # (unused functions, uninitialised reads), and skips the register allocation and assembly
    # that were three quarters of gcc's time (n = 8: 4.0 s -> 1.0 s per file). -fsyntax-only
    # would be faster still but misses those two warnings. The Makefile's -O2 build remains
    # the full check.
    if (folder / source).stat().st_size < LARGE_SOURCE:
        return [cc, *WARNINGS, "-O2", "-c", source, "-o", os.devnull]
    return [cc, *WARNINGS, "-O0", *(("-flto",) if _has_flto(cc) else ()), "-c", source, "-o", os.devnull]


@functools.cache
def _has_flto(cc: str) -> bool:
    """Whether ``cc`` takes -flto (gcc and clang do): asked once per compiler."""
    try:
        proc = subprocess.run([cc, "-flto", "-x", "c", "-c", "-", "-o", os.devnull], input="int synth_probe;\n",
                              capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return proc.returncode == 0


def make(folder: str | Path, target: str = "shared", *, extra: tuple[str, ...] = ()) -> str:
    """Run ``make <target>`` in a generated folder; return make's output."""
    if shutil.which("make") is None:
        raise GenerationError(f"`make` is not installed; cannot build {folder}")
    proc = subprocess.run(["make", "-C", str(folder), target, *extra], capture_output=True, text=True)
    if proc.returncode != 0:
        raise GenerationError(f"`make -C {folder} {target}` failed:\n{(proc.stdout + proc.stderr).strip()[-4000:]}")
    return proc.stdout
