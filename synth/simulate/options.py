"""The options of one simulation run, validated once, before any derivation or integration."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

from scipy.integrate import BDF, LSODA, Radau

from synth.errors import SpecError
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.results import check_out

METHODS = {"Radau": Radau, "BDF": BDF, "LSODA": LSODA}
BACKENDS = ("c", "casadi")


def check_method(method: str) -> None:
    if method not in METHODS:
        raise SpecError(f"unknown method {method!r}; use one of {', '.join(METHODS)}", field="method")


def check_backend(name: str | LawBackend) -> None:
    if isinstance(name, str) and name not in BACKENDS:
        raise SpecError(f"unknown backend {name!r}; use one of {', '.join(BACKENDS)}", field="--backend")


def check_sample_period(Ts: float) -> None:
    """Ts must be a positive, finite number of seconds (the controllers' period)."""
    if not (math.isfinite(Ts) and Ts > 0):
        raise SpecError(f"the sample period must be a positive number of seconds, not {Ts!r}",
                        field="--sample-period")


def check_tolerances(rtol: float, atol: float) -> None:
    for name, v in (("--rtol", rtol), ("--atol", atol)):
        if not (math.isfinite(v) and v > 0):
            raise SpecError(f"the solver tolerance must be a positive number, not {v!r}", field=name)


@dataclass(frozen=True)
class SimulationOptions:
    """How to run the closed loop; every field is checked when the options are made.

    Attributes
    ----------
    case : str
        A case of the spec's ``simulation.cases``, or ``"all"``.
    out : Path, optional
        Where to write the results (NPZ, CSV, figures, summary.json); None: nowhere.
    rtol, atol : float
        The implicit solver's tolerances.
    quiet : bool
        No progress bar.
    backend : str or LawBackend
        ``"c"`` (the generated C, the default), ``"casadi"`` or a backend object.
    sample_period : float, optional
        Run the controllers through the generated ``step()`` at this period, u held.
    method : {"Radau", "BDF", "LSODA"}
        The scipy solver of the continuous-time loop.
    horizon : float, optional
        Overrides the spec's ``simulation.horizon``.
    dt_out : float, optional
        The output grid's spacing (default horizon / 2000).
    figures : bool
        Draw the figures when writing results.
    backend_options : mapping
        Passed to the backend (for the C: ``package``, ``precision``).
    """
    case: str = "all"
    out: Path | None = None
    rtol: float = 1e-6
    atol: float = 1e-8
    quiet: bool = False
    backend: str | LawBackend = "c"
    sample_period: float | None = None
    method: str = "Radau"
    horizon: float | None = None
    dt_out: float | None = None
    figures: bool = True
    backend_options: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_tolerances(self.rtol, self.atol)
        if self.sample_period is not None:
            check_sample_period(self.sample_period)
        check_method(self.method)
        check_backend(self.backend)
        if self.out is not None:
            object.__setattr__(self, "out", Path(self.out))
            check_out(self.out)
