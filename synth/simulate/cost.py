"""What a sample-period search will cost, said before it is spent.

A horizon whose simulations would all pass the simulator's caps is refused up front, naming
--horizon (:func:`check_search_cost`); before each simulation the
search predicts its time from the us per sample measured on the runs so far (:class:`Cost`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from synth.errors import SpecError
from synth.simulate.options import MAX_PLANT_SUBSTEPS, SUBSTEP
from synth.simulate.records import CaseResult

WARN_SECONDS = 60.0        # a simulation estimated longer than this is announced with a warning
PRIOR_US_PER_AGENT = 2.0   # us per sample and agent before any run is measured (the paper: ~8 us for 4)
LAW_SUBSTEPS = 12.0        # one sample's law costs about this many plant substeps (paper: 13 us + 0.8 us per substep)


def check_search_cost(T: float) -> None:
    """Refuse up front a horizon whose every simulation would pass the simulator's caps: at any
    period the plants take at least T / SUBSTEP RK4 substeps, so the option to change is
    --horizon (found before the continuous-time stiffness run over that horizon, not after)."""
    least = T / SUBSTEP
    if least > MAX_PLANT_SUBSTEPS:
        raise SpecError(f"a horizon of {T:g} s takes at least {least:.3g} RK4 substeps of the plants (of at most "
                        f"{SUBSTEP:g} s) at any sample period, beyond the cap of {MAX_PLANT_SUBSTEPS}; use a "
                        f"horizon of at most {MAX_PLANT_SUBSTEPS * SUBSTEP:g} s", field="--horizon")


def check_search_horizon(horizon: float | None) -> None:
    """The search's own cap on --horizon (tighter than a simulation's 1e12 s), checked first so
    that its refusal names --horizon and the horizon the search can take."""
    if horizon is not None and math.isfinite(horizon):
        check_search_cost(float(horizon))


@dataclass
class Cost:
    """The time of a simulation, predicted from the runs measured so far: their loops' time per
    unit of work (a sample's law counts ``LAW_SUBSTEPS`` plant substeps, so a period with more
    substeps costs more per sample), pooled over every run so that a short failed run does not
    swing it, and the last run's fixed overhead outside the loop."""
    agents: int
    seconds: float = 0.0               # loop time measured so far
    units: float = 0.0                 # work done in it: samples x (LAW_SUBSTEPS + substeps)
    overhead: float = 0.0              # s per simulation outside the loop (the last run's)

    def estimate(self, K: int, m: int) -> tuple[float, str]:
        if self.units <= 0:
            us = PRIOR_US_PER_AGENT * self.agents * (LAW_SUBSTEPS + m) / (LAW_SUBSTEPS + 1)
            return K * us * 1e-6, f"{us:.3g} us/sample assumed"
        us = self.seconds / self.units * (LAW_SUBSTEPS + m) * 1e6
        return self.overhead + K * us * 1e-6, f"{us:.3g} us/sample measured"

    def measured(self, r: CaseResult, m: int, wall: float) -> None:
        st = r.stats
        if st is not None and st.steps > 0 and st.wall_time > 0:
            self.seconds += st.wall_time
            self.units += st.steps * (LAW_SUBSTEPS + m)
            self.overhead = max(0.0, wall - st.wall_time)


def duration(sec: float) -> str:
    return f"{sec:.2g} s" if sec < 120 else f"{sec / 60:.3g} min" if sec < 7200 else f"{sec / 3600:.3g} h"


class OverBudget(Exception):
    """A simulation's estimate is past the search's time budget (the message says which)."""
