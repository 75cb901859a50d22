"""Where the simulator gets the law from: a small per-agent protocol and its backends.

Per agent i, a backend offers exactly the generated C API's two calls:

* ``filter(i, t, yhat[n], y_nbr[m n]) -> (nu, zbar, zeta_filter, status)``
* ``control(i, t, x[n], yhat[n], theta_hat[d], chi, nu[, w[nw]]) -> ControlOut``, w the family's
  own states where it has them (``AgentLaw.nw``), their derivative in ``ControlOut.w_dot``

``status`` is 0 when the law is defined (|zeta| < 1 and finite); anything else means the
outputs must not be used. ``CasadiBackend`` evaluates the derived CasADi Functions;
``CBackend`` (:mod:`synth.backends.c.runtime`) calls the generated C through the generated wrapper.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from synth import status
from synth.law.backstepping import DerivedLaw


@dataclass(frozen=True)
class ControlOut:
    u: float
    ubar: float
    chi_dot: float
    theta_hat_dot: np.ndarray
    e: np.ndarray
    alpha: np.ndarray
    zeta_track: float
    status: int
    w_dot: np.ndarray = field(default_factory=lambda: np.zeros(0))
    u_command: float | None = None      # the law's u before the actuator limit (None: u itself)


class LawBackend(Protocol):
    name: str

    def filter(self, i: int, t: float, yhat: np.ndarray, y_nbr: np.ndarray
               ) -> tuple[float, float, float, int]: ...

    def control(self, i: int, t: float, x: np.ndarray, yhat: np.ndarray, theta_hat: np.ndarray,
                chi: float, nu: float, w: np.ndarray | None = None) -> ControlOut: ...


class CasadiBackend:
    """The derived CasADi Functions, agent by agent (the reference for the generated C)."""
    name = "casadi"

    def __init__(self, law: DerivedLaw) -> None:
        self.law = law

    def filter(self, i, t, yhat, y_nbr):
        nu, zbar, zf = (float(v) for v in self.law.agents[i].filter(t, yhat, y_nbr))
        code = status.law_status(zf, nu, zbar)
        if code != status.OK:
            return 0.0, status.or_zero(zbar), status.or_zero(zf), code
        return nu, zbar, zf, code

    def control(self, i, t, x, yhat, theta_hat, chi, nu, w=None):
        a = self.law.agents[i]
        outs = a.control(t, x, yhat, theta_hat, chi, nu, *((w,) if a.nw else ()))
        u, ubar, chid, thd, e, alpha, zt = outs[:7]
        zt = float(zt)
        thd, e, alpha = (np.asarray(v, dtype=float).ravel() for v in (thd, e, alpha))
        w_dot = np.asarray(outs[7], dtype=float).ravel() if a.nw else np.zeros(0)
        code = status.law_status(zt, u, ubar, chid, thd, e, alpha, w_dot)
        if code != status.OK:       # the outputs of status.WITHDRAWN are zeroed, as in the C
            return ControlOut(0.0, 0.0, 0.0, np.zeros_like(thd), np.zeros_like(e), np.zeros_like(alpha),
                              status.or_zero(zt), code, np.zeros_like(w_dot))
        return ControlOut(status.saturate(float(u), self.law.design.u_max_of(i)), float(ubar), float(chid),
                          thd, e, alpha, zt, code, w_dot, float(u))
