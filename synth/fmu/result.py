"""What ``synth fmu-test`` found: per agent the largest |u_FMU - u_host| over the samples, and
the differences of the controller states and the plant states; summary.json and the console."""

from __future__ import annotations

from dataclasses import dataclass

from synth.status import DESCRIPTIONS

TOLERANCE = 1e-12       # |du| the FMUs may differ from the host by: they run the same C (0 expected)


@dataclass(frozen=True)
class FmuAgreement:
    """One agent's FMU against the host's run of the same agent."""
    name: str
    samples: int                          # samples compared
    max_du: float                         # max |u_FMU - u_host|
    max_dstate: float                     # max |q_FMU - q_host| of the controller state after each step
    max_dx: float                         # max |x - x_host| of the agent's plant
    first_fault: tuple[int, int] | None   # (sample, status) of the first step that was not OK


@dataclass(frozen=True)
class FmuTestResult:
    """The run: the FMUs, the agents' agreement, the wall times of the two loops."""
    design: str
    case: str
    fmi: int
    sample_period: float
    horizon: float
    samples: int
    agents: tuple[FmuAgreement, ...]
    host_failure: str | None
    wall_fmu: float
    wall_host: float
    fmus: tuple[str, ...]

    @property
    def max_du(self) -> float:
        return max(a.max_du for a in self.agents)

    @property
    def agree(self) -> bool:
        """Every agent ran every sample and agrees with the host to TOLERANCE."""
        return all(a.samples == self.samples and a.max_du <= TOLERANCE for a in self.agents) \
            and self.host_failure is None

    def to_json(self) -> dict:
        return {"command": "fmu-test", "design": self.design, "case": self.case, "fmi": f"{self.fmi}.0",
                "sample_period": self.sample_period, "horizon": self.horizon, "samples": self.samples,
                "tolerance": TOLERANCE, "agree": self.agree, "max_du": self.max_du,
                "host_failure": self.host_failure, "wall_time_fmu_s": self.wall_fmu,
                "wall_time_host_s": self.wall_host, "fmus": list(self.fmus),
                "agents": {a.name: {"samples": a.samples, "max_du": a.max_du, "max_dstate": a.max_dstate,
                                    "max_dx": a.max_dx,
                                    "first_fault": None if a.first_fault is None else
                                    {"sample": a.first_fault[0], "status": DESCRIPTIONS.get(a.first_fault[1],
                                                                                             str(a.first_fault[1]))}}
                           for a in self.agents}}


def format_fmu_test(r: FmuTestResult) -> str:
    """The console account: one line per agent, then the verdict."""
    lines = [f"fmu-test {r.design} {r.case}: {len(r.agents)} FMUs (FMI {r.fmi}.0) under fmpy, {r.samples} samples "
             f"of Ts = {r.sample_period:g} s ({r.wall_fmu:.2f} s; the host's run {r.wall_host:.2f} s)"]
    for a in r.agents:
        fault = "" if a.first_fault is None else f", first fault at sample {a.first_fault[0]}"
        lines.append(f"  {a.name}: {a.samples} samples, max |du| = {a.max_du:.3g}, max |dstate| = "
                     f"{a.max_dstate:.3g}, max |dx| = {a.max_dx:.3g}{fault}")
    if r.host_failure is not None:
        lines.append(f"  the host's run stopped: {r.host_failure}")
    lines.append(f"{'agrees' if r.agree else 'DOES NOT AGREE'} with the host's sampled run "
                 f"(max |du| = {r.max_du:.3g}, tolerance {TOLERANCE:g})")
    return "\n".join(lines)
