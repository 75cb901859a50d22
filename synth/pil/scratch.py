"""The build folder of one ``synth pil`` run, in the temporary directory, and the clean-up of the
folders that killed runs left there.

A run that ends normally (or by Ctrl-C or SIGTERM, which synth.cli unwinds) removes its folder.
SIGKILL ends the process before any clean-up, and the folder (about 200 KB of sources, objects and
the ELF) stayed, with QEMU. So each run has a watchdog (synth/watchdog.py): when synth dies without
cleaning up, it kills QEMU's process group and removes the folder at once. Should the watchdog die
too (SIGKILL of every process of the session), a second net: each folder carries a lock file that
its run holds with ``flock`` for as long as it lives (the kernel releases the lock when the process
ends, however it ends), and the next run removes every folder whose lock it can take. A folder
without the lock file (another program's, or one a run has only just made) or held by a live run is
never touched, nor one of another user.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from synth.watchdog import Watchdog, watch

PREFIX = "synth-pil-"
LOCK = ".synth-pil-lock"
_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)


def clean_stale(base: Path | None = None) -> list[Path]:
    """Remove the folders of ended runs from ``base`` (the temporary directory); the folders
    removed, for the tests. Never raises for a folder it cannot inspect or remove."""
    base = Path(tempfile.gettempdir() if base is None else base)
    removed: list[Path] = []
    try:
        entries = [e for e in os.scandir(base) if e.name.startswith(PREFIX)]
    except OSError:
        return removed
    for entry in entries:
        try:
            st = entry.stat(follow_symlinks=False)
            if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid():
                continue
            fd = os.open(os.path.join(entry.path, LOCK), os.O_RDWR | _NOFOLLOW)
        except OSError:
            continue                         # gone, not ours, or no lock file: not a run's folder
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            continue                         # its run is alive
        try:
            # Holding the lock: no run owns this folder, and another cleaner waits or skips it.
            shutil.rmtree(entry.path, ignore_errors=True)
            if not os.path.lexists(entry.path):
                removed.append(Path(entry.path))
        finally:
            os.close(fd)
    return removed


@contextmanager
def build_folder() -> Iterator[tuple[Path, Watchdog]]:
    """A new empty folder for this run's build, locked while the run lives and removed after it
    (by its watchdog if synth is killed: name QEMU's process group to it); the folders of killed
    runs whose watchdog died too are removed first."""
    clean_stale()
    folder = Path(tempfile.mkdtemp(prefix=PREFIX))
    try:
        # The lock is taken under another name and then renamed into place, so that a cleaner
        # never finds the lock file before it is held.
        pending = folder / ".synth-pil-lock-pending"
        fd = os.open(pending, os.O_RDWR | os.O_CREAT | os.O_EXCL | _NOFOLLOW, 0o600)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        raise
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        os.rename(pending, folder / LOCK)
        dog = watch(folder)
    except BaseException:
        shutil.rmtree(folder, ignore_errors=True)
        os.close(fd)
        raise
    try:
        yield folder, dog
    finally:
        try:
            shutil.rmtree(folder, ignore_errors=True)
            os.close(fd)
        finally:
            dog.done()
