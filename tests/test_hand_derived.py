"""Laws derived by hand, compared with synth.derive.

Every partial derivative below is written out with pen-and-paper calculus in plain
math (no SymPy, no CasADi differentiation). The notation is that of docs/paper-corrections.md:
zeta = (x1 - yhat)/beta, e1 = ln((1+zeta)/(1-zeta)), mu = 2/(beta (1-zeta^2)); b0, b1,
b2, b3 are beta_2 and its derivatives; y0, y1, y2 are yhat, yhat', yhat''.

Two facts used throughout (write Q = e1/mu = (b0/2) e1 (1 - zeta^2)):
  de1/dzeta = 2/(1-zeta^2),   dQ/dzeta = (b0/2)(2 - 2 zeta e1) = b0 (1 - zeta e1),
  dzeta/dx1 = 1/b0,   dzeta/dyhat = -1/b0,   dzeta/db0 = -zeta/b0,
so with w = 1 - zeta e1: dQ/dx1 = w, dQ/dyhat = -w, dQ/db0 = e1 (1-zeta^2)/2 - zeta w.
"""

from __future__ import annotations

import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import synth
from synth.law.backstepping import derive, tracking_law
from synth.spec.model import loads_spec

SPECS = Path(__file__).resolve().parent.parent / "specs"
POINTS = 150
RTOL = 1e-10


def close(got, want, what):
    got, want = np.asarray(got, float).ravel(), np.asarray(want, float).ravel()
    assert got.shape == want.shape, (got.shape, want.shape)
    scale = np.maximum(np.abs(want), 1e-12 * max(1.0, np.max(np.abs(want))))
    err = np.max(np.abs(got - want) / scale)
    assert err < RTOL, f"{what}: relative error {err:.3e} (got {got}, want {want})"


def differs(got, want):
    got, want = np.asarray(got, float).ravel(), np.asarray(want, float).ravel()
    assert got.shape == want.shape, (got.shape, want.shape)
    return np.max(np.abs(got - want) / np.maximum(np.abs(want), 1e-12)) > 1e-6


def performance(p0, pinf, iota, t, j):
    """p^(j)(t) of p(t) = (p0 - pinf) e^{-iota t} + pinf: each derivative brings a factor -iota."""
    return (p0 - pinf) * (-iota) ** j * math.exp(-iota * t) + (pinf if j == 0 else 0.0)


def nussbaum(chi):
    return math.exp(chi ** 2) * math.sin(math.pi * chi / 2)


def casadi_intermediates(design, agent, order_of_partials):
    """derive's own intermediate quantities (tracking_law) as a Function of the raw inputs.

    Outputs: zeta, mu, e, alpha, d alpha_k/d(x, yhat, beta, thhat) for k = 1..n-1,
    omega_k, tau_k, ubar, u, chi_dot, theta_hat_dot."""
    law = tracking_law(design.n, agent.d, agent.phi, agent.c, agent.gamma, design.nussbaum)
    s = law.sym
    allv = ca.vertcat(s.x, s.yhat, s.beta, s.theta_hat)
    grads = [ca.gradient(a, allv) for a in law.alpha[:order_of_partials]]
    outs = [law.zeta, law.mu, ca.vertcat(*law.e), ca.vertcat(*law.alpha) if law.alpha else ca.SX(0, 1),
            ca.vertcat(*grads) if grads else ca.SX(0, 1), ca.vertcat(*law.omega), ca.vertcat(*law.tau),
            law.ubar, law.u, law.chi_dot, law.theta_hat_dot]
    return ca.Function("inter", [s.x, s.yhat, s.nu, s.beta, s.theta_hat, s.chi], outs)


# ============================================================================ n = 2, the paper

