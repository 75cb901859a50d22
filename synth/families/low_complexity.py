"""The low-complexity prescribed-performance law: Bechlioulis and Rovithakis (Automatica 2014)."""

from synth.families.base import Family

FAMILY = Family(
    name="low-complexity",
    summary="low-complexity prescribed performance (Bechlioulis and Rovithakis 2014): no derivatives, "
            "no estimator, known sign",
    transform="funnels",
    channel="known-sign",
    states=("yhat",),
    steps=("xi_1 = (x_1 - yhat)/rho_1(t), xi_k = (x_k - alpha_{k-1})/rho_k(t)",
           "eps_k = ln((1+xi_k)/(1-xi_k)), alpha_k = -c_k eps_k",
           "u = sigma * alpha_n, sigma the known sign of g: sign(gain:) where the agent gives one, else direction"),
    certificate="none algebraic: every funnel |xi_k| < 1 is checked in closed loop",
    certificate_tex=r"|\xi_{i,k}(t)| < 1 \text{ for every step } k \text{ (checked in closed loop)}",
    params={"direction": 1.0},
    recursion="low-complexity",
    takes_funnels=True,
    meanings={"direction": "the known sign of every g_i, 1 or -1, used for an agent without gain: "
                           "(an agent's gain: gives its own sign)"},
)
