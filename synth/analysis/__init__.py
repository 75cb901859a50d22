"""Analysis of a design: the guaranteed bounds of Proposition 1 (:mod:`synth.analysis.bounds`)
and the Markdown report of the derived law (:mod:`synth.analysis.report`)."""

from __future__ import annotations

from pathlib import Path

from synth.analysis import bounds as _bounds
from synth.analysis.bounds import Bounds, format_bounds
from synth.law.backstepping import derive
from synth.spec.model import Design, PlantSpec, as_design

__all__ = ["Bounds", "format_bounds", "guaranteed_bounds", "render_report", "write_report"]


def guaranteed_bounds(plant: str | Path | PlantSpec | Design, order: int | None = None) -> Bounds:
    """The bounds beta_i1(t) and beta_i(t) of Proposition 1 (``synth bounds``).

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    order : int, optional
        The system order n, when the spec leaves it open.

    Returns
    -------
    Bounds
        The closed forms, with sigma_min and kappa.
    """
    return _bounds.guaranteed_bounds(as_design(plant, order))


def render_report(plant: str | Path | PlantSpec | Design, order: int | None = None, *,
                  samples: int = 200, seed: int = 0) -> str:
    """The Markdown report of the derived law (``synth report``).

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    order : int, optional
        The system order n, when the spec leaves it open.
    samples : int
        Random states at which the design warning's median |u| is measured.
    seed : int
        Seed of those states.

    Returns
    -------
    str
        The Markdown text.
    """
    from synth.analysis import report as _report  # SymPy: not for a simulation's bounds
    return _report.render_report(derive(as_design(plant, order)), samples=samples, seed=seed)


def write_report(plant: str | Path | PlantSpec | Design, path: str | Path, order: int | None = None, *,
                 samples: int = 200, seed: int = 0, force: bool = False) -> Path:
    """Write the report of :func:`render_report` to ``path`` atomically.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec fixed at an order.
    path : str or Path
        The Markdown file.
    order : int, optional
        The system order n, when the spec leaves it open.
    samples, seed : int
        As in :func:`render_report`.
    force : bool
        Replace an existing file that is not an earlier synth report.

    Returns
    -------
    Path
        The file written.
    """
    from synth.analysis import report as _report
    _report.check_report_target(Path(path), force)          # before the derivation
    law = derive(as_design(plant, order))
    return _report.write_report(law, path, samples=samples, seed=seed, force=force)