def paper_law_by_hand(agent_no, c, g, x, yhat, beta, th, chi, nu, flip=None):
    """The n = 2 law of the paper's agents, written out by hand.

    phi_1 = sin x1;  phi_2 = x2 (agents 1, 2) or x1 x2 (agents 3, 4);  d = 1;  c_1 = c_2 = c;
    Gamma = g. ``flip`` deliberately breaks one term, to prove this test can fail.
    """
    x1, x2 = x
    y0, y1 = yhat
    b0, b1, b2 = beta
    zeta = (x1 - y0) / b0
    e1 = math.log((1 + zeta) / (1 - zeta))
    mu = 2 / (b0 * (1 - zeta ** 2))
    w = 1 - zeta * e1
    Q = e1 / mu                                            # = (b0/2) e1 (1 - zeta^2)
    phi1, dphi1_dx1 = math.sin(x1), math.cos(x1)

    # alpha_1 = -c e1/mu - thhat sin x1 + zeta b1
    alpha1 = -c * Q - th * phi1 + zeta * b1
    # d alpha_1/dx1: -c dQ/dx1 - thhat cos x1 + b1 dzeta/dx1
    A_x1 = -c * w - th * dphi1_dx1 + b1 / b0
    # d alpha_1/dyhat: only zeta depends on yhat, dzeta/dyhat = -1/b0
    A_y0 = c * w - b1 / b0
    # d alpha_1/db0: Q depends on b0 explicitly and through zeta; zeta b1 through zeta
    A_b0 = -c * (e1 * (1 - zeta ** 2) / 2 - zeta * w) - zeta * b1 / b0
    # d alpha_1/db1 = zeta;  d alpha_1/dthhat = -sin x1
    A_b1 = zeta
    A_th = -phi1

    # step 2 = n: e_2, omega_2, tau_2
    phi2 = x2 if agent_no in (1, 2) else x1 * x2
    e2 = x2 - alpha1 - y1
    omega2 = phi2 - A_x1 * phi1
    tau1 = mu * e1 * phi1
    tau2 = tau1 + omega2 * e2
    # d/dt alpha_1 without its theta and thhat parts: x1' -> x2, yhat' = y1, beta^(j)' = beta^(j+1)
    known = A_x1 * x2 + A_y0 * y1 + A_b0 * b1 + A_b1 * b2
    couple = mu * e1                        # n = 2: the coupling is mu e1, not e1 (docs/paper-corrections.md)
    if flip == "couple":
        couple = e1
    if flip == "known":
        known = A_x1 * x2 + A_b0 * b1 + A_b1 * b2       # the yhat' term forgotten
    # ubar = c e2 + mu e1 + thhat omega2 - known - (d alpha_1/dthhat) g tau2 - nu   (no cross term at n = 2)
    ubar = c * e2 + couple + th * omega2 - known - A_th * g * tau2 - nu
    u = nussbaum(chi) * ubar
    return dict(zeta=zeta, mu=mu, e=[e1, e2], alpha=[alpha1],
                partials=[A_x1, 0.0, A_y0, 0.0, A_b0, A_b1, 0.0, A_th],   # wrt (x1 x2 yh y1 b0 b1 b2 th)
                omega=[phi1, omega2], tau=[tau1, tau2], ubar=ubar, u=u, chi_dot=e2 * ubar,
                theta_hat_dot=g * tau2)


def paper_filter_by_hand(agent_no, t, yhat, y_nbr):
    """nu_i of the paper's network: 1 and 2 hear 3, 4 hears 2, 3 is pinned to y0 = sin t.

    n = 2: z = sum_j (yhat_i - yhat_j) + b (yhat_i - y0), z' likewise with the derivatives;
    zbar = C(1,0) z' + C(1,1) lambda z = z' + 2 z; rho = 1.97 e^{-t} + 0.03; c_i = 4.
    """
    y0, y1 = yhat
    if agent_no == 3:
        z, zd = y0 - math.sin(t), y1 - math.cos(t)
    else:
        z, zd = y0 - y_nbr[0], y1 - y_nbr[1]
    zbar = zd + 2 * z
    rho = 1.97 * math.exp(-t) + 0.03
    zf = zbar / rho
    nu = -(4 / rho) * math.log((1 + zf) / (1 - zf)) / (1 - zf ** 2)   # M O (eqs. 9, 12)
    return nu, zbar, zf


@pytest.fixture(scope="module")
def paper():
    design = synth.load_spec(SPECS / "paper.yaml").at_order()
    return design, derive(design)


def test_paper_gains_are_the_ones_written_here(paper):
    design, _ = paper
    assert [a.c for a in design.agents] == [(1, 1), (2, 2), (1.5, 1.5), (1.2, 1.2)]
    assert [a.gamma[0][0] for a in design.agents] == [0.5, 0.1, 2, 0.5]
    assert [a.neighbors for a in design.agents] == [((2, 1.0),), ((2, 1.0),), (), ((1, 1.0),)]
    assert [a.b for a in design.agents] == [0, 0, 1, 0]


