"""Tuning functions with the Nussbaum gain and no funnel: the unknown control direction alone."""

from synth.families.base import Family

FAMILY = Family(
    name="nussbaum",
    summary="tuning functions with the Nussbaum gain, no funnel (e_1 = x_1 - yhat)",
    transform="identity",
    channel="nussbaum",
    states=("yhat", "theta_hat", "chi"),
    steps=("e_1 = x_1 - yhat, mu = 1",
           "steps 2..n: the tuning-function recursion",
           "u = N(chi) ubar, chi' = e_n ubar (mu e_1 ubar at n = 1), thhat' = Gamma tau_n"),
    certificate="V' = (g N(chi) + 1) chi' - sum_k c_k e_k^2",
    certificate_tex=r"\dot V_i = (g_i N(\chi_i) + 1) \dot\chi_i - \sum_k c_{i,k} e_{i,k}^2",
)
