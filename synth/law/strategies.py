"""The two choices the tuning-function recursion is parameterised by, as small strategy objects.

* The **error transform** turns the tracking error eps = x_1 - yhat into the first error
  e_1 with mu = de_1/d(eps) and a drift term of alpha_1: the identity (e_1 = eps, mu = 1,
  no drift; Krstic, Kanellakopoulos and Kokotovic 1995, ch. 4) or the paper's prescribed-
  performance transform (e_1 = ln((1+zeta)/(1-zeta)), zeta = eps/beta, mu = 2/(beta (1-zeta^2)),
  drift zeta beta').
* The **input channel** turns ubar (the paper's ubar: -alpha_n - nu) into u: a known gain
  (u = -ubar / b_i(x, t), no controller state) or the Nussbaum gain (u = N(chi) ubar,
  chi' = e_n ubar, mu e_1 ubar at n = 1).

The recursion itself is :func:`synth.law.backstepping.tracking_law`; a family
(:mod:`synth.families`) names one transform and one channel by kind. Each strategy carries its
``kind`` so that the independent SymPy derivation (:mod:`synth.law.sympy_law`) can write the
same choice with its own formulas.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca

from synth.spec import expr as ex

# The known gain must be bounded away from 0: below this magnitude (or when it is not finite)
# u is withdrawn (the C reports NONFINITE_OUTPUT and applies u = 0) instead of dividing by it.
GAIN_MIN = 1e-6
GAIN_MAX = 1e38         # finite in float too (the literal is printed in the C)


@dataclass(frozen=True)
class FirstStep:
    """Step 1 of the recursion, written in auxiliary symbols where that keeps the graph small.

    ``e1``, ``mu`` and ``drift`` are SX in x_1, yhat, beta and the ``aux`` symbols;
    :meth:`chain` gives the extra partials that flow through ``aux``; ``values`` are what
    the aux symbols stand for (substituted back at the end); ``zeta`` is the funnel
    coordinate the C checks (|zeta| < 1), 0 when the transform has no funnel.
    """
    e1: ca.SX
    mu: ca.SX
    drift: ca.SX
    aux: tuple
    values: tuple
    zeta: ca.SX
    chain: Callable         # (grad_aux, da/dx1, da/dyhat, da/dbeta) -> the three with the aux paths added


@dataclass(frozen=True)
class IdentityTransform:
    """e_1 = x_1 - yhat, mu = 1, no drift and no funnel."""
    kind: str = "identity"
    has_funnel: bool = False

    def first(self, x1: ca.SX, yhat0: ca.SX, beta: ca.SX) -> FirstStep:
        return FirstStep(e1=x1 - yhat0, mu=ca.SX(1), drift=ca.SX(0), aux=(), values=(), zeta=ca.SX(0),
                         chain=lambda grad_aux, dx, dy, db: (dx, dy, db))


@dataclass(frozen=True)
class PPCTransform:
    """The paper's step 1 (eqs. 16-17): the tracking error through the funnel beta_2(t)."""
    kind: str = "ppc"
    has_funnel: bool = True

    def first(self, x1: ca.SX, yhat0: ca.SX, beta: ca.SX) -> FirstStep:
        # zeta, e_1 and mu enter the recursion as the symbols Z, E, M whose partials in
        # (x_1, yhat, beta) are known in closed form: the gradients then never differentiate
        # the logarithm, and one log and few divisions remain in the generated code.
        Z, E, M = ca.SX.sym("zeta"), ca.SX.sym("e_1"), ca.SX.sym("mu")
        inv_beta = 1 / beta[0]

        def chain(grad_aux, dx, dy, db):
            g_z, g_e, g_m = grad_aux
            # dZ/dx_1 = 1/beta, dE/dx_1 = M, dM/dx_1 = M^2 Z, the yhat partials are their
            # negatives, and d/dbeta = -Z d/dx_1 - (dM/dbeta|_Z = -M/beta).
            s_x = g_z * inv_beta + g_e * M + g_m * M * M * Z
            return dx + s_x, dy - s_x, db - Z * s_x - g_m * M * inv_beta

        zeta = (x1 - yhat0) * inv_beta
        values = (zeta, ca.log((1 + zeta) / (1 - zeta)), 2 / (beta[0] * (1 - zeta * zeta)))
        return FirstStep(e1=E, mu=M, drift=Z * beta[1], aux=(Z, E, M), values=values, zeta=Z, chain=chain)


@dataclass(frozen=True)
class NussbaumChannel:
    """u = N(chi) ubar, chi' = e_n ubar (mu e_1 ubar at n = 1): the unknown control direction."""
    kind: str = "nussbaum"
    has_chi: bool = True
    needs_gain: bool = False

    def close(self, ubar: ca.SX, last_error: ca.SX, chi: ca.SX, nussbaum: ex.Expr,
              gain: ca.SX | None) -> tuple[ca.SX, ca.SX]:
        """(u, chi_dot); ``last_error`` is e_n (mu e_1 at n = 1)."""
        return ex.to_casadi(nussbaum, {"chi": chi}) * ubar, last_error * ubar


@dataclass(frozen=True)
class KnownGainChannel:
    """u = -ubar / b_i(x, t): the nominal gain, no controller state (chi' = 0)."""
    kind: str = "known-gain"
    has_chi: bool = False
    needs_gain: bool = True

    def close(self, ubar: ca.SX, last_error: ca.SX, chi: ca.SX, nussbaum: ex.Expr,
              gain: ca.SX | None) -> tuple[ca.SX, ca.SX]:
        assert gain is not None, "the known-gain channel needs the agent's gain"
        # |b| tiny or not finite: divide by 0 instead, so u is not finite and every consumer
        # (the C, synth eval, the simulator) withdraws it with a non-OK status.
        ok = ca.logic_and(ca.fabs(gain) >= GAIN_MIN, ca.fabs(gain) <= GAIN_MAX)
        return -ubar / ca.if_else(ok, gain, 0), ca.SX(0)


Transform = IdentityTransform | PPCTransform
Channel = KnownGainChannel | NussbaumChannel

IDENTITY = IdentityTransform()
PPC = PPCTransform()
NUSSBAUM = NussbaumChannel()
KNOWN_GAIN = KnownGainChannel()
# A family (synth.families) names its transform and channel by these kinds.
TRANSFORMS: dict[str, Transform] = {s.kind: s for s in (IDENTITY, PPC)}
CHANNELS: dict[str, Channel] = {s.kind: s for s in (KNOWN_GAIN, NUSSBAUM)}