@pytest.mark.parametrize("agent_no", [1, 2, 3, 4])
def test_paper_agent_by_hand(paper, agent_no):
    design, law = paper
    agent = design.agents[agent_no - 1]
    c, g = agent.c[0], agent.gamma[0][0]
    inter = casadi_intermediates(design, agent, 1)
    control, filt = law.agents[agent_no - 1].control, law.agents[agent_no - 1].filter
    rng = np.random.default_rng(20 + agent_no)
    caught = set()
    for _ in range(POINTS):
        # raw law: beta, beta', beta'' as independent inputs
        beta = rng.uniform(0.05, 2.5, size=3) * np.array([1, -1, 1])
        yhat = rng.normal(size=2)
        x = np.array([yhat[0] + beta[0] * rng.uniform(-0.95, 0.95), rng.normal()])
        th, chi, nu = rng.normal(), rng.normal(), rng.normal()
        hand = paper_law_by_hand(agent_no, c, g, x, yhat, beta, th, chi, nu)
        out = inter(x, yhat, nu, beta, [th], chi)
        close(hand["zeta"], out[0], "zeta")
        close(hand["mu"], out[1], "mu")
        close(hand["e"], out[2], "e_1, e_2")
        close(hand["alpha"], out[3], "alpha_1")
        close(hand["partials"], out[4], "d alpha_1/d(x1, x2, yhat, yhat', beta, beta', beta'', thhat)")
        close(hand["omega"], out[5], "omega_1, omega_2")
        close(hand["tau"], out[6], "tau_1, tau_2")
        close(hand["ubar"], out[7], "ubar")
        close(hand["u"], out[8], "u")
        close(hand["chi_dot"], out[9], "chi_dot")
        close(hand["theta_hat_dot"], out[10], "theta_hat_dot")
        for flip in ("couple", "known"):
            if differs(paper_law_by_hand(agent_no, c, g, x, yhat, beta, th, chi, nu, flip)["ubar"], out[7]):
                caught.add(flip)

        # the deployed law: beta_2(t) = 2.37 e^{-t} + 0.03 and its derivatives in closed form
        t = rng.uniform(0, 4)
        bt = [performance(2.4, 0.03, 1.0, t, j) for j in range(3)]
        x[0] = yhat[0] + bt[0] * rng.uniform(-0.95, 0.95)
        hand = paper_law_by_hand(agent_no, c, g, x, yhat, bt, th, chi, nu)
        u, ubar, chi_dot, thd, e, alpha, zeta = control(t, x, yhat, [th], chi, nu)
        for key, val in (("u", u), ("ubar", ubar), ("chi_dot", chi_dot), ("theta_hat_dot", thd),
                         ("e", e), ("alpha", alpha), ("zeta", zeta)):
            close(hand[key], val, f"control {key}")

        # the filter nu_i, near consensus so that |zbar/rho| < 1
        rho = 1.97 * math.exp(-t) + 0.03
        y_nbr = rng.normal(size=2)
        lead = np.array([math.sin(t), math.cos(t)]) if agent_no == 3 else y_nbr
        fy = lead + 0.2 * rho * rng.uniform(-1, 1, size=2)
        nb = y_nbr if agent_no != 3 else np.zeros(0)
        hand_f = paper_filter_by_hand(agent_no, t, fy, y_nbr)
        close(hand_f, np.array([float(v) for v in filt(t, fy, nb)]), "filter (nu, zbar, zeta_filter)")
    assert caught == {"couple", "known"}, "a deliberately wrong law went unnoticed"


# ============================================================================ n = 3, a simple plant

SIMPLE3 = """
name: simple3
order: 3
leader: sin(t)
performance:
  rho:   {p0: 2.0, pinf: 0.05}
  beta2: {p0: 1.5, pinf: 0.1}
  iota: 0.5
  lambda: 2
agents:
  - {name: one, d: 1, phi: {1: [x1], 2: [0], 3: [0]}, c: [1, 2, 3], gamma: 0.5, filter_c: 4}
graph:
  leader: {one: 1}
"""
C1, C2, C3, G = 1.0, 2.0, 3.0, 0.5
# The order of derive's raw inputs (x[3], yhat[3], beta[4], thhat[1]), so gradients line up.
VARS = ("x1", "x2", "x3", "y0", "y1", "y2", "b0", "b1", "b2", "b3", "th")


