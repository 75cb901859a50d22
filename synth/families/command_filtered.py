"""Command-filtered backstepping: Farrell, Polycarpou, Sharma and Dong (IEEE TAC 54(6), 2009).

Why the certificate reads as it does (plant x_k' = x_{k+1} + theta^T phi_k, x_n' = g u + theta^T phi_n):
with ztilde_k = x_k - x_k^c, xi_n = 0 and v_k = ztilde_k - xi_k, the raw virtual controls and the
compensators below give v_k' = -c_k v_k + theta_tilde^T phi_k + v_{k+1} - v_{k-1} (k < n; v_0 = 0) and
v_n' = -c_n v_n + theta_tilde^T phi_n - v_{n-1} + (g - b) u. The couplings cancel in pairs, and the
update law cancels theta_tilde: V' = -sum c_k v_k^2 + v_n (g - b) u. The filter's own error
x_{k+1}^c - alpha_k^0 never appears in V': it is the compensators' input.
"""

from synth.families.base import Family

FAMILY = Family(
    name="command-filtered",
    summary="command-filtered backstepping (Farrell, Polycarpou, Sharma, Dong 2009), known gain b_i",
    transform="identity",
    channel="known-gain",
    states=("yhat", "theta_hat", "w"),
    steps=("x_1^c = yhat, xdot_1^c = yhat'; ztilde_k = x_k - x_k^c, v_k = ztilde_k - xi_k (xi_n = 0, v_0 = 0)",
           "alpha_k^0 = -c_k ztilde_k - thhat^T phi_k + xdot_k^c - v_{k-1}, k = 1..n-1",
           "command filter: x_{k+1}^c'' = omega_n^2 (alpha_k^0 - x_{k+1}^c) - 2 zeta omega_n x_{k+1}^c'",
           "compensator: xi_k' = -c_k xi_k + xi_{k+1} + (x_{k+1}^c - alpha_k^0)",
           "u = (-c_n ztilde_n - thhat^T phi_n + xdot_n^c - v_{n-1}) / b_i(x, t), "
           "thhat' = Gamma sum_k phi_k v_k"),
    certificate="V = 1/2 sum_k v_k^2 + 1/2 theta_tilde^T Gamma^-1 theta_tilde: "
                "V' = -sum_k c_k v_k^2 when g = b",
    certificate_tex=r"V_i = \tfrac12 \sum_k v_{i,k}^2 + \tfrac12 \tilde\theta_i^\top \Gamma_i^{-1} \tilde\theta_i:"
                    r"\quad \dot V_i = -\sum_k c_{i,k} v_{i,k}^2 \quad (g_i = b_i)",
    params={"omega_n": 50.0, "zeta": 1.0},
    recursion="command-filtered",
    positive=("omega_n", "zeta"),
    step_states=("x_c", "x_c_dot", "xi"),
    meanings={"omega_n": "natural frequency of each second-order command filter, rad/s (> 0); well above "
                         "the loop's bandwidth",
              "zeta": "damping ratio of each command filter (> 0; 1 is critically damped)"},
)
