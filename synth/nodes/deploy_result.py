"""What ``synth deploy-test`` measured: each agent's node against the host's sampled run, the
run's verdict and its console account. The records of :mod:`synth.nodes.deploy`, below it."""

from __future__ import annotations

from dataclasses import dataclass

from synth.nodes.deploy_trigger import EdgePackets
from synth.status import NAMES

TRANSPORT = "cyclonedds, loopback"   # summary.json's mark of a deploy-test folder


@dataclass(frozen=True)
class AgentAgreement:
    """One agent's node against the host's sampled run."""
    name: str
    samples: int            # samples the node ran
    max_du: float           # max_k |u_node(k) - u_host(k)|
    max_rel_du: float       # max_k |du| / max(|u_host(k)|, 1e-300)
    max_dstate: float       # largest relative difference of the controller state after a step
    max_dx: float           # largest relative difference of the plant state x_i
    delays: tuple[tuple[str, int, float, float], ...] = ()   # free-run: (topic, received, mean, max)
    # The actuator: the peak of the u the node applied, the share of its samples with u at the
    # agent's limit (|u| = u_max), and the peak of the law's command before the limit (the host's
    # run of the same package: the node publishes the applied u only).
    peak_u: float = 0.0
    u_saturated_fraction: float = 0.0
    peak_u_command: float = 0.0
    first_fault: tuple[int, int] | None = None      # (sample, status) of the node's first non-OK step
    status: int | None = None   # the status of the node's last step; None: it reported none
    dropped: tuple[tuple[str, int], ...] = ()    # (topic, samples of a foreign writer it dropped)


@dataclass(frozen=True)
class DeployResult:
    """What :func:`deploy_test` measured."""
    design: str
    case: str
    sample_period: float
    horizon: float
    samples: int
    processes: int
    free_run: bool
    wall_per_sample: float          # seconds of wall time per sample, the slowest node's loop
    agents: tuple[AgentAgreement, ...]
    host_failure: str | None
    plant_dropped: tuple[tuple[str, int], ...] = ()     # the plant's inputs, as AgentAgreement.dropped
    packets: tuple[EdgePackets, ...] = ()               # an event trigger: per edge, the nodes' packets and the host's

    @property
    def silent(self) -> tuple[str, ...]:
        """The agents whose node reported no status at all (it never stepped)."""
        return tuple(a.name for a in self.agents if a.status is None)

    @property
    def dropped(self) -> int:
        """Samples of foreign writers that the processes dropped."""
        return sum(n for a in self.agents for _t, n in a.dropped) + sum(n for _t, n in self.plant_dropped)

    @property
    def agree(self) -> bool:
        """Lock-step agreement: every node ran every sample, u to 1e-12 relative, and (an event
        trigger) every edge sent the host's packets."""
        return (not self.free_run and all(a.samples == self.samples and a.max_rel_du <= 1e-12
                                          for a in self.agents) and all(p.agree for p in self.packets))

    @property
    def held(self) -> bool:
        """The funnels held in the loop the nodes ran: every node ran every sample and its step()
        reported OK at each (PERFORMANCE_VIOLATED is the controller's own funnel test). The
        verdict of a free run, which has no host run to agree with."""
        return all(a.samples == self.samples and a.first_fault is None for a in self.agents)

    def to_json(self) -> dict:
        return {"design": self.design, "case": self.case, "sample_period": self.sample_period,
                "horizon": self.horizon, "samples": self.samples, "processes": self.processes,
                "mode": "free-run" if self.free_run else "lock-step", "transport": TRANSPORT,
                "wall_per_sample": self.wall_per_sample, "agree": self.agree, "held": self.held,
                "host_failure": self.host_failure, "dropped_foreign": self.dropped,
                "plant_dropped": dict(self.plant_dropped),
                **({"packets": {p.edge: {"sent": p.sent, "host_sent": p.host_sent, "asked": p.asked,
                                         "host_asked": p.host_asked} for p in self.packets}}
                   if self.packets else {}),
                "agents": {a.name: {"samples": a.samples, "status": a.status, "dropped": dict(a.dropped),
                                    "max_du": a.max_du, "max_rel_du": a.max_rel_du,
                                    "max_dstate": a.max_dstate, "max_dx": a.max_dx, "peak_u": a.peak_u,
                                    "peak_u_command": a.peak_u_command,
                                    "u_saturated_fraction": a.u_saturated_fraction,
                                    "first_fault": (None if a.first_fault is None else
                                                    {"sample": a.first_fault[0], "status": NAMES.get(
                                                        a.first_fault[1], str(a.first_fault[1]))}),
                                    **({"delays": [{"topic": t, "received": r, "mean_age": m, "max_age": x}
                                                   for t, r, m, x in a.delays]} if a.delays else {})}
                           for a in self.agents}}


def format_deploy(r: DeployResult) -> str:
    lines = [f"{r.design} {r.case}: {r.processes} processes over Cyclone DDS on loopback, "
             f"{'free-running' if r.free_run else 'lock-step'}, {r.samples} samples of {r.sample_period:g} s, "
             f"{r.wall_per_sample * 1e6:.1f} us wall per sample"]
    for a in r.agents:
        line = (f"  {a.name:<12} {a.samples} samples  max |du| {a.max_du:.3g}  rel {a.max_rel_du:.3g}  "
                f"state rel {a.max_dstate:.3g}  x rel {a.max_dx:.3g}")
        lines.append(line)
        for topic, rec, mean, mx in a.delays:
            lines.append(f"    {topic:<24} received {rec}, age of the value used: mean {mean * 1e6:.1f} us, "
                         f"max {mx * 1e6:.1f} us")
    for p in r.packets:
        lines.append(f"  {p.edge:<16} sent {p.sent} of {p.asked} samples (host {p.host_sent} of {p.host_asked})"
                     + ("" if p.agree else "  DIFFERS"))
    if not r.free_run:
        run = "networked run (the same packets on every edge)" if r.packets else "sampled run"
        lines.append(f"agrees with the host's {run}" if r.agree
                     else f"DIFFERS from the host's {run.split(' (')[0]}")
    else:
        lines.append(_free_run_verdict(r))
    if r.host_failure:
        lines.append(f"the host's run stopped: {r.host_failure}")
    for name, drops in [("the plant", r.plant_dropped)] + [(f"agent {a.name}", a.dropped) for a in r.agents]:
        for topic, k in drops:
            if k:
                lines.append(f"{name} dropped {k} sample(s) of a foreign writer on {topic}")
    if r.silent:
        lines.append(f"no status from the node(s) of {', '.join(r.silent)}: they never stepped")
    return "\n".join(lines)


def _free_run_verdict(r: DeployResult) -> str:
    """The free run's verdict in one line: did the funnels hold in the loop the nodes ran."""
    if r.held:
        return f"the funnels held in the free-running loop: every node ran all {r.samples} samples with status ok"
    short = next((a for a in r.agents if a.samples < r.samples), None)
    fault = next((a for a in r.agents if a.first_fault is not None), None)
    if fault is not None and fault.first_fault is not None:
        k, st = fault.first_fault
        return (f"a funnel was NOT held in the free-running loop: agent {fault.name} reported "
                f"{NAMES.get(st, str(st))} at sample {k} (t = {k * r.sample_period:g} s)")
    assert short is not None
    return (f"NOT decided: agent {short.name} ran {short.samples} of the {r.samples} samples, so the "
            "free-running loop was not watched to the horizon")