def simple3_by_hand(x, yhat, beta, th, chi, nu, flip=None):
    """n = 3, d = 1, phi_1 = x1, phi_2 = phi_3 = 0, c = (1, 2, 3), Gamma = 0.5, by hand.

    Returns every intermediate and the partials of alpha_1 and alpha_2 with respect to
    the variables in VARS (zero where a quantity does not depend on the variable).
    """
    x1, x2, x3 = x
    y0, y1, y2 = yhat
    b0, b1, b2, b3 = beta
    zeta = (x1 - y0) / b0
    s = 1 - zeta ** 2
    e1 = math.log((1 + zeta) / (1 - zeta))
    mu = 2 / (b0 * s)
    w = 1 - zeta * e1
    idx = {v: i for i, v in enumerate(VARS)}

    def unit(v):                            # d(variable)/d(v) as a vector over VARS
        r = np.zeros(len(VARS))
        r[idx[v]] = 1.0
        return r

    # first derivatives of the step-1 building blocks
    d_zeta = (unit("x1") - unit("y0") - zeta * unit("b0")) / b0
    d_e1 = (2 / s) * d_zeta                                   # de1/dzeta = 2/(1-zeta^2)
    # mu = 2/(b0 s): dmu/dzeta = 4 zeta/(b0 s^2), dmu/db0 (explicit) = -mu/b0
    d_mu = 4 * zeta / (b0 * s ** 2) * d_zeta - mu / b0 * unit("b0")
    # w = 1 - zeta e1: dw/dzeta = -(e1 + zeta de1/dzeta)
    dw_dzeta = -(e1 + 2 * zeta / s)
    d_w = dw_dzeta * d_zeta
    d_b1_over_b0 = unit("b1") / b0 - b1 / b0 ** 2 * unit("b0")

    # ---- step 1: alpha_1 = -c1 e1/mu - thhat x1 + zeta b1
    alpha1 = -C1 * e1 / mu - th * x1 + zeta * b1
    A = np.zeros(len(VARS))                                   # d alpha_1 / d VARS
    A[idx["x1"]] = -C1 * w - th + b1 / b0
    A[idx["y0"]] = C1 * w - b1 / b0
    R = e1 * s / 2 - zeta * w                                 # dQ/db0 with Q = e1/mu
    A[idx["b0"]] = -C1 * R - zeta * b1 / b0
    A[idx["b1"]] = zeta
    A[idx["th"]] = -x1
    # second derivatives of alpha_1: one row per first partial, differentiated by hand
    dA_x1 = -C1 * d_w - unit("th") + d_b1_over_b0             # d(-c1 w - th + b1/b0)
    dA_y0 = C1 * d_w - d_b1_over_b0                           # d(c1 w - b1/b0)
    # dR/dzeta = e1'(s/2) - zeta e1 - w - zeta w' = 1 - zeta e1 - w - zeta w' = -zeta w'
    d_R = -zeta * dw_dzeta * d_zeta
    dA_b0 = -C1 * d_R - (d_zeta * b1 / b0 + zeta * d_b1_over_b0)
    dA_b1 = d_zeta
    dA_th = -unit("x1")

    # ---- step 2: e2, omega2, tau2, alpha_2
    e2 = x2 - alpha1 - y1
    d_e2 = unit("x2") - A - unit("y1")
    omega2 = 0.0 - A[idx["x1"]] * x1                          # phi_2 - (dalpha_1/dx1) phi_1
    d_omega2 = -dA_x1 * x1 - A[idx["x1"]] * unit("x1")
    tau1 = mu * e1 * x1
    d_mue1 = d_mu * e1 + mu * d_e1
    d_tau1 = d_mue1 * x1 + mu * e1 * unit("x1")
    tau2 = tau1 + omega2 * e2
    d_tau2 = d_tau1 + d_omega2 * e2 + omega2 * d_e2
    known2 = A[idx["x1"]] * x2 + A[idx["y0"]] * y1 + A[idx["b0"]] * b1 + A[idx["b1"]] * b2
    d_known2 = (dA_x1 * x2 + A[idx["x1"]] * unit("x2") + dA_y0 * y1 + A[idx["y0"]] * unit("y1")
                + dA_b0 * b1 + A[idx["b0"]] * unit("b1") + dA_b1 * b2 + A[idx["b1"]] * unit("b2"))
    # alpha_2 = -c2 e2 - mu e1 - thhat omega2 + known2 + (dalpha_1/dthhat) G tau2   (no cross term yet)
    alpha2 = -C2 * e2 - mu * e1 - th * omega2 + known2 + A[idx["th"]] * G * tau2
    B = (-C2 * d_e2 - d_mue1 - (unit("th") * omega2 + th * d_omega2) + d_known2
         + G * (dA_th * tau2 + A[idx["th"]] * d_tau2))        # d alpha_2 / d VARS

    # ---- step 3 = n: e3, omega3, tau3, ubar
    e3 = x3 - alpha2 - y2
    omega3 = 0.0 - B[idx["x1"]] * x1 - B[idx["x2"]] * 0.0     # phi_3 - sum_j (dalpha_2/dx_j) phi_j
    tau3 = tau2 + omega3 * e3
    known3 = (B[idx["x1"]] * x2 + B[idx["x2"]] * x3 + B[idx["y0"]] * y1 + B[idx["y1"]] * y2
              + B[idx["b0"]] * b1 + B[idx["b1"]] * b2 + B[idx["b2"]] * b3)
    cross3 = A[idx["th"]] * G * omega3 * e2                   # (dalpha_1/dthhat) Gamma omega_3 e_2
    if flip == "cross":
        cross3 = -cross3                                      # the paper's printed (wrong) sign
    # ubar = c3 e3 + e2 + thhat omega3 - known3 - (dalpha_2/dthhat) G tau3 - cross3 - nu
    ubar = C3 * e3 + e2 + th * omega3 - known3 - B[idx["th"]] * G * tau3 - cross3 - nu
    u = nussbaum(chi) * ubar
    return dict(zeta=zeta, mu=mu, e=[e1, e2, e3], alpha=[alpha1, alpha2], A=A, B=B,
                omega=[x1, omega2, omega3], tau=[tau1, tau2, tau3], ubar=ubar, u=u,
                chi_dot=e3 * ubar, theta_hat_dot=G * tau3)


