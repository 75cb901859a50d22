"""The ``synth`` console script. It lives outside the synth package so that it can take
Ctrl-C before the package's heavy imports (CasADi, NumPy, SymPy) start: an interrupt at
any moment then exits 130 with one line instead of a traceback.

SIGINT is claimed by this module's first statement, before anything else of synth's runs.
A background job of a shell script inherits SIGINT *ignored*, and while that disposition
stands the kernel discards the signal: the run went on and wrote its results. From the first
statement on, a SIGINT is noted (raising there would print a traceback of the console script's
import) and :func:`main` exits 130 with nothing written. A SIGINT sent while the interpreter
itself starts (tens of milliseconds, before any Python code of the script runs) is beyond any
Python program: ignored, it is lost; not ignored, CPython's own handling ends the process.

SIGINT is blocked while the command's modules are imported, and delivered right after:
an interrupt inside a C extension's initialisation would otherwise surface as an
ImportError with a page of advice (NumPy does this), not as a KeyboardInterrupt."""

import signal


class _Early:
    """Whether a SIGINT arrived before :func:`main` took over."""
    seen = False


def _early(signum, frame):
    # Raising here would put a traceback of the console script's own import on the screen.
    _Early.seen = True


signal.signal(signal.SIGINT, _early)

import importlib  # noqa: E402
import sys  # noqa: E402

# What each command imports, C extensions included (the modules its handler in synth.cli
# imports, and those that import C extensions lazily).
_MODULES = {
    "generate": ("synth.emit",),
    "report": ("synth.analysis",),
    "eval": ("synth.evaluate",),
    "simulate": ("synth.simulate", "synth.simulate.figures", "matplotlib"),
    "bounds": ("synth.analysis",),
    "tune": ("synth.tune", "synth.simulate", "optuna", "matplotlib"),
}


def _interrupted(signum, frame):
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # a second Ctrl-C must not cut the clean-up short
    raise KeyboardInterrupt


def _command(argv):
    return argv[0] if argv and argv[0] in _MODULES else "generate"


def _modules(argv):
    """The modules to import up front: a simulate without figures draws none, so it imports no
    matplotlib (0.3 s of a short run)."""
    command = _command(argv)
    if command == "simulate" and "--no-figures" in argv:
        return ("synth.simulate",)
    return _MODULES[command]


def main() -> int:
    try:
        signal.signal(signal.SIGINT, _interrupted)
        if _Early.seen:                 # after the line above: a later SIGINT raises by itself
            raise KeyboardInterrupt
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        try:
            from synth.cli import main as cli_main
            if not any(a in ("-h", "--help", "--version") for a in sys.argv[1:]):
                for name in _modules(sys.argv[1:]):
                    importlib.import_module(name)
        finally:
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})   # a pending Ctrl-C lands here
        status = cli_main()
    except KeyboardInterrupt:
        status = 130
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        sys.stderr.write("synth: interrupted\n")
    # From here to the exit of the interpreter nothing is left to interrupt.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return status
