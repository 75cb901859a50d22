"""The saturation strategies a family may take (``law: {family: F, saturation: S}``): which family
each proof covers, and the certificate it then carries. Data only; :mod:`synth.law.saturation`
implements them.

Both strategies start from the recursion's own identity: with the law computed for the reference
yhat and the filter input nu, V' = -sum_k c_k e_k^2 + L (g u + ubar) for any applied u, where L is
e_n (mu e_1 at n = 1), and ubar is affine in nu with slope -1.

* ``auxiliary``: the anti-windup system of Chen, Ge and Ren (Automatica 47(3), 2011), written in
  the law's own ubar coordinates so that it needs no input gain. The designed command v
  (N(chi) ubar, or -ubar/b) is clamped, u = s v with s = min(1, u_max/|v|); q = s ubar is the part
  of ubar the actuator delivers. The chain lambda' = A lambda + e_n (ubar - q), A = -c_lambda I
  plus the shift, feeds the first error: the law runs on the reference yhat + lambda_1, whose
  derivatives e_1^T A^j lambda (j < n) are states and whose n-th carries ubar - q. Then
  V' = -sum c_k e_k^2 + L (g u + q), and chi' = L q makes it (g N(chi) + 1) chi' - sum c_k e_k^2
  exactly, for any g: the deficit never reaches V'. chi' = s L ubar is the windup guard (chi
  slows by s while the input is clamped). The funnel the law keeps is on x_1 - yhat - lambda_1;
  the true error is off by lambda_1, a stable filter of the deficit: bounded while it is.
* ``smooth``: the smooth actuator model g_s(v) = u_max tanh(v / u_max) of Wen, Zhou, Liu and Su
  (IEEE TAC 56(7), 2011) applied by the law itself, so u never reaches the hard limit. With the
  mean-value form u = h v, h = g_s(v)/v in (0, 1], the Nussbaum channel sees the gain g h:
  V' = (g h N(chi) + 1) chi' - sum c_k e_k^2 exactly. The Nussbaum lemma needs g h bounded away
  from 0, i.e. |v| <= vbar on the interval considered (h >= tanh(vbar/u_max) u_max/vbar): that is
  the certificate's condition, and it is what fails when chi winds up.

The command-filtered recursion takes ``auxiliary`` as Farrell, Polycarpou, Sharma and Dong (2009)
do: u = sat(u^0), and the last compensator, a state then, xi_n' = -c_n xi_n + b (u - u^0), keeps
V' = -sum c_k v_k^2 (g = b) exactly. A known gain with the smooth model has no exact identity (V'
gains (1 - h) L ubar, of no sign: Wen et al. need an adaptive bound on 1/h), and the low-complexity
recursion is outside both derivations: those combinations are refused, naming the family and the
strategy.
"""

from __future__ import annotations

from dataclasses import replace

from synth.families.base import Family

SATURATIONS = ("auxiliary", "smooth")
# The auxiliary system's own parameter (the chain's pole -c_lambda), with its default.
C_LAMBDA = "c_lambda"
C_LAMBDA_DEFAULT = 2.0

# (recursion, channel) pairs each strategy's proof covers.
COVERED = {
    "auxiliary": {("tuning-functions", "nussbaum"), ("tuning-functions", "known-gain"),
                  ("command-filtered", "known-gain")},
    "smooth": {("tuning-functions", "nussbaum")},
}

_CERTIFICATES = {
    ("auxiliary", "nussbaum"): (
        "lambda' = A lambda + e_n (ubar - q), q = s ubar, u = N(chi) q = s N(chi) ubar, "
        "s = min(1, u_max/|N(chi) ubar|), "
        "chi' = e_n q; e_1 of x_1 - yhat - lambda_1: V' = (g N(chi) + 1) chi' - sum_k c_k e_k^2 for any g "
        "(V = 1/2 sum e_k^2 + 1/2 theta_tilde^T Gamma^-1 theta_tilde; |x_1 - yhat| <= beta_2 + |lambda_1|, "
        "lambda bounded while ubar - q is)",
        r"\dot V_i = (g_i N(\chi_i) + 1) \dot\chi_i - \sum_k c_{i,k} e_{i,k}^2, \quad \dot\chi_i = e_{i,n} q_i,"
        r"\ q_i = s_i \bar u_i,\ s_i = \min(1, u_{\max}/|N(\chi_i) \bar u_i|)"),
    ("auxiliary", "known-gain"): (
        "lambda' = A lambda + e_n (ubar - q), q = s ubar = -b u, u = sat(-ubar/b); e_1 of x_1 - yhat - lambda_1: "
        "V' = -sum_k c_k e_k^2 when g = b (|x_1 - yhat| <= beta_2 + |lambda_1|, lambda bounded while ubar - q is)",
        r"\dot V_i = -\sum_k c_{i,k} e_{i,k}^2 \quad (g_i = b_i), \quad q_i = -b_i u_i"),
    ("smooth", "nussbaum"): (
        "u = u_max tanh(v/u_max) = h v, v = N(chi) ubar, h in (0, 1], chi' = e_n ubar: "
        "V' = (g h N(chi) + 1) chi' - sum_k c_k e_k^2; the Nussbaum lemma holds while |v| <= vbar "
        "(h >= u_max tanh(vbar/u_max)/vbar > 0)",
        r"\dot V_i = (g_i h_i N(\chi_i) + 1) \dot\chi_i - \sum_k c_{i,k} e_{i,k}^2, \quad"
        r" h_i = \frac{u_{\max} \tanh(v_i/u_{\max})}{v_i} \in (0, 1]"),
}

