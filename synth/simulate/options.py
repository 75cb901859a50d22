"""The options of one simulation run, validated once, before any derivation or integration."""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from synth.compose import check, require
from synth.errors import SpecError
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.results import check_out
from synth.spec.model import MIN_HORIZON, Design
from synth.spec.records import MAX_MAGNITUDE

# scipy's solvers by name (scipy.integrate's classes, imported by the integrator when a run uses one:
# 0.7 s that a run on another integrator does not pay).
METHODS = ("Radau", "BDF", "LSODA")
# CasADi's SUNDIALS integrators: the whole horizon in C, on the CasADi law (synth.simulate.casadi_integrator)
CASADI_METHODS = ("CVODES", "IDAS")
# SUNDIALS' CVODE in a compiled loop over the generated C (synth.simulate.cvode_c)
COMPILED_METHODS = ("CVODE",)
# The default: CVODE's compiled loop where it can run the case and SUNDIALS is installed, else Radau.
AUTO = "auto"
# Tolerances when none is given, by the integrator that runs. CVODE's are tighter: its steps cost
# a fiftieth of Radau's, and at rtol 1e-8 its peak |u| and worst ratios are nearer a converged run
# (Radau at rtol 1e-9) than Radau's at 1e-6 on every held case of the example specs
# (docs/simulation-speed.md), where CVODE at 1e-6 is farther (BDF of order at most 5).
DEFAULT_TOLERANCES = {"CVODE": (1e-8, 1e-10)}
SCIPY_TOLERANCES = (1e-6, 1e-8)
BACKENDS = ("c", "casadi")
# Caps that turn a would-be hang into a refusal up front or a clean failure (issue 7).
MAX_STEPS = 50_000         # accepted solver steps per case (the paper's 20 s take 1435)
MAX_SAMPLES = 2_000_000    # controller samples per case (20 s at Ts = 1e-5)
MAX_PLANT_SUBSTEPS = 20_000_000   # RK4 substeps of the plants per case in sampled mode
MAX_GRID = 1_000_000       # output grid points
SUBSTEP = 1e-4          # the plants' RK4 substep between samples is at most this long (s)
_CHUNK = 1000           # substeps folded into one CasADi call; longer samples repeat the call


