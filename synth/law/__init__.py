"""Stage 2, law: the backstepping law derived in CasADi (:mod:`synth.law.backstepping`) and its
independent SymPy cross-check for n <= 3 (:mod:`synth.law.sympy_law`)."""

from synth.law.backstepping import AgentLaw, DerivedLaw, derive, operation_count

__all__ = ["AgentLaw", "DerivedLaw", "derive", "operation_count"]
