"""synth: symbolic code generation for the distributed adaptive backstepping law of
Li, Wang and Huang (docs/paper-corrections.md lists what differs from the paper).

The pipeline is ``spec`` -> ``law`` -> ``emit`` -> ``simulate``, one sub-package per stage,
each handing the next a frozen dataclass: ``PlantSpec``/``Design`` -> ``DerivedLaw`` ->
``RenderedPackage`` -> ``SimulationResult``. The stage functions take only their typed input;
the functions of the package's public API (this module and each stage package's
``__init__``) also accept a spec path, a ``PlantSpec`` or a ``Design``:

>>> import synth
>>> spec = synth.load_spec("specs/paper.yaml")
>>> law = synth.derive(spec)              # DerivedLaw, CasADi Functions per agent
"""

from __future__ import annotations

from pathlib import Path

from synth.emit.backends.python.loader import load_wrapper
from synth.errors import SpecError, SynthError, SynthRuntimeError
from synth.law.backstepping import AgentLaw, DerivedLaw
from synth.law.backstepping import derive as _derive
from synth.spec.model import Design, PlantSpec, as_design, load_spec, loads_spec
from synth.version import __version__

__all__ = ["AgentLaw", "DerivedLaw", "Design", "PlantSpec", "SpecError", "SynthError",
           "SynthRuntimeError", "__version__", "as_design", "derive", "load_spec", "load_wrapper", "loads_spec"]


def derive(plant: str | Path | PlantSpec | Design, order: int | None = None) -> DerivedLaw:
    """Derive the law of every agent: the one derivation a run needs.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        The spec file, a loaded spec, or a spec already fixed at an order.
    order : int, optional
        The system order n, when the spec leaves it open.

    Returns
    -------
    DerivedLaw
        CasADi Functions per agent.
    """
    return _derive(as_design(plant, order))
