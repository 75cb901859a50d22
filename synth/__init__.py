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

import importlib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from synth.errors import SpecError, SynthError, SynthRuntimeError
from synth.version import __version__

if TYPE_CHECKING:
    from synth.emit.backends.python.loader import load_wrapper
    from synth.law.backstepping import AgentLaw, DerivedLaw
    from synth.spec.model import Design, PlantSpec, as_design, load_spec, loads_spec

__all__ = ["AgentLaw", "DerivedLaw", "Design", "PlantSpec", "SpecError", "SynthError",
           "SynthRuntimeError", "__version__", "as_design", "derive", "load_spec", "load_wrapper", "loads_spec"]

# The public names and the module each comes from, imported on first use (PEP 562): `import synth`
# (which every ``synth.x`` import runs first) must not pull CasADi and NumPy into `synth --help`.
_LAZY = {"load_wrapper": "synth.emit.backends.python.loader", "AgentLaw": "synth.law.backstepping",
         "DerivedLaw": "synth.law.backstepping", "Design": "synth.spec.model", "PlantSpec": "synth.spec.model",
         "as_design": "synth.spec.model", "load_spec": "synth.spec.model", "loads_spec": "synth.spec.model"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'synth' has no attribute {name!r}")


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
    from synth.law.backstepping import derive as _derive
    from synth.spec.model import as_design
    return _derive(as_design(plant, order))
