"""Stage 5, simulate: the closed loop of plants, filters and controllers, continuous-time or
sampled, through the generated C or the CasADi law; results, figures and summary.json."""

from synth.simulate.run import CaseResult, Failure, SimulationResult, simulate

__all__ = ["CaseResult", "Failure", "SimulationResult", "simulate"]