def test_simple3_by_hand():
    design = loads_spec(SIMPLE3, "simple3.yaml").at_order()
    law = derive(design)
    inter = casadi_intermediates(design, design.agents[0], 2)
    control, filt = law.agents[0].control, law.agents[0].filter
    rng = np.random.default_rng(33)
    caught = 0
    for _ in range(POINTS):
        beta = rng.uniform(0.1, 1.5, size=4) * np.array([1, -1, 1, -1])
        yhat = rng.normal(scale=0.7, size=3)
        x = rng.normal(scale=0.7, size=3)
        x[0] = yhat[0] + beta[0] * rng.uniform(-0.95, 0.95)
        th, chi, nu = rng.normal(), rng.normal(), rng.normal()
        hand = simple3_by_hand(x, yhat, beta, th, chi, nu)
        out = inter(x, yhat, nu, beta, [th], chi)
        close(hand["zeta"], out[0], "zeta")
        close(hand["mu"], out[1], "mu")
        close(hand["e"], out[2], "e_1..e_3")
        close(hand["alpha"], out[3], "alpha_1, alpha_2")
        grads = np.asarray(out[4]).ravel()            # [d alpha_1/d all; d alpha_2/d all]
        close(hand["A"], grads[:11], "partials of alpha_1")
        close(hand["B"], grads[11:], "partials of alpha_2")
        close(hand["omega"], out[5], "omega_1..omega_3")
        close(hand["tau"], out[6], "tau_1..tau_3")
        close(hand["ubar"], out[7], "ubar")
        close(hand["u"], out[8], "u")
        close(hand["chi_dot"], out[9], "chi_dot")
        close(hand["theta_hat_dot"], out[10], "theta_hat_dot")
        caught += differs(simple3_by_hand(x, yhat, beta, th, chi, nu, flip="cross")["ubar"], out[7])

        # the deployed law at time t, and the filter (pinned, y0 = sin t):
        # zbar = z'' + 2 lambda z' + lambda^2 z, z^(m) = yhat^(m) - y0^(m), rho = 1.95 e^{-t/2} + 0.05
        t = rng.uniform(0, 4)
        bt = [performance(1.5, 0.1, 0.5, t, j) for j in range(4)]
        x[0] = yhat[0] + bt[0] * rng.uniform(-0.95, 0.95)
        hand = simple3_by_hand(x, yhat, bt, th, chi, nu)
        u, ubar, chi_dot, thd, e, alpha, zeta = control(t, x, yhat, [th], chi, nu)
        for key, val in (("u", u), ("ubar", ubar), ("chi_dot", chi_dot), ("theta_hat_dot", thd),
                         ("e", e), ("alpha", alpha), ("zeta", zeta)):
            close(hand[key], val, f"control {key}")
        rho = 1.95 * math.exp(-0.5 * t) + 0.05
        y0d = np.array([math.sin(t), math.cos(t), -math.sin(t)])
        fy = y0d + 0.05 * rho * rng.uniform(-1, 1, size=3)
        z = fy - y0d
        zbar = z[2] + 2 * 2 * z[1] + 2 ** 2 * z[0]
        zf = zbar / rho
        nu_hand = -(4 / rho) * math.log((1 + zf) / (1 - zf)) / (1 - zf ** 2)   # M O (eqs. 9, 12)
        close([nu_hand, zbar, zf], np.array([float(v) for v in filt(t, fy, np.zeros(0))]), "filter")
    assert caught == POINTS, f"the flipped cross term went unnoticed at {POINTS - caught} points"
