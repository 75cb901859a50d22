"""Stage 4, simulate: the closed loop of plants, filters and controllers, continuous-time or
sampled, through the generated C or the CasADi law; results, figures and summary.json.

:func:`synth.simulate.run.simulate` is the stage function (a design, its law, validated
options); :func:`simulate` here is the public entry point that coerces a spec path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from synth.law.backstepping import DerivedLaw, derive
from synth.simulate import run as _run
from synth.simulate.adapters.casadi_law import LawBackend
from synth.simulate.cost import check_search_horizon
from synth.simulate.options import SimulationOptions
from synth.simulate.period import SamplePeriodResult, find_sample_period
from synth.simulate.records import CaseResult, Failure, SimulationResult
from synth.spec.model import Design, PlantSpec, as_design

__all__ = ["CaseResult", "Failure", "SamplePeriodResult", "SimulationOptions", "SimulationResult",
           "sample_period", "simulate"]


def simulate(plant: str | Path | PlantSpec | Design, case: str = "all", order: int | None = None,
             out: str | Path | None = None, rtol: float | None = None, atol: float | None = None,
             quiet: bool = False, backend: str | LawBackend = "c", sample_period: float | None = None,
             *, law: DerivedLaw | None = None, **options: Any) -> SimulationResult:
    """Simulate the closed loop of every case (or one) of the spec's ``simulation:`` section.

    Every argument is checked (:class:`SimulationOptions`) before the law is derived, once.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    case : str
        A case name of the spec's ``simulation.cases``, or ``"all"``.
    order : int, optional
        The system order n, when the spec leaves it open.
    out : str or Path, optional
        Write the trajectories (NPZ, CSV), the figures and ``summary.json`` there, atomically.
    rtol, atol : float, optional
        The implicit solver's tolerances (default: 1e-8 and 1e-10 for CVODE, the default
        integrator; 1e-6 and 1e-8 for Radau).
    quiet : bool
        No progress bar.
    backend : str or LawBackend
        ``"c"`` (the generated C, the default) or ``"casadi"``.
    sample_period : float, optional
        Step the controllers at this period through the generated ``step()``, u held.
    law : DerivedLaw, optional
        A law already derived from the same design (it is not derived again).
    **options
        The other fields of :class:`SimulationOptions` (method, horizon, dt_out, figures,
        backend_options, max_steps, measurement_noise, sampled_loop, progress).

    Returns
    -------
    SimulationResult
        ``result.exit_status`` is non-zero when a prescribed bound is broken or a run failed.
    """
    opts = SimulationOptions(case=case, out=Path(out) if out is not None else None, rtol=rtol, atol=atol,
                             quiet=quiet, backend=backend, sample_period=sample_period, **options)
    design = as_design(plant, order)
    opts.check_design(design)                      # every check that needs the spec, before deriving
    if law is None or law.design is not design:
        law = derive(design)
    return _run.simulate(design, law, opts)


def sample_period(plant: str | Path | PlantSpec | Design, case: str = "all", order: int | None = None,
                  precision: str = "double", *, law: DerivedLaw | None = None,
                  **options: Any) -> SamplePeriodResult:
    """The largest sample period at which the sampled-data loop keeps every funnel, confirmed.

    The public entry point of :func:`synth.simulate.period.find_sample_period`: the law is
    derived once (unless given) and its C package built once for every simulation.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    case : str
        A case name of the spec's ``simulation.cases``, or ``"all"``.
    order : int, optional
        The system order n, when the spec leaves it open.
    precision : {"double", "float"}
        The generated C's floating-point type.
    law : DerivedLaw, optional
        A law already derived from the same design.
    **options
        The search's bounds (horizon, start, min_period, max_simulations, tolerance, factor,
        confirm, quiet, time_budget, report); see :func:`synth.simulate.period.find_sample_period`.

    Returns
    -------
    SamplePeriodResult
        ``exit_status`` is 1 when no period could be confirmed (``refusal`` says why).
    """
    design = as_design(plant, order)
    check_search_horizon(options.get("horizon"))
    SimulationOptions(case=case, horizon=options.get("horizon")).check_design(design, command="sample-period",
                                                                               precision=precision)
    if law is None or law.design is not design:
        law = derive(design)
    return find_sample_period(design, law, case=case, precision=precision, **options)
