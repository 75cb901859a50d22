"""A run's figures, drawn in worker processes while the next case integrates (issue 25).

Drawing is most of a short run's cost (three PNGs a case, each 0.25 to 0.4 s of CPU on a loaded
machine, and matplotlib's import, 0.4 s a process); one after the other after the last case,
they doubled a 1 s run. Here each case's figures are handed to a
small process pool the moment its numbers are complete, so they are drawn beside the next
case's integration, and only the last case's remain when the numbers are done. The workers
return the PNG bytes; the caller writes them into the results' staging folder before its
rename (:func:`synth.simulate.results.write_results`), so the output stays atomic and the
bytes are those that an in-process drawing gives (the same figures code at the same dpi).

A worker that fails is one line (which figure, the error), never a hang: each result is waited
for under a generous deadline, and a worker that died is named as such. The workers ignore
Ctrl-C; the run's own interrupt closes the pool and ends them.
"""

from __future__ import annotations

import gc
import multiprocessing
import os
import signal
import sys
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from synth.errors import OutputError

# A figure that takes longer than this is a worker that hangs (one takes 0.5 to 3 s on 2 loaded cores).
DEADLINE = 300.0
# The longest first (measured: controller 0.35 s, filter 0.3 s, states 0.25 s), so that the last
# case's three end together when the workers are fewer than the figures.
KINDS = ("controller", "filter", "states")


def _worker_start(parent: int) -> None:
    """Ctrl-C is the parent's to handle (it closes the pool); a worker whose run was killed ends
    with it (Linux: the kernel sends it SIGKILL; synth.campaign.execute.die_with_parent does the
    same for a campaign's workers); matplotlib is imported now, while the first case integrates,
    not when its figures are due."""
    if sys.platform.startswith("linux"):
        import ctypes
        PR_SET_PDEATHSIG = 1
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    if os.getppid() != parent:          # the run died before the request was made
        os._exit(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)     # not the parent's handler (synth.interrupt)
    prepare()


def prepare() -> None:
    """What a worker does before its first figure: import matplotlib and load the fonts and the
    mathtext grammar (synth.simulate.figure_canvas.warm), then freeze what it holds out of the
    garbage collector, whose every collection would walk it again while the figures are drawn."""
    from synth.simulate.figure_canvas import warm
    warm()
    gc.freeze()


def draw_png(kind: str, case, names, paper: bool, marks, n: int) -> bytes:
    """One figure of one case, as the PNG bytes that :mod:`synth.simulate.figures` writes."""
    from synth.simulate import figures as f
    fig = (f.draw_filter(case, names, paper, marks) if kind == "filter"
           else f.draw_controller(case, names, paper, marks) if kind == "controller"
           else f.draw_states(case, names, n, paper, marks))
    return f.png_bytes(fig)


def usable() -> bool:
    """Whether this process may start the pool: a daemonic process (a multiprocessing.Pool's
    worker running a simulation) may have no children, so it draws its figures itself."""
    return not multiprocessing.current_process().daemon


def workers() -> int:
    """One worker per figure of a case, no more than the machine's processors less the one that
    the run itself takes; at least one. Each worker pays matplotlib's import and its first
    figures' fonts and label layouts on its own (0.4 s of CPU and more): on two cores, a second
    worker cost 0.8 s of CPU and, with no core free for it, no wall time was won."""
    return max(1, min(len(KINDS), (os.cpu_count() or 1) - 1))


def _failed(name: str, exc: BaseException) -> OutputError:
    first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return OutputError(f"the figure {name} could not be drawn: {type(exc).__name__}" + (f": {first}" if first else ""))


def _here(name: str, args: tuple) -> bytes:
    """One figure drawn in the run's own process (its worker had not started it)."""
    try:
        return draw_png(*args)
    except (KeyboardInterrupt, SystemExit):
        raise
    except Exception as exc:
        raise _failed(name, exc) from None


class FigurePool:
    """The figures of a run's cases, drawn in ``workers()`` processes; :meth:`collect` gives the
    PNG bytes by file name, :meth:`close` ends the workers (also on an error or interrupt)."""

    def __init__(self) -> None:
        # fork: a worker starts from this process' modules (NumPy, synth) in milliseconds, where a
        # fresh interpreter would import them again (a second of CPU each); spawn where fork does
        # not exist. A campaign spawns its workers because they run CasADi and the generated
        # library; a figure worker calls neither, and every worker is forked in warm(), before the
        # run starts a thread of its own (its progress bars).
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        self._pool = ProcessPoolExecutor(max_workers=workers(), mp_context=context,
                                         initializer=_worker_start, initargs=(os.getpid(),))
        self._due: dict[str, tuple[Future, tuple]] = {}
        self._started = False

    def warm(self) -> None:
        """Start the workers now (they import matplotlib while the first case integrates).

        The workers are forked here (the first submit forks them all), with every object of the
        run frozen out of the garbage collector: a worker's collections would otherwise walk the
        whole inherited heap (CasADi, SciPy, the law) again and again while it draws, 0.1 to
        0.2 s of its CPU. The run's own collections are as before once the fork is done."""
        if self._started:
            return
        self._started = True
        gc.freeze()
        try:
            self._pool.submit(int)
        finally:
            gc.unfreeze()

    def submit(self, case, names, paper: bool, marks) -> None:
        """Start drawing the three figures of ``case`` (a CaseResult)."""
        self.warm()
        n = case.trajectory["x"].shape[2]
        for kind in KINDS:
            args = (kind, case, names, paper, marks, n)
            self._due[f"{case.case}_{kind}.png"] = (self._pool.submit(draw_png, *args), args)

    def collect(self, deadline: float = DEADLINE) -> dict[str, bytes]:
        """Every figure submitted, by file name; the first failure raises one line.

        The figures no worker has started yet are drawn here, the last first: the run has
        nothing left to do but wait, and its core would idle while the workers drew them one
        after the other (same code, same bytes: a figure does not depend on where it is drawn)."""
        out: dict[str, bytes] = {}
        for name in reversed(list(self._due)):
            future, args = self._due[name]
            if future.cancel():
                out[name] = _here(name, args)
        for name, (future, _) in self._due.items():
            if name in out:
                continue
            try:
                out[name] = future.result(timeout=deadline)
            except BrokenProcessPool:
                raise OutputError(f"the figure {name} could not be drawn: its worker process died; "
                                        "run again, or with --no-figures") from None
            except TimeoutError:
                raise OutputError(f"the figure {name} was not drawn within {deadline:g} s; "
                                        "run again, or with --no-figures") from None
            except Exception as exc:     # the worker's own error, re-raised here
                raise _failed(name, exc) from None
        return {name: out[name] for name in self._due}

    def close(self) -> None:
        """End the workers: figures not yet started are dropped, a running one is waited for
        (under a second) so that no process outlives the run."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
