"""The paper's law (the default): PPC transform, tuning functions, Nussbaum gain."""

from synth.families.base import Family

FAMILY = Family(
    name="paper",
    summary="the paper's law: PPC transform, tuning functions, Nussbaum gain",
    transform="ppc",
    channel="nussbaum",
    states=("yhat", "theta_hat", "chi"),
    steps=("zeta = (x_1 - yhat)/beta_2, e_1 = ln((1+zeta)/(1-zeta)), mu = 2/(beta_2 (1-zeta^2))",
           "steps 2..n: the tuning-function recursion (Table I, corrected)",
           "u = N(chi) ubar, chi' = e_n ubar (mu e_1 ubar at n = 1), thhat' = Gamma tau_n"),
    certificate="V' = (g N(chi) + 1) chi' - sum_k c_k e_k^2",
    certificate_tex=r"\dot V_i = (g_i N(\chi_i) + 1) \dot\chi_i - \sum_k c_{i,k} e_{i,k}^2",
)
