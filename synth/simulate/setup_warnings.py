"""Warnings on set-ups that run but cannot mean what they seem to: a network delay past the
horizon (no packet of that edge ever arrives, yet the run reports its funnels), and a PIL sample
period far above the safe period the search recorded (the run tests a period nothing confirmed)."""

from __future__ import annotations

# A PIL sample period more than this many times the recorded safe period is warned: up to the
# recorded one the search confirmed every funnel; a little past it is what PIL is for.
PIL_PERIOD_FACTOR = 2.0


def delay_warnings(network, horizon: float, names: tuple[str, ...]) -> list[str]:
    """One line per edge whose fixed delay is at least the horizon: none of its packets arrives."""
    out = []
    for e in network.edges:
        if e.delay.fixed >= horizon:
            who = "the leader" if e.sender is None else names[e.sender]
            out.append(f"the network's delay of edge {who}->{names[e.receiver]} ({e.delay.fixed:g} s fixed) is not "
                       f"shorter than the horizon ({horizon:g} s): none of its packets arrives within the run, so "
                       f"agent {names[e.receiver]} never hears {who}; shorten the delay or lengthen the horizon")
    return out


def pil_period_warning(sample_period: float, record: dict, source: str) -> str | None:
    """The warning for a PIL run at ``sample_period`` far above the recorded safe period, or None."""
    safe = float(record["sample_period"])
    if not sample_period > PIL_PERIOD_FACTOR * safe:
        return None
    return (f"--sample-period {sample_period:g} s is {sample_period / safe:.3g} times the safe sample period "
            f"{safe:g} s recorded in {source}: the funnels are confirmed only up to that period; the PIL run "
            "tests one that the search did not confirm")