# Farrell, Polycarpou, Sharma and Dong (2009) take a magnitude limit into the last compensator.
_CF_CERTIFICATE = (
    "u = sat(u^0), xi_n' = -c_n xi_n + b (u - u^0), v_n = ztilde_n - xi_n: V' = -sum_k c_k v_k^2 when g = b "
    "(|x_1 - yhat| <= |v_1| + |xi_1|, xi bounded while u - u^0 is)",
    r"\dot V_i = -\sum_k c_{i,k} v_{i,k}^2 \quad (g_i = b_i), \quad \dot\xi_{i,n} = -c_{i,n} \xi_{i,n}"
    r" + b_i (u_i - u_i^0)")
_CF_STEPS = ("magnitude limit (Farrell et al. 2009): u = sat(u^0) with u^0 the designed command, and the last "
             "compensator xi_n' = -c_n xi_n + b_i (u - u^0) takes the deficit (xi_n is a state)",)

_STEPS = {
    "auxiliary": ("auxiliary system (Chen, Ge, Ren 2011, in ubar coordinates): lambda_k' = -c_lambda lambda_k "
                  "+ lambda_{k+1}, lambda_n' = -c_lambda lambda_n + (ubar - q); the law runs on the reference "
                  "yhat + lambda_1, its derivatives e_1^T A^j lambda",
                  "v the designed command, u = s v, s = min(1, u_max/|v|), q = s ubar (the ubar delivered)"),
    "smooth": ("smooth saturation (Wen, Zhou, Liu, Su 2011): u = u_max tanh(v/u_max), v the designed command",),
}


def refusal(family: Family, saturation: str) -> str | None:
    """Why ``family`` cannot take ``saturation`` (None: a proof covers it). One place for the
    refusal: the spec parser calls it, so every command refuses the combination up front."""
    if saturation not in SATURATIONS:
        return f"unknown saturation strategy {saturation!r}; use one of: {', '.join(SATURATIONS)}"
    if (family.recursion, family.channel) in COVERED[saturation]:
        return None
    if saturation == "smooth" and family.channel == "known-gain":
        why = "with a known gain the smooth model leaves (1 - h) e_n ubar in V', of no sign (no exact certificate)"
    else:
        why = f"the {family.recursion} recursion is outside the strategy's derivation"
    covered = sorted(f for f in _covered_families() if (f[1], f[2]) in COVERED[saturation])
    return (f"law family {family.name} cannot take saturation: {saturation}: {why}; "
            f"use it with one of: {', '.join(f[0] for f in covered)}")


def _covered_families() -> list[tuple[str, str, str]]:
    from synth.families import families
    return [(f.name, f.recursion, f.channel) for f in families().values()]


def saturated(family: Family, saturation: str) -> Family:
    """``family`` under ``saturation`` ("" : itself): its states, steps and certificate
    (:func:`synth.families.of` caches it by name)."""
    if not saturation:
        return family
    reason = refusal(family, saturation)
    if reason is not None:
        raise ValueError(reason)
    cf = family.recursion == "command-filtered"
    text, tex = _CF_CERTIFICATE if cf else _CERTIFICATES[(saturation, family.channel)]
    states = family.states + (("w",) if saturation == "auxiliary" and "w" not in family.states else ())
    return replace(family, saturation=saturation, states=states,
                   steps=family.steps + (_CF_STEPS if cf else _STEPS[saturation]),
                   certificate=text, certificate_tex=tex,
                   summary=f"{family.summary}; saturation: {saturation}")
