"""``synth eval --backend c``: the law at one point, computed by the generated C.

The package comes from :mod:`synth.emit.cache` (keyed by the bytes synth would write), is
built with its own Makefile, and is called through its generated Python wrapper: the same
path the simulator and users take.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from synth import status
from synth.emit.cache import cached_wrapper
from synth.errors import GenerationError
from synth.evaluate.point import Point
from synth.evaluate.record import record
from synth.law.backstepping import DerivedLaw


def evaluate_c(law: DerivedLaw, agent_index: int, point: Point,
               y0: Sequence[float] | None = None) -> dict[str, Any]:
    """Filter then control of agent ``agent_index`` (1-based), all values from the C.

    Returns exactly the keys nu, u, ubar, chi_dot, theta_hat_dot, e, alpha, zbar,
    zeta_filter, zeta_track, status (a lowercase status name).
    """
    module = cached_wrapper(law)
    agent = module.AGENTS[agent_index - 1]
    fstatus, f = agent.filter_status(point.t, point.yhat, point.y_nbr, y0)
    if fstatus == status.NONFINITE_INPUT:
        code, c = fstatus, None
    else:
        w = {"w": list(point.w)} if point.w else {}
        cstatus, c = agent.control_status(point.t, point.x, point.yhat, point.theta_hat, point.chi, f, **w)
        code = status.combine((fstatus, cstatus))
    if code not in status.NAMES:
        raise GenerationError(f"the generated C returned the unknown status {code}")
    has_chi = law.agents[agent_index - 1].has_chi
    law_out = {} if c is None else dict(
        nu=float(f.nu), u=float(c.u), ubar=float(c.ubar), chi_dot=float(c.chi_dot),
        theta_hat_dot=[float(v) for v in c.theta_hat_dot], e=[float(v) for v in c.e],
        alpha=[float(v) for v in c.alpha])
    if c is not None and point.w:
        law_out["w_dot"] = [float(v) for v in c.w_dot]
    limited = law.design.u_max_of(agent_index - 1) is not None
    if c is not None and limited:
        law_out["u_command"] = float(c.u_command)
    return record(code, law.n, agent.d, zbar=float(f.zbar), zeta_filter=float(f.zeta_filter),
                  zeta_track=float(c.zeta_track) if c is not None else 0.0, has_chi=has_chi,
                  adapts=law.agents[agent_index - 1].adapts, nw=law.agents[agent_index - 1].nw,
                  limited=limited, **law_out)
