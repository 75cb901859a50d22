"""The continuous-time loop of one case, by the integrator the options name.

``method="auto"`` (the default) runs SUNDIALS' CVODE in the compiled loop
(:mod:`synth.simulate.cvode_c`) wherever it can: the generated C in double precision, no
reference input computed in Python, SUNDIALS installed. Elsewhere Radau runs the case, the
reference integrator, stepped from Python over the same C. Both check every accepted step and
word failures with the same functions (:mod:`synth.simulate.integrator`), so that a case fails
with the same kind, agent and signal whichever ran it; where CVODE's step size collapses, the
default runs the case again under Radau, whose verdict stands, and so it does where CVODE
reaches the step limit (its steps are shorter: at rtol 1e-8 it takes 3 to 7 times Radau's, so a
``max_steps`` set for Radau stopped campaign samples that Radau finishes). Without SUNDIALS the default says so once
per run and goes on with Radau (so does a loop that does not build or load, with its reason): a
fresh machine needs gcc and make only.

Each integrator runs at its own default tolerances unless the options give them
(:meth:`synth.simulate.options.SimulationOptions.tolerances`).
"""

from __future__ import annotations

from collections.abc import Callable

from synth.errors import GenerationError
from synth.simulate.casadi_integrator import integrate_casadi
from synth.simulate.closed_loop import ClosedLoop
from synth.simulate.cvode_c import SundialsMissing, sundials_installed, unsupported
from synth.simulate.cvode_integrator import compiled_loop, integrate_cvode
from synth.simulate.integrator import integrate
from synth.simulate.options import AUTO, CASADI_METHODS, COMPILED_METHODS, SimulationOptions
from synth.simulate.records import Run
from synth.simulate.rhs import make_rhs

COLLAPSE = "step size collapse"
STEP_LIMIT = "step limit"
# The verdicts that depend on the integrator, not on the closed loop: under the default, Radau's stand.
RADAU_DECIDES = (COLLAPSE, STEP_LIMIT)
MISSING_NOTE = ("SUNDIALS' CVODE is not installed (Debian: apt-get install libsundials-dev), so Radau "
                "integrates the continuous loop, at several times the CPU; --integrator radau says so "
                "without this warning")


def _unsaid(_note: str) -> None:
    """Where a warning is dropped on purpose (see ContinuousRuns.run)."""


def default_integrator() -> str:
    """What the default runs a continuous-time case of the generated C with on this machine:
    "CVODE" where SUNDIALS is installed, else "Radau" (a campaign's workers must agree with its
    client: synth.campaign.task.load_design)."""
    return "CVODE" if sundials_installed() else "Radau"


class ContinuousRuns:
    """The integrator of each case of one run; remembers that SUNDIALS is missing (one warning)."""

    def __init__(self, options: SimulationOptions, warn: Callable[[str], None]) -> None:
        self.o, self.warn = options, warn
        self.no_loop = False

    def run(self, cl: ClosedLoop, law, be, names, T: float, grid, cname: str) -> Run:
        o = self.o
        if o.method in CASADI_METHODS:
            rtol, atol = o.tolerances(o.method)
            return integrate_casadi(cl, names, T, grid, rtol=rtol, atol=atol, method=o.method,
                                    max_steps=o.max_steps)
        if (o.method == AUTO or o.method in COMPILED_METHODS) and not self.no_loop:
            loop = self._loop(cl, law, be, cname)
            if loop is not None:
                rtol, atol = o.tolerances(COMPILED_METHODS[0])
                # Under the default, CVODE's projection of the step limit is not said: that limit is
                # Radau's to reach (below), and Radau says its own.
                run = integrate_cvode(loop, names, T, grid, rtol=rtol, atol=atol, desc=cname,
                                      max_steps=o.max_steps,
                                      warn=o.on_warning if o.method != AUTO else _unsaid)
                # A collapsed step and the step limit are the verdicts that depend on the integrator
                # (CVODE at rtol 1e-9 collapsed near the paper's Nussbaum spike where Radau held): the
                # default lets Radau decide them. The other failures are a state's, a funnel's or the law's.
                if o.method != AUTO or run.failure is None or run.failure.kind not in RADAU_DECIDES:
                    return run
                # No warning: the case's line names the integrator that decided it (Radau), and a
                # compare or a campaign would print one for every such case.
            if o.method in COMPILED_METHODS:
                self.warn(f"{cname}: the compiled loop (--integrator cvode) cannot run this case "
                          f"({unsupported(be) or 'no network call'}); Radau runs it")
        method = "Radau" if o.method == AUTO or o.method in COMPILED_METHODS else o.method
        rtol, atol = o.tolerances(method)
        return integrate(cl, make_rhs(cl, law, be), names, T, grid, rtol=rtol, atol=atol, method=method,
                         quiet=o.quiet, desc=cname, max_steps=o.max_steps, warn=o.on_warning)

    def _loop(self, cl: ClosedLoop, law, be, case: str):
        try:
            return compiled_loop(cl, law, be, case)
        except GenerationError as exc:
            if self.o.method != AUTO:       # asked for by name: the refusal names the package
                raise
            # The default never fails for want of the compiled loop: Radau runs, and says why once.
            self.no_loop = True
            first = (str(exc).splitlines() or [type(exc).__name__])[0]
            self.warn(MISSING_NOTE if isinstance(exc, SundialsMissing) else
                      f"the compiled loop does not build here ({first}), so Radau integrates the continuous "
                      "loop; --integrator radau says so without this warning")
            return None
