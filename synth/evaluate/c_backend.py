"""``synth eval --backend c``: the law at one point, computed by the generated C.

The package comes from :mod:`synth.cache` (keyed by the bytes synth would write), is built
with its own Makefile, and is called through its generated Python wrapper: the same path
the simulator and users take.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from synth.emit.cache import cached_wrapper
from synth.errors import GenerationError
from synth.spec.model import Design, PlantSpec, as_design
from synth.status import NAMES as STATUS


def evaluate_c(plant: str | Path | PlantSpec | Design, order: int | None, agent_index: int,
               point: str | Path | dict) -> dict[str, Any]:
    """``synth eval --backend c``: filter then control of agent ``agent_index`` (1-based).

    ``point`` is a JSON file or a dict in the format of :func:`synth.evaluate.load_point`.
    Returns exactly the keys nu, u, ubar, chi_dot, theta_hat_dot, e, alpha, zbar,
    zeta_filter, zeta_track, status (a lowercase status name), all values from the C.
    """
    from synth.law.derive import derive
    from synth.errors import SpecError
    from synth.evaluate.dispatch import load_point
    design = as_design(plant, order)
    if not 1 <= agent_index <= design.N:
        raise SpecError(f"agent {agent_index} does not exist; use 1..{design.N}", field="--agent")
    law = derive(design).agents[agent_index - 1]
    pt = load_point(point, law, where=str(point) if not isinstance(point, dict) else "point")
    module = cached_wrapper(design)
    agent = module.AGENTS[agent_index - 1]
    fstatus, f = agent.filter_status(pt.t, pt.yhat, pt.y_nbr)
    if fstatus == module.NONFINITE_INPUT:
        status, c = fstatus, None
    else:
        cstatus, c = agent.control_status(pt.t, pt.x, pt.yhat, pt.theta_hat, pt.chi, f)
        # One verdict for the pair, as `synth eval` defines it: a non-finite input first,
        # then a funnel left (by either zeta), then an overflow.
        both = {fstatus, cstatus}
        status = next((s for s in (module.NONFINITE_INPUT, module.PERFORMANCE_VIOLATED,
                                   module.NONFINITE_OUTPUT) if s in both), module.OK)
    if status not in STATUS:
        raise GenerationError(f"the generated C returned the unknown status {status}")
    ok = status == module.OK
    n, d = design.n, agent.d
    zeros = lambda k: [0.0] * k  # noqa: E731
    return {
        "nu": float(f.nu) if ok else 0.0,
        "u": float(c.u) if ok else 0.0,
        "ubar": float(c.ubar) if ok else 0.0,
        "chi_dot": float(c.chi_dot) if ok else 0.0,
        "theta_hat_dot": [float(v) for v in c.theta_hat_dot] if ok else zeros(d),
        "e": [float(v) for v in c.e] if ok else zeros(n),
        "alpha": [float(v) for v in c.alpha] if ok else zeros(n - 1),
        "zbar": float(f.zbar),
        "zeta_filter": float(f.zeta_filter),
        "zeta_track": float(c.zeta_track) if c is not None else 0.0,
        "status": STATUS[status],
    }
