"""Tuning functions with a known gain: Krstic, Kanellakopoulos and Kokotovic (1995), ch. 4."""

from synth.families.base import Family

FAMILY = Family(
    name="tuning-functions",
    summary="tuning functions (Krstic, Kanellakopoulos, Kokotovic 1995), known gain b_i",
    transform="identity",
    channel="known-gain",
    states=("yhat", "theta_hat"),
    steps=("e_1 = x_1 - yhat, mu = 1",
           "steps 2..n: the tuning-function recursion",
           "u = -ubar / b_i(x, t), thhat' = Gamma tau_n"),
    certificate="V' = -sum_k c_k e_k^2 when g = b",
    certificate_tex=r"\dot V_i = -\sum_k c_{i,k} e_{i,k}^2 \quad (g_i = b_i)",
)
