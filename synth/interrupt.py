"""Ctrl-C for the command line: the first one ends the command as an interrupt, wherever it lands.

:func:`synth.cli.main` installs :func:`handler` for SIGINT and :func:`unraisable` as
``sys.unraisablehook`` while a command runs, and takes any exception for which
:func:`caused_by_interrupt` holds as the interrupt (exit 130, one line). Three places need care,
each seen under load: a KeyboardInterrupt raised inside CasADi's SWIG glue is dropped or turned
into a SystemError; one raised in a weakref callback of the import machinery is printed as
"Exception ignored" and lost.
"""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path


class Interrupt:
    """Whether this process has seen its first Ctrl-C: set by the handler, so that an interrupt
    that surfaced in another form still ends the command as an interrupt."""
    seen = False
    signum: int = signal.SIGINT         # the signal that ended it: SIGINT, or SIGTERM (same handling)
    deferred: int | None = None         # the signal whose re-delivery (as SIGINT) is pending


class _Later:
    """A thread that raises SIGINT again a moment after it is asked to: a handler that must not
    raise where it was called only sets the event (no thread is started inside a handler: under
    load that start alone can outlast the delay, and the signal then lands inside the handler)."""
    wake = threading.Event()
    thread: threading.Thread | None = None


def _later_loop() -> None:
    while True:
        _Later.wake.wait()
        _Later.wake.clear()
        time.sleep(0.002)
        signal.raise_signal(signal.SIGINT)


def arm() -> None:
    """Start the re-delivery thread (once per process), before any handler may need it."""
    if _Later.thread is None:
        _Later.thread = threading.Thread(target=_later_loop, name="synth-ctrl-c", daemon=True)
        _Later.thread.start()


def _in_casadi(frame) -> bool:
    mod = sys.modules.get("casadi")
    where = getattr(mod, "__file__", None)
    if not where or frame is None:
        return False
    return bool(frame.f_code.co_filename.startswith(str(Path(where).parent)))


def handler(signum, frame) -> None:
    """The SIGINT (and SIGTERM) handler: raise KeyboardInterrupt once, in ordinary code; ignore later ones."""
    # CasADi's SWIG glue calls back into Python (DM_from_array, DM.__array__) while it converts
    # arguments, and drops or mangles an exception raised there: measured, 1 in 10 Ctrl-Cs during
    # a sampled run was lost and the run went on to its end. Raise it once control is back in
    # ordinary code, from another thread (a signal raised here would land here again).
    if _in_casadi(frame):
        if Interrupt.deferred is None:
            Interrupt.deferred = signum     # re-delivered as SIGINT: remember what it was
        _Later.wake.set()
        return
    # The first Ctrl-C unwinds (the writers' clean-up removes their temporary files); any
    # further one is ignored so that the clean-up cannot itself be cut short.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if signal.getsignal(signal.SIGTERM) is handler:
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if not Interrupt.seen:
        Interrupt.signum = Interrupt.deferred if Interrupt.deferred is not None else signum
    Interrupt.seen = True
    raise KeyboardInterrupt


def unraisable(hook: Callable, event) -> None:
    """``sys.unraisablehook`` while a command runs; ``hook`` is the one it replaced."""
    # A KeyboardInterrupt raised where Python cannot propagate it (a weakref callback of the
    # import machinery) would be printed as "Exception ignored" and lost: deliver it again, so
    # that the main thread unwinds from ordinary code.
    # From another thread, a moment later: a signal raised here would be handled inside this
    # hook, and lost in the same way.
    if isinstance(event.exc_value, KeyboardInterrupt):
        if threading.current_thread() is threading.main_thread():    # signal.signal: main thread only
            signal.signal(signal.SIGINT, handler)
        _Later.wake.set()
        return
    hook(event)


def caused_by_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` is the interrupt, or came from it, or follows one this process saw."""
    # A C extension interrupted mid-call may turn the KeyboardInterrupt into another error
    # ("SystemError: ... returned a result with an exception set", CasADi's DM conversion does).
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return Interrupt.seen
