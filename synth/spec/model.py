"""The plant spec: one YAML file describing the paper's whole design problem.

:func:`load_spec` reads and validates a spec into a :class:`PlantSpec`, which may
leave the system order n open. :meth:`PlantSpec.at_order` fixes n and returns a
:class:`Design`, the typed hand-off to the derivation. Every check runs before
anything is derived or written; each error names the file, the field and the
YAML line, and says what to change.

The format (specs/paper.yaml is the full example)::

    name: paper                # C identifier: the symbol prefix of the generated code
    description: free text     # optional
    order: 2                   # optional, 1..12; leave it out and pass --order N for a generic spec
    leader: sin(t)             # y0(t); y0 .. y0^(n-1) must be finite at t = 0
                               # or `leader: input`: pinned agents take y0..y0^(n) at run time
    nussbaum: exp(chi**2)*sin(pi*chi/2)   # optional; this is the default
    u_max: 100                 # optional actuator limit |u| <= u_max
    performance:               # p(t) = (p0 - pinf) exp(-iota t) + pinf, 0 < pinf < p0
      rho:   {p0: 2.0, pinf: 0.03}
      beta2: {p0: 2.4, pinf: 0.03}
      iota: 1
      lambda: 2                # lambda > iota (Proposition 1)
    agents:
      - name: agent1           # C identifier, unique
        d: 1                   # parameter dimension d_i
        phi:                   # phi_{i,k}: d expressions per step k, in x1..xk only
          1: [sin(x1)]
          2: [x2]
          k: ["x[k]*x1"]       # generic entry for every step not listed: x[k], x[k-N], k, x1, ...
        c: [1, 1]              # c_{i,1..n} > 0; one number applies to every step
        gamma: 0.5             # Gamma_i: a number (times I), d diagonal entries, or a d x d SPD matrix
        filter_c: 4            # the filter gain c_i
    graph:
      edges:                   # 'to' hears 'from' with weight a_ij (default 1)
        - {from: agent3, to: agent1, weight: 1}
      leader: {agent3: 1}      # b_i of the pinned agents; every agent needs a path from the leader
    simulation:                # optional; checked by at_order (initial funnels: Theorems 1-2)
      horizon: 20
      reference: sin(t)        # only with `leader: input`: the y0(t) the simulator feeds in
      agents:
        agent1: {theta: [0.7], x0: [2, 0.6], yhat0: [1, 0.6], theta_hat0: [0], chi0: 0}
      cases:
        case1: {agent1: -0.5 - 0.1*sin(x1*x2), ...}   # g_i(x1..xn, t) for every agent

Expressions follow :mod:`synth.expr` (numbers, names, + - * / **, unary minus and
one-argument calls of a fixed table of math functions).
"""


# The spec stage is split by job (records, checks, parse, graph, resolve); this module keeps
# every public name importable from where it always was.

from __future__ import annotations

from pathlib import Path

from synth.errors import SpecError
from synth.spec.checks import check_c_identifier, states_upto
from synth.spec.parse import load_spec, loads_spec
from synth.spec.records import (
    DEFAULT_NUSSBAUM,
    MAX_AGENTS,
    MAX_DIM,
    MAX_MAGNITUDE,
    MAX_ORDER,
    MIN_FUNNEL,
    MIN_HORIZON,
    Agent,
    AgentSim,
    Case,
    Design,
    Performance,
    Simulation,
)
from synth.spec.resolve import PlantSpec, initial_z, zbar_from_z

__all__ = [
    "DEFAULT_NUSSBAUM", "MAX_AGENTS", "MAX_DIM", "MAX_MAGNITUDE", "MAX_ORDER", "MIN_FUNNEL", "MIN_HORIZON",
    "Agent", "AgentSim", "Case", "Design", "Performance", "PlantSpec", "Simulation", "as_design",
    "check_c_identifier", "initial_z", "load_spec", "loads_spec", "states_upto", "zbar_from_z",
]


def as_design(plant: str | Path | PlantSpec | Design, order: int | None = None) -> Design:
    """The one coercion of the public API: a Design from whatever the user holds.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        A spec file, a loaded spec, or a spec already fixed at an order.
    order : int, optional
        The system order n, when the spec leaves it open; for a Design it must match.

    Returns
    -------
    Design
        The spec fixed at its order, with every order-dependent check done.
    """
    if isinstance(plant, Design):
        if order is not None and order != plant.n:
            raise SpecError(f"this design is at order {plant.n}, not {order}", field="--order")
        return plant
    spec = plant if isinstance(plant, PlantSpec) else load_spec(plant)
    return spec.at_order(order)

