"""The record ``synth eval`` prints, with the status rules of :mod:`synth.status` applied."""

from __future__ import annotations

from typing import Any

from synth import status

KEYS = ("nu", "u", "ubar", "chi_dot", "theta_hat_dot", "e", "alpha", "zbar", "zeta_filter",
        "zeta_track", "status")
# A law with its own states (AgentLaw.nw > 0) prints their derivative w_dot after alpha; an
# agent with an actuator limit prints u_command (the law's u before the limit) after u.
_ORDER = KEYS[:2] + ("u_command",) + KEYS[2:7] + ("w_dot",) + KEYS[7:]


def record(code: int, n: int, d: int, *, zbar: float = 0.0, zeta_filter: float = 0.0,
           zeta_track: float = 0.0, has_chi: bool = True, adapts: bool = True, nw: int = 0,
           limited: bool = False, **law_out: Any) -> dict[str, Any]:
    """The ``synth eval`` record: the law's outputs when ``code`` is OK, else zeros (the
    outputs of :data:`synth.status.WITHDRAWN`), and the finite diagnostics. A law without a
    Nussbaum gain (``has_chi`` False) has no chi_dot key; one without an estimator (``adapts``
    False) an empty theta_hat_dot; only a law with extra states (``nw`` > 0) has w_dot, and only
    an agent with an actuator limit (``limited``) has u_command."""
    out: dict[str, Any] = {"nu": 0.0, "u": 0.0, "u_command": 0.0, "ubar": 0.0, "chi_dot": 0.0,
                           "theta_hat_dot": [0.0] * d, "e": [0.0] * n, "alpha": [0.0] * (n - 1), "w_dot": [0.0] * nw}
    if code == status.OK:
        out.update(law_out)
    if not adapts:
        out["theta_hat_dot"] = []
    out.update(zbar=status.or_zero(zbar), zeta_filter=status.or_zero(zeta_filter),
               zeta_track=status.or_zero(zeta_track), status=status.NAMES[code])
    return {k: out[k] for k in _ORDER if (has_chi or k != "chi_dot") and (nw or k != "w_dot")
            and (limited or k != "u_command")}