def chunks(Ts: float) -> tuple[int, int]:
    """(substeps per CasADi call, calls) for one sample: at least ceil(Ts/SUBSTEP) substeps
    in equal calls of at most _CHUNK."""
    m = max(1, math.ceil(Ts / SUBSTEP - 1e-9))
    reps = -(-m // _CHUNK)
    return -(-m // reps), reps


def substeps(Ts: float) -> int:
    """How many RK4 substeps the plants take over one sample of period ``Ts``."""
    chunk, reps = chunks(Ts)
    return chunk * reps


def check_method(method: str) -> None:
    if method != AUTO and method not in METHODS and method not in CASADI_METHODS and method not in COMPILED_METHODS:
        raise SpecError(f"unknown method {method!r}; use one of "
                        f"{', '.join([AUTO, *METHODS, *CASADI_METHODS, *COMPILED_METHODS])}",
                        field="method")


def check_backend(name: str | LawBackend) -> None:
    if isinstance(name, str) and name not in BACKENDS:
        raise SpecError(f"unknown backend {name!r}; use one of {', '.join(BACKENDS)}", field="--backend")


def check_sample_period(Ts: float) -> None:
    """Ts must be a positive, finite number of seconds (the controllers' period)."""
    if not (math.isfinite(Ts) and Ts > 0):
        raise SpecError(f"the sample period must be a positive number of seconds, not {Ts!r}",
                        field="--sample-period")


def check_horizon(T: float, field: str) -> None:
    """A horizon the output grid (T/2000) and the solver can work with."""
    if not (math.isfinite(T) and T >= MIN_HORIZON):
        raise SpecError(f"the horizon must be at least {MIN_HORIZON:g} s, not {T!r}", field=field)
    # The spec's own simulation.horizon is capped there; --horizon 1e300 ran 60 s to the step limit.
    if T > MAX_MAGNITUDE:
        raise SpecError(f"the horizon must be at most {MAX_MAGNITUDE:g} s (as in a spec), not {T!r}", field=field)


def sample_count(Ts: float, T: float) -> int:
    """The samples of a sampled run over the horizon T: the whole periods that fit in it, so
    that the run never passes T (a horizon of 0.05 s at Ts = 3.7 ms is 13 samples, 0.0481 s).
    The relative 1e-9 keeps an exact multiple whose quotient rounds just below an integer."""
    return int(math.floor(T / Ts * (1 + 1e-9)))


def check_sampling(Ts: float, T: float) -> None:
    """Ts <= horizon, and the samples, the plants' substeps and the output grid within their
    caps: each would otherwise be a loop of unbounded length (Ts = 1e-300 is 1e301 samples)."""
    if Ts > T:
        raise SpecError(f"the sample period {Ts:g} s is longer than the horizon {T:g} s; use a period "
                        f"of at most the horizon", field="--sample-period")
    samples = T / Ts
    if samples > MAX_SAMPLES:
        raise SpecError(f"{samples:.3g} samples of {Ts:g} s over {T:g} s exceed the cap of {MAX_SAMPLES}; "
                        f"use a period of at least {T / MAX_SAMPLES:.3g} s or a shorter horizon",
                        field="--sample-period")
    total = sample_count(Ts, T) * substeps(Ts)
    if total > MAX_PLANT_SUBSTEPS:
        raise SpecError(f"the plants would take {total:.3g} RK4 substeps (of at most {SUBSTEP:g} s) over "
                        f"{T:g} s, beyond the cap of {MAX_PLANT_SUBSTEPS}; shorten the horizon to at most "
                        f"{MAX_PLANT_SUBSTEPS * SUBSTEP:g} s", field="--sample-period")


def check_mcap(out: Path | None, field: str = "--out") -> None:
    """``mcap``: the mcap package is installed, and there is a folder to write the file into."""
    from synth.mcap_log import require_mcap
    require_mcap()
    if out is None:
        raise SpecError("--mcap writes <case>.mcap into the results folder; give one", field=field)


def check_grid(T: float, dt: float) -> None:
    if not (math.isfinite(dt) and 0 < dt <= T and T / dt <= MAX_GRID):
        raise SpecError(f"the output step must be in (0, horizon] with at most {MAX_GRID} points, not {dt!r}",
                        field="dt_out")


# SciPy's implicit solvers raise a smaller rtol to 100 eps with a UserWarning on the console
# (measured: --rtol 1e-300 ran at 2.2e-14 and printed two lines of SciPy's source); an rtol of 1
# or more asks for no accuracy at all.
RTOL_MIN = 100 * sys.float_info.epsilon


def check_tolerances(rtol: float, atol: float) -> None:
    for name, v in (("--rtol", rtol), ("--atol", atol)):
        if not (math.isfinite(v) and v > 0):
            raise SpecError(f"the solver tolerance must be a positive number, not {v!r}", field=name)
    if not RTOL_MIN <= rtol < 1:
        raise SpecError(f"the relative tolerance must be at least {RTOL_MIN:.3g} (100 times the machine epsilon) "
                        f"and below 1, not {rtol!r}", field="--rtol")


@dataclass(frozen=True)
class SimulationOptions:
    """How to run the closed loop; every field is checked when the options are made.

    Attributes
    ----------
    case : str
        A case of the spec's ``simulation.cases``, or ``"all"``.
    out : Path, optional
        Where to write the results (NPZ, CSV, figures, summary.json); None: nowhere.
    rtol, atol : float, optional
        The implicit solver's tolerances; None (the default): 1e-8 and 1e-10 for CVODE, 1e-6
        and 1e-8 for the others (:meth:`tolerances`).
    quiet : bool
        No progress bar.
    backend : str or LawBackend
        ``"c"`` (the generated C, the default), ``"casadi"`` or a backend object.
    sample_period : float, optional
        Run the controllers through the generated ``step()`` at this period, u held.
    method : {"auto", "CVODE", "Radau", "BDF", "LSODA", "CVODES", "IDAS"}
        The solver of the continuous-time loop. ``"auto"`` (the default): CVODE where it can run
        the case, else Radau. ``"CVODE"``: SUNDIALS' CVODE in a compiled loop over the generated
        C (every step checked, the law that ships). scipy's (every step checked, the law from
        the backend, stepped from Python), or CasADi's CVODES or IDAS (all in C, the CasADi law,
        checks on the output grid; backend "casadi" only).
    horizon : float, optional
        Overrides the spec's ``simulation.horizon``.
    dt_out : float, optional
        The output grid's spacing (default horizon / 2000).
    figures : bool
        Draw the figures when writing results.
    backend_options : mapping
        Passed to the backend (for the C: ``package``, ``precision``).
    max_steps : int
        The implicit solver's step cap per case; past it the run stops with a "step limit"
        failure instead of running for hours.
    on_warning : callable, optional
        ``on_warning(message)`` for a warning during the run (a horizon that cannot finish
        within ``max_steps``); default: Python's ``warnings.warn``.
    measurement_noise : callable, optional
        ``noise(t, x) -> x_measured`` (x is N x n): what the controllers read of the plants'
        states at each sample; sampled mode only, where x is sampled (campaigns use it).
    sampled_loop : {"compiled", "python"}
        Sampled mode's loop: compiled C (the default, for the generated C without noise) or the
        Python reference loop.
    progress : callable, optional
        ``progress(t)``: the simulated time reached, after every block of samples (compiled loop).
    network : str, Path, mapping or NetworkModel, optional
        The communication model (:mod:`synth.network.model`): a YAML file (``--network``), a
        mapping, or a parsed model; it replaces the spec's ``simulation.network``. Sampled
        mode only.
    mcap : bool
        Also write each case's record as ``<case>.mcap`` into ``out`` (:mod:`synth.mcap_log`;
        needs the optional mcap package and an ``out``).
    """
    case: str = "all"
    out: Path | None = None
    rtol: float | None = None
    atol: float | None = None
    quiet: bool = False
    backend: str | LawBackend = "c"
    sample_period: float | None = None
    method: str = AUTO
    horizon: float | None = None
    dt_out: float | None = None
    figures: bool = True
    backend_options: Mapping[str, Any] = field(default_factory=dict)
    max_steps: int = MAX_STEPS
    measurement_noise: Callable[[float, Any], Any] | None = None
    sampled_loop: str = "compiled"
    progress: Callable[[float], None] | None = None
    on_warning: Callable[[str], None] | None = None
    network: Any = None
    mcap: bool = False

    def __post_init__(self) -> None:
        check_tolerances(*self.tolerances("Radau"))
        if self.sample_period is not None:
            check_sample_period(self.sample_period)
        check_method(self.method)
        check_backend(self.backend)
        if self.sampled_loop not in ("compiled", "python"):
            raise SpecError(f"unknown sampled loop {self.sampled_loop!r}; use compiled or python",
                            field="sampled_loop")
        if self.method in CASADI_METHODS and (self.backend != "casadi" or self.sample_period is not None):
            raise SpecError(f"{self.method} integrates the CasADi closed loop in C: it needs backend='casadi' "
                            "and no sample period (the scipy methods, e.g. Radau, call the generated C)",
                            field="method")
        if self.method in COMPILED_METHODS and self.sample_period is not None:
            # The sampled loop steps the plants by its own fixed-step method: the choice would be ignored.
            raise SpecError(f"{self.method} (--integrator cvode) integrates the continuous loop; a sampled run "
                            "steps the plants with its own fixed-step method: drop --integrator or "
                            "--sample-period", field="method")
        if isinstance(self.max_steps, bool) or not isinstance(self.max_steps, int) or self.max_steps < 1:
            raise SpecError(f"max_steps must be a positive integer, not {self.max_steps!r}", field="--max-steps")
        # Before the spec is read (synth.compose's table again, with the spec, in check_design).
        if self.measurement_noise is not None and self.sample_period is None:
            check("simulate", ["noise"])
        if self.network is not None and self.sample_period is None:
            check("simulate", ["network"], fields={"network": "--network"})
        if self.horizon is not None:
            check_horizon(float(self.horizon), "horizon")
        if self.mcap:
            check_mcap(self.out)
        if self.out is not None:
            object.__setattr__(self, "out", Path(self.out))
            check_out(self.out)

    def tolerances(self, method: str) -> tuple[float, float]:
        """(rtol, atol) for a run by ``method``: those given, else that integrator's defaults."""
        rtol, atol = DEFAULT_TOLERANCES.get(method, SCIPY_TOLERANCES)
        return (rtol if self.rtol is None else self.rtol), (atol if self.atol is None else self.atol)

    def horizon_of(self, design: Design) -> float:
        """The simulated time: ``horizon`` or the spec's ``simulation.horizon``."""
        assert design.simulation is not None
        return float(self.horizon if self.horizon is not None else design.simulation.horizon)

    def cases_of(self, design: Design) -> list[str]:
        """The case names to run: ``case``, or every case of the spec for ``"all"``."""
        assert design.simulation is not None
        names = [c.name for c in design.simulation.cases]
        if self.case == "all":
            return names
        if self.case not in names:
            raise SpecError(f"no simulation case {self.case!r}; the spec has {', '.join(names)}",
                            path=design.source, field="--case")
        return [self.case]

    def check_design(self, design: Design, *, command: str | None = None, precision: str = "double",
                     mcap: bool | None = None) -> None:
        """The checks that need the spec (its horizon, and what composes with the command that
        runs it: :mod:`synth.compose`, default ``simulate`` or ``simulate-sampled``), still
        before any derivation."""
        if design.simulation is None:
            raise SpecError("the spec has no 'simulation:' section; add true theta, g and initial "
                            "conditions to simulate it", path=design.source, field="simulation")
        self.cases_of(design)
        T = self.horizon_of(design)
        check_horizon(T, "simulation.horizon")
        check_grid(T, float(self.dt_out if self.dt_out is not None else T / 2000))
        if self.sample_period is not None:
            check_sampling(float(self.sample_period), T)
            net = self.network_of(design)
            if net is not None:
                Ts = float(self.sample_period)
                net.check_periods(Ts, tuple(a.name for a in design.agents), design.source,
                                  "--network" if self.network is not None else "simulation.network",
                                  t_end=sample_count(Ts, T) * Ts)
        self._compose(design, command, precision, self.mcap if mcap is None else mcap)

    def _compose(self, design: Design, command: str | None, precision: str, mcap: bool) -> None:
        sampled = self.sample_period is not None
        require(command or ("simulate-sampled" if sampled else "simulate"), design,
                network=self.network_of(design) if sampled else None,
                network_field="--network" if self.network is not None else None,
                sample_period=self.sample_period, precision=precision, noise=self.measurement_noise is not None,
                mcap=mcap)

    def network_of(self, design: Design):
        """The run's network model (``network``, else the spec's), or None for none."""
        from synth.network.model import NetworkModel, load_network
        assert design.simulation is not None
        if self.network is None:
            return design.simulation.network
        if isinstance(self.network, NetworkModel):
            return self.network
        return load_network(self.network, design)
