"""The ``synth`` console script. It lives outside the synth package so that it can take
Ctrl-C before the package's heavy imports (CasADi, NumPy, SymPy) start: an interrupt at
any moment then exits 130 with one line instead of a traceback."""

import signal
import sys


def _interrupted(signum, frame):
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # a second Ctrl-C must not cut the clean-up short
    raise KeyboardInterrupt


def main() -> int:
    signal.signal(signal.SIGINT, _interrupted)
    try:
        from synth.cli import main as cli_main
        status = cli_main()
    except KeyboardInterrupt:
        status = 130
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        sys.stderr.write("synth: interrupted\n")
    # From here to the exit of the interpreter nothing is left to interrupt.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    return status
