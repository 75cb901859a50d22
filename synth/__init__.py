"""synth: symbolic code generation for the distributed adaptive backstepping law of
Li, Wang and Huang (the corrections to the paper are in docs/paper-corrections.md).

The pipeline is ``spec`` -> ``derive`` -> ``emit`` -> ``build`` -> ``simulate``; each stage
is a module with a typed, frozen hand-off. The public API:

>>> import synth
>>> spec = synth.load_spec("specs/paper.yaml")
>>> law = synth.derive(spec)              # DerivedLaw, CasADi Functions per agent
"""

from .derive import AgentLaw, DerivedLaw, derive
from .errors import SpecError, SynthError, SynthRuntimeError
from .spec import Design, PlantSpec, load_spec, loads_spec

__all__ = ["AgentLaw", "DerivedLaw", "Design", "PlantSpec", "SpecError", "SynthError",
           "SynthRuntimeError", "derive", "load_spec", "loads_spec"]
__version__ = "0.1.0"
