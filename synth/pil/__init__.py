"""Processor-in-the-loop (``synth pil``): the generated C, cross-compiled for a Cortex-M4F,
runs every agent's ``step()`` on QEMU's mps2-an386 in lock step with the host's plants.

:func:`synth.pil.session.run_pil` is the stage function; :func:`pil` here is the public
entry point that also takes a spec path.
"""

from __future__ import annotations

from pathlib import Path

from synth.law.backstepping import DerivedLaw, derive
from synth.pil.session import PilOptions, PilResult, run_pil
from synth.spec.model import Design, PlantSpec, as_design

__all__ = ["PilOptions", "PilResult", "pil"]


def pil(plant: str | Path | PlantSpec | Design, sample_period: float, case: str = "all",
        order: int | None = None, precision: str = "float", agents: str = "all",
        horizon: float | None = None, out: str | Path | None = None, quiet: bool = True,
        *, law: DerivedLaw | None = None, **options) -> PilResult:
    """Run the closed loop with the agents' controllers on the emulated Cortex-M4.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    sample_period : float
        The controllers' sample period Ts in seconds.
    case : str
        A case of the spec's ``simulation.cases``, or ``"all"``.
    order : int, optional
        The system order n, when the spec leaves it open.
    precision : {"float", "double"}
        The generated package's real type.
    agents : str
        ``"all"`` or a comma-separated list of the agents that run on the target, by name or
        1-based number.
    horizon : float, optional
        Overrides the spec's ``simulation.horizon``.
    out : str or Path, optional
        Write NPZ, CSV, figures and summary.json (with its ``pil`` block) there, atomically.
    quiet : bool
        No progress bar.
    law : DerivedLaw, optional
        A law already derived from the same design.
    **options
        The other fields of :class:`PilOptions` (timeout, fault_at, hang_at).

    Returns
    -------
    PilResult
        The PIL run, the host run and the ``pil`` summary block.
    """
    opts = PilOptions(sample_period=sample_period, case=case, precision=precision, agents=agents,
                      horizon=horizon, out=Path(out) if out is not None else None, quiet=quiet, **options)
    design = as_design(plant, order)
    opts.sim_options(None).check_design(design, command="pil", precision=opts.precision)   # synth.compose
    if law is None or law.design is not design:
        law = derive(design)
    return run_pil(design, law, opts)
