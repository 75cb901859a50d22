"""The folder and the processes of one ``deploy-test`` run outlive nothing, however synth ends.

Ctrl-C and SIGTERM unwind synth (synth.cli), and its ``finally`` ends the processes and removes
the folder. SIGKILL (or a crash) ends synth before any clean-up, so each run also starts a
watchdog: a small process of the standard library only, in a session of its own, that holds the
read end of a pipe of which synth holds the only write end. synth writes the process group of
every process it starts into the pipe, and ``done`` once it has cleaned up itself. When the pipe
ends without ``done`` (the kernel closes synth's end however synth dies), the watchdog kills those
process groups and removes the folder. The node and plant programs also ask the kernel to kill
them when synth dies (``prctl(PR_SET_PDEATHSIG)``, templates/dds/node_common.c.j2). ``synth pil``
has one too, for its build folder and QEMU's process group (synth/pil/scratch.py).

Run as a script: ``python watchdog.py FOLDER`` (so it starts without importing synth).
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _watch(folder: str) -> int:
    groups: list[int] = []
    for line in sys.stdin:
        word = line.strip()
        if word == "done":
            return 0
        if word.isdigit():
            groups.append(int(word))
    for g in groups:                    # synth ended without cleaning up: do it for it
        try:
            os.killpg(g, signal.SIGKILL)
        except OSError:
            pass
    shutil.rmtree(folder, ignore_errors=True)
    return 0


class Watchdog:
    """synth's end of the pipe; :meth:`started` names a process group, :meth:`done` ends it."""

    def __init__(self, proc: subprocess.Popen | None) -> None:
        self.proc = proc

    def _say(self, word: str) -> None:
        if self.proc is None or self.proc.stdin is None:
            return
        try:
            self.proc.stdin.write(f"{word}\n".encode())
            self.proc.stdin.flush()
        except OSError:
            pass                        # the watchdog was killed: synth still cleans up itself

    def started(self, pgid: int) -> None:
        self._say(str(pgid))

    def done(self) -> None:
        self._say("done")
        if self.proc is not None:
            if self.proc.stdin is not None:
                try:
                    self.proc.stdin.close()
                except OSError:         # a failed write left bytes for a pipe already gone
                    pass
            try:
                self.proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def watch(folder: Path) -> Watchdog:
    """Start the watchdog of ``folder`` (removed if synth dies before :meth:`Watchdog.done`)."""
    try:
        proc: subprocess.Popen | None = subprocess.Popen(
            [sys.executable, "-S", "-P", str(Path(__file__).resolve()), str(folder)], stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    except OSError:
        proc = None                     # no watchdog: Ctrl-C and SIGTERM still clean up
    return Watchdog(proc)


@contextmanager
def run_folder(prefix: str) -> Iterator[tuple[Path, Watchdog]]:
    """A new folder in the temporary directory, removed at the end, with its watchdog."""
    folder = Path(tempfile.mkdtemp(prefix=prefix))
    dog = watch(folder)
    try:
        yield folder, dog
    finally:
        try:
            shutil.rmtree(folder, ignore_errors=True)
        finally:
            dog.done()


if __name__ == "__main__":
    # Not part of the run's process group: Ctrl-C in synth's terminal is synth's to handle.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sys.exit(_watch(sys.argv[1]))
