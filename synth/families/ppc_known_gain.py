"""The paper's prescribed-performance transform with a known gain: the funnel without Nussbaum."""

from synth.families.base import Family

FAMILY = Family(
    name="ppc-known-gain",
    summary="the paper's PPC transform with a known gain b_i",
    transform="ppc",
    channel="known-gain",
    states=("yhat", "theta_hat"),
    steps=("zeta = (x_1 - yhat)/beta_2, e_1 = ln((1+zeta)/(1-zeta)), mu = 2/(beta_2 (1-zeta^2))",
           "steps 2..n: the tuning-function recursion",
           "u = -ubar / b_i(x, t), thhat' = Gamma tau_n"),
    certificate="V' = -sum_k c_k e_k^2 when g = b",
    certificate_tex=r"\dot V_i = -\sum_k c_{i,k} e_{i,k}^2 \quad (g_i = b_i)",
)
