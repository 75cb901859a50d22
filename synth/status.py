"""The law's status codes and the one Python mirror of the generated C's status rules.

The codes are the generated C's ``<NAME>_OK`` .. ``<NAME>_NONFINITE_OUTPUT`` (the templates
print the same numbers): 0 when the law is defined (|zeta| < 1, inputs and outputs finite),
otherwise the outputs must not be used. Every Python backend (the CasADi law in the
simulator, ``synth eval`` with CasADi, SymPy or the C) decides its status and zeroes its
outputs through the functions below, so that they cannot drift from the C template
(``templates/c/source.c.j2``: ``failure_status``, ``filter_finish``, ``control_fail``).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import casadi as ca
import numpy as np

OK = 0
PERFORMANCE_VIOLATED = 1     # a funnel was left: |zeta_filter| >= 1 or |zeta_track| >= 1
NONFINITE_INPUT = 2
NONFINITE_OUTPUT = 3         # the law overflowed (e.g. the Nussbaum gain exp(chi^2))

NAMES = {OK: "ok", PERFORMANCE_VIOLATED: "performance_violated",
         NONFINITE_INPUT: "nonfinite_input", NONFINITE_OUTPUT: "nonfinite_output"}

# What a failure message says about a status other than a funnel left.
DESCRIPTIONS = {NONFINITE_INPUT: "a non-finite input",
                NONFINITE_OUTPUT: "a non-finite output (the law overflowed)"}

# The verdict of a filter + control pair (``synth eval``): the first of these present wins.
PRIORITY = (NONFINITE_INPUT, PERFORMANCE_VIOLATED, NONFINITE_OUTPUT)

# The control outputs a non-OK result withdraws (set to 0); the diagnostics zbar,
# zeta_filter and zeta_track are kept when finite (``or_zero``).
WITHDRAWN = ("nu", "u", "ubar", "chi_dot", "theta_hat_dot", "e", "alpha", "w_dot")


def all_finite(*values: object) -> bool:
    """Whether every number in ``values`` (scalars or arrays) is finite."""
    return all(bool(np.all(np.isfinite(np.asarray(v, dtype=float)))) for v in values)


def or_zero(v: float) -> float:
    """A diagnostic as the C reports it: its value when finite, else 0."""
    return float(v) if math.isfinite(v) else 0.0


def failure_status(zeta: float) -> int:
    """Why a result with |zeta| >= 1 or a non-finite output failed (the C's ``failure_status``):
    a NaN zeta, or a finite |zeta| < 1 with another output non-finite, is an overflow;
    |zeta| >= 1 (infinity included) leaves the funnel."""
    return NONFINITE_OUTPUT if (math.isnan(zeta) or abs(zeta) < 1) else PERFORMANCE_VIOLATED


def law_status(zeta: float, *outputs: object) -> int:
    """OK when |zeta| < 1 and every output is finite, else :func:`failure_status`."""
    return OK if (abs(zeta) < 1 and all_finite(*outputs)) else failure_status(zeta)


def combine(statuses: Iterable[int]) -> int:
    """One verdict for several results: a non-finite input first, then a funnel left, then
    an overflow; OK when every one is OK."""
    present = set(statuses)
    return next((s for s in PRIORITY if s in present), OK)


def saturate(u, u_max: float | None):
    """The actuator limit ``|u| <= u_max`` (``None``: no limit), exactly as the generated C
    applies it: on u only, after the law's checks; ubar, chi' and thhat' keep the law's
    values (the adaptation sees the unsaturated law). ``u`` is a float or CasADi SX/MX/DM;
    a NaN stays NaN."""
    if u_max is None:
        return u
    if isinstance(u, (ca.SX, ca.MX, ca.DM)):
        return ca.fmin(ca.fmax(u, -u_max), u_max)
    return float(min(max(u, -u_max), u_max)) if u == u else u
