"""The adaptive backstepping law of the paper, derived in CasADi SX for any order n.

Notation (paper, Table I, with the misprints corrected as in docs/paper-corrections.md):

* ``yhat^(m)``: the filter states (eq. 1); ``nu``: the filter input, ``yhat^(n) = nu``.
* ``beta^(j)``: the tracking performance function beta_2 and its derivatives; the law
  treats them as independent inputs with d/dt beta^(j) = beta^(j+1).
* ``zeta = eps / beta``, ``eps = x_1 - yhat``: the normalised tracking error.
* ``e_1 = ln((1+zeta)/(1-zeta))``, ``mu = 2/(beta (1-zeta^2))``: the PPC transform.
* ``alpha_k``: virtual controls; ``e_k = x_k - alpha_{k-1} - yhat^(k-1)``.
* ``omega_k``: the regressor seen by step k; ``tau_k``: the tuning functions.
* ``ubar``: the control before the Nussbaum gain; ``u = N(chi) ubar``,
  ``chi' = e_n ubar`` (``mu e_1 ubar`` for n = 1), ``thhat' = Gamma tau_n``.

Performance: every step takes exactly one reverse-mode gradient of alpha_{k-1}
with respect to all its arguments and slices the partials out of it, and every
expression is built on the shared SX graph of the previous steps. This keeps the
growth of the law near 3x per order instead of the 10x of one derivative per
variable.
"""

from __future__ import annotations

from collections.abc import Iterable
from math import comb

import casadi as ca

from synth.families import of as family_of
from synth.families.saturation import C_LAMBDA, C_LAMBDA_DEFAULT
from synth.law import budget
from synth.law.command_filtered import command_filtered_law
from synth.law.records import AgentLaw, DerivedLaw, Symbols, TrackingLaw
from synth.law.saturation import saturate
from synth.law.strategies import CHANNELS, NUSSBAUM, PPC, TRANSFORMS, Channel, Transform
from synth.spec import expr as ex
from synth.spec.model import Agent, Design

CONTROL_INPUTS = ("t", "x", "yhat", "theta_hat", "chi", "nu")
CONTROL_OUTPUTS = ("u", "ubar", "chi_dot", "theta_hat_dot", "e", "alpha", "zeta_track")
RAW_INPUTS = ("x", "yhat", "nu", "beta", "theta_hat", "chi", "t")
FILTER_INPUTS = ("t", "yhat", "y_nbr")
# The filter kernel of a pinned agent under `leader: input`: y0 = (y0, y0', ..., y0^(n)).
FILTER_INPUTS_Y0 = ("t", "y0", "yhat", "y_nbr")
FILTER_OUTPUTS = ("nu", "zbar", "zeta_filter")


def derive(design: Design) -> DerivedLaw:
    """Derive the law of every agent of ``design``: the one derivation of a run.

    Parameters
    ----------
    design : Design
        A validated spec at a fixed order n (``PlantSpec.at_order``; the package-level
        :func:`synth.derive` also takes a path or a ``PlantSpec``).

    Returns
    -------
    DerivedLaw
        CasADi Functions per agent, the hand-off to code generation and simulation.
    """
    if not isinstance(design, Design):
        raise TypeError(f"derive() takes a Design, not {type(design).__name__}; use synth.derive() "
                        "or PlantSpec.at_order() to fix the order first")
    # Refuse a law predicted too large before spending minutes and gigabytes on it.
    family = family_of(design.law, design.law_saturation)
    keyed = family.reads_gain
    limit = bool(design.law_saturation)       # a limit-aware law reads each agent's own u_max
    budget.check(design.n, [key[0] for key in {_control_key(a, keyed, design.u_max if limit else None)
                                              for a in design.agents}])
    # Agents with the same regressors and gains share one control kernel, and agents with the
    # same in-weights, pinning and filter gain share one filter kernel: one C function each,
    # which keeps large networks cheap to derive and to compile.
    controls: dict[tuple, tuple[ca.Function, ca.Function, ca.Function | None]] = {}
    filters: dict[tuple, tuple[ca.Function, ca.Function]] = {}
    agents = []
    for a in design.agents:
        ckey = _control_key(a, keyed, design.u_max if limit else None)
        if ckey not in controls:
            controls[ckey] = _control_functions(design, a, f"control_k{len(controls)}")
        weights = tuple(w for _, w in a.neighbors)
        fkey = (weights, a.b, a.filter_c)
        if fkey not in filters:
            filters[fkey] = _filter_function(design, a, f"filter_k{len(filters)}")
        control_raw, control, w0 = controls[ckey]
        kernel, closed = filters[fkey]
        agents.append(AgentLaw(index=a.index, name=a.name, n=design.n, d=a.d,
                               neighbors=tuple(j for j, _ in a.neighbors), weights=weights, b=a.b,
                               c=a.c, gamma=a.gamma, filter=closed, control=control,
                               control_raw=control_raw, filter_kernel=kernel,
                               y0_input=bool(a.b and design.leader_input),
                               has_chi=family.has_chi, adapts=family.adapts, nw=family.nw(design.n),
                               w0=w0))
    return DerivedLaw(design=design, agents=tuple(agents))


def _control_key(a: Agent, with_gain: bool = False, u_max: float | None = None) -> tuple:
    """Agents with equal keys share one control kernel (and equal gains, when the law reads them;
    equal actuator limits, when a saturation strategy reads them: ``u_max`` the global limit)."""
    key = (a.d, a.phi_source, a.c, a.gamma) + ((a.gain_source,) if with_gain else ())
    return key + ((_limit_of(a, u_max),) if u_max is not None else ())


def _limit_of(a: Agent, u_max: float | None) -> float | None:
    """Agent ``a``'s actuator limit: its own ``agents[i].u_max``, else the global one."""
    return a.u_max if a.u_max is not None else u_max


# ----------------------------------------------------------------------------- tracking law

# long: Table I's recursion kept whole: step k reads the e, tau and dalpha/dthhat lists of every earlier step.
def tracking_law(n: int, d: int, phi: Iterable[Iterable[ex.Expr]], c: tuple[float, ...],
                 gamma: tuple[tuple[float, ...], ...], nussbaum: ex.Expr, *,
                 transform: Transform = PPC, channel: Channel = NUSSBAUM,
                 gain: ex.Expr | None = None) -> TrackingLaw:
    """Run the backstepping recursion of Table I (corrected) for one agent.

    ``transform`` picks step 1's error transform and ``channel`` how ubar becomes u
    (:mod:`synth.law.strategies`); the default is the paper's law. ``gain`` is the known
    gain b_i(x, t) of the known-gain channel.
    """
    x = ca.SX.sym("x", n)
    yhat = ca.SX.sym("yhat", n)
    nu = ca.SX.sym("nu")
    beta = ca.SX.sym("beta", n + 1)
    th = ca.SX.sym("theta_hat", d)
    chi = ca.SX.sym("chi")
    t = ca.SX.sym("t")
    G = ca.DM(gamma)
    env = {f"x{k + 1}": x[k] for k in range(n)}
    phis = [ca.vertcat(*[ex.to_casadi(p, env) for p in row]) for row in phi]

    # Step 1: the error transform of eps = x_1 - yhat, in its own auxiliary symbols (PPC:
    # zeta, e_1, mu) whose partials the transform gives in closed form.
    first = transform.first(x[0], yhat[0], beta)
    E, M, aux = first.e1, first.mu, list(first.aux)
    e = [E]
    alpha = [-c[0] * E / M - ca.dot(th, phis[0]) + first.drift]
    omega = [phis[0]]
    tau = [M * E * phis[0]]
    dalpha_dth: list = []          # d alpha_{j}/d thhat, j = 1..k-2, for the cross terms

    for k in range(2, n + 1):
        a = alpha[-1]
        # One reverse-mode gradient of alpha_{k-1} in all the variables it depends on.
        wrt = ca.vertcat(x[: k - 1], yhat[: k - 1], beta[:k], th, *aux)
        grad = ca.gradient(a, wrt)
        da_dx = [grad[j] for j in range(k - 1)]
        da_dy = [grad[k - 1 + j] for j in range(k - 1)]
        da_db = [grad[2 * (k - 1) + j] for j in range(k)]
        if aux:
            # The chain rule through the transform's symbols.
            da_dx[0], da_dy[0], da_db[0] = first.chain([grad[j - len(aux)] for j in range(len(aux))],
                                                       da_dx[0], da_dy[0], da_db[0])
        da_dx, da_dy, da_db = ca.vertcat(*da_dx), ca.vertcat(*da_dy), ca.vertcat(*da_db)
        da_dth = grad[2 * (k - 1) + k: 2 * (k - 1) + k + d]

        e_k = x[k - 1] - a - yhat[k - 1]
        om = phis[k - 1]
        for j in range(k - 1):
            om = om - da_dx[j] * phis[j]
        tau_k = tau[-1] + om * e_k
        # d/dt alpha_{k-1} minus its theta and thhat parts: x_j' -> x_{j+1},
        # yhat^(j)' = yhat^(j+1), beta^(j)' = beta^(j+1).
        known = ca.dot(da_dx, x[1:k]) + ca.dot(da_dy, yhat[1:k]) + ca.dot(da_db, beta[1:k + 1])
        couple = M * E if k == 2 else e[-1]
        G_om = ca.mtimes(G, om)
        cross = 0
        for j in range(2, k):          # sum_{j=2}^{k-1} (d alpha_{j-1}/d thhat) Gamma omega_k e_j
            cross = cross + ca.dot(dalpha_dth[j - 2], G_om) * e[j - 1]
        alpha_k = (-c[k - 1] * e_k - couple - ca.dot(th, om) + known
                   + ca.dot(da_dth, ca.mtimes(G, tau_k)) + cross)
        e.append(e_k)
        omega.append(om)
        tau.append(tau_k)
        alpha.append(alpha_k)
        dalpha_dth.append(da_dth)

    # ubar plays -alpha_n; yhat^(n) = nu enters e_n' with a minus sign.
    ubar = -alpha[-1] - nu
    b = None
    if channel.needs_gain:
        if gain is None:
            raise ValueError(f"the {channel.kind} channel needs the agent's gain")
        b = ex.to_casadi(gain, {**env, "t": t})
    u, chi_dot = channel.close(ubar, M * E if n == 1 else e[-1], chi, nussbaum, b)
    theta_hat_dot = ca.mtimes(G, tau[-1])

    zeta_s, mu_s = first.zeta, M
    if aux:
        flat = [first.zeta, M, ubar, u, chi_dot, theta_hat_dot] + e + alpha[:-1] + omega + tau
        flat = ca.substitute(flat, aux, list(first.values))
        zeta_s, mu_s, ubar, u, chi_dot, theta_hat_dot = flat[:6]
        rest = flat[6:]
        n_al = len(alpha) - 1
        e_s, rest = rest[:n], rest[n:]
        alpha_s, rest = rest[:n_al], rest[n_al:]
        omega_s, tau_s = rest[:n], rest[n:]
    else:
        e_s, alpha_s, omega_s, tau_s = e, alpha[:-1], omega, tau
    sym = Symbols(x=x, yhat=yhat, nu=nu, beta=beta, theta_hat=th, chi=chi, t=t)
    return TrackingLaw(sym=sym, zeta=zeta_s, mu=mu_s, e=e_s, alpha=alpha_s, omega=omega_s, tau=tau_s,
                       ubar=ubar, u=u, chi_dot=chi_dot, theta_hat_dot=theta_hat_dot)


def low_complexity_law(n: int, d: int, c: tuple[float, ...], funnels: Iterable, iota: float,
                       direction: float, gain: ex.Expr | None = None) -> TrackingLaw:
    """Bechlioulis and Rovithakis (2014), tracking yhat: xi_1 = (x_1 - yhat)/rho_1(t),
    xi_k = (x_k - alpha_{k-1})/rho_k(t), eps_k = ln((1+xi_k)/(1-xi_k)), alpha_k = -c_k eps_k and
    u = sigma * alpha_n. No derivative of anything, no estimator (theta_hat' = 0), no chi.

    sigma is the known sign of g: sign(b_i(x, t)) when the agent gives ``gain:`` (agents of one
    network may have opposite signs), else ``direction`` (law.direction, one for every agent).

    ``e`` holds eps_1..eps_n; ``zeta`` is the xi_k of largest magnitude, so the one funnel test
    of the C (|zeta| < 1) covers every step.
    """
    x = ca.SX.sym("x", n)
    yhat = ca.SX.sym("yhat", n)
    sym = Symbols(x=x, yhat=yhat, nu=ca.SX.sym("nu"), beta=ca.SX.sym("beta", n + 1),
                  theta_hat=ca.SX.sym("theta_hat", d), chi=ca.SX.sym("chi"), t=ca.SX.sym("t"))
    target = yhat[0]
    eps, alpha, xis = [], [], []
    for k, f in enumerate(funnels):
        rho = performance_derivatives(sym.t, f.p0, f.pinf, iota, 1)[0]
        xi = (x[k] - target) / rho
        eps.append(ca.log((1 + xi) / (1 - xi)))
        target = -c[k] * eps[-1]
        alpha.append(target)
        xis.append(xi)
    zeta = xis[0]
    for xi in xis[1:]:
        zeta = ca.if_else(ca.fabs(xi) > ca.fabs(zeta), xi, zeta)
    ubar = alpha[-1]
    sigma = (ca.sign(ex.to_casadi(gain, {**{f"x{k + 1}": x[k] for k in range(n)}, "t": sym.t}))
             if gain is not None else ca.SX(direction))
    return TrackingLaw(sym=sym, zeta=zeta, mu=ca.SX(1), e=eps, alpha=alpha[:-1], omega=[], tau=[],
                       ubar=ubar, u=sigma * ubar, chi_dot=ca.SX(0), theta_hat_dot=ca.SX.zeros(d, 1))


def performance_derivatives(t: ca.SX, p0: float, pinf: float, iota: float, count: int) -> ca.SX:
    """p(t), p'(t), ..., p^(count-1)(t) in closed form."""
    decay = (p0 - pinf) * ca.exp(-iota * t)
    return ca.vertcat(*[decay * (-iota) ** j + (pinf if j == 0 else 0) for j in range(count)])


def family_law(design: Design, a: Agent) -> TrackingLaw:
    """The tracking law of agent ``a`` under the design's family, as SX."""
    n = design.n
    family = family_of(design.law)
    params = dict(design.law_params)
    if family.recursion == "low-complexity":
        return low_complexity_law(n, a.d, a.c, design.law_funnels, design.iota, params.get("direction", 1.0),
                                  a.gain)
    if family.recursion == "command-filtered":
        return command_filtered_law(n, a.d, a.phi, a.c, a.gamma, a.gain, params["omega_n"], params["zeta"],
                                    _limit_of(a, design.u_max) if design.law_saturation == "auxiliary" else None)
    law = tracking_law(n, a.d, a.phi, a.c, a.gamma, design.nussbaum, transform=TRANSFORMS[family.transform],
                       channel=CHANNELS[family.channel], gain=a.gain)
    if not design.law_saturation:
        return law
    u_max = _limit_of(a, design.u_max)
    assert u_max is not None, "the spec parser refuses a saturation strategy without u_max"
    return saturate(law, design.law_saturation, u_max, params.get(C_LAMBDA, C_LAMBDA_DEFAULT),
                    nussbaum=family.has_chi)


def _control_functions(design: Design, a: Agent, name: str) -> tuple[ca.Function, ca.Function, ca.Function | None]:
    """(control_raw, control, w0); a law with extra states w takes w last and returns w_dot last."""
    n = design.n
    law = family_law(design, a)
    s = law.sym
    has_w = s.w.numel() > 0
    extra_in, extra_out = ([s.w], [law.w_dot]) if has_w else ([], [])
    names_in, names_out = (["w"], ["w_dot"]) if has_w else ([], [])
    outs = [law.u, law.ubar, law.chi_dot, law.theta_hat_dot, ca.vertcat(*law.e),
            ca.vertcat(*law.alpha) if law.alpha else ca.SX(0, 1), law.zeta] + extra_out
    raw = ca.Function(f"{name}_raw", [s.x, s.yhat, s.nu, s.beta, s.theta_hat, s.chi, s.t] + extra_in, outs,
                      list(RAW_INPUTS) + names_in, list(CONTROL_OUTPUTS) + names_out)
    t = s.t
    beta_t = performance_derivatives(t, design.beta2.p0, design.beta2.pinf, design.iota, n + 1)
    res = raw(s.x, s.yhat, s.nu, beta_t, s.theta_hat, s.chi, t, *extra_in)
    control = ca.Function(name, [t, s.x, s.yhat, s.theta_hat, s.chi, s.nu] + extra_in, list(res),
                          list(CONTROL_INPUTS) + names_in, list(CONTROL_OUTPUTS) + names_out)
    w0 = (ca.Function(f"{name}_w0", [t, s.x, s.yhat, s.theta_hat], [law.w0], ["t", "x", "yhat", "theta_hat"], ["w"])
          if has_w else None)
    return raw, control, w0


# ----------------------------------------------------------------------------- filter

def leader_derivatives_casadi(t: ca.SX, y0: ex.Expr, count: int) -> list:
    """y0, y0', ..., y0^(count-1) as SX in t, by repeated exact differentiation."""
    out = [ex.to_casadi(y0, {"t": t})]
    for _ in range(count - 1):
        out.append(ca.gradient(out[-1], t))
    return out


def reference_casadi(t: ca.SX, y0: ex.Expr, n: int) -> ca.SX:
    """y0, y0', ..., y0^(n) as one SX vector: the argument a `leader: input` kernel takes."""
    return ca.vertcat(*leader_derivatives_casadi(t, y0, n + 1))


def reference_function(design: Design) -> ca.Function:
    """t -> (y0, y0', ..., y0^(n)) of the design's reference: what the simulator and
    ``synth eval`` feed to the filter and step of agents pinned under ``leader: input``."""
    t = ca.SX.sym("t")
    return ca.Function("reference", [t], [reference_casadi(t, design.y0, design.n)], ["t"], ["y0"])


def _filter_function(design: Design, a: Agent, name: str) -> tuple[ca.Function, ca.Function]:
    """The distributed filter input nu_i (eqs. 3, 4 and the nu of eqs. 9, 12, or eq. 7 as printed):
    (the kernel C prints, the filter in (t, yhat, y_nbr)). They are one Function unless the
    reference is an input.

    M_i = 1/(1 - zeta^2) and O_i = ln((1+zeta)/(1-zeta)); ``design.filter_law`` picks
    nu_i = -(c_i/rho) M_i O_i (proof, default) or -(c_i/rho) O_i / M_i (printed).
    """
    n = design.n
    t = ca.SX.sym("t")
    yh = ca.SX.sym("yhat", n)
    m = len(a.neighbors)
    ynb = ca.SX.sym("y_nbr", m * n)
    # `leader: input`: y0..y0^(n) is an argument; the filter reads y0..y0^(n-1), and y0^(n)
    # lets step extrapolate the reference over its RK4 stages.
    y0_in = ca.SX.sym("y0", n + 1) if (a.b and design.leader_input) else None
    y0 = None
    if y0_in is not None:
        y0 = [y0_in[k] for k in range(n)]
    elif a.b:
        y0 = leader_derivatives_casadi(t, design.y0, n)
    z = []
    for k in range(n):
        zk = 0
        for slot, (_, w) in enumerate(a.neighbors):
            zk = zk + w * (yh[k] - ynb[slot * n + k])
        if y0 is not None:              # pinned: b_i > 0
            zk = zk + a.b * (yh[k] - y0[k])
        z.append(zk)
    zbar = sum(comb(n - 1, k) * design.lam ** k * z[n - 1 - k] for k in range(n))
    rho = performance_derivatives(t, design.rho.p0, design.rho.pinf, design.iota, 1)[0]
    zf = zbar / rho
    o = ca.log((1 + zf) / (1 - zf))         # O_i
    if design.filter_law == "printed":      # eq. (7) as printed: O_i / M_i, -> 0 at the edge
        nu = -(a.filter_c / rho) * (1 - zf ** 2) * o
    else:                                   # eqs. (9), (12): M_i O_i, unbounded at the edge
        nu = -(a.filter_c / rho) * o / (1 - zf ** 2)
    if y0_in is None:
        f = ca.Function(name, [t, yh, ynb], [nu, zbar, zf], list(FILTER_INPUTS), list(FILTER_OUTPUTS))
        return f, f
    kernel = ca.Function(name, [t, y0_in, yh, ynb], [nu, zbar, zf], list(FILTER_INPUTS_Y0),
                         list(FILTER_OUTPUTS))
    fed = kernel(t, reference_casadi(t, design.y0, n), yh, ynb)
    closed = ca.Function(f"{name}_fed", [t, yh, ynb], list(fed), list(FILTER_INPUTS), list(FILTER_OUTPUTS))
    return kernel, closed


def operations(f: ca.Function, outputs: tuple[str, ...]) -> int:
    """Elementary operations of ``outputs`` of ``f``: its instructions but input reads and output
    writes. Unlike :func:`operation_count` it does not subtract inputs the outputs never read, so
    a law with many state inputs (command-filtered) is not undercounted."""
    args = f.sx_in()
    res = f.call(args)
    g = ca.Function("g", args, [res[f.index_out(o)] for o in outputs])
    skip = (ca.OP_INPUT, ca.OP_OUTPUT)
    return sum(1 for k in range(g.n_instructions()) if g.instruction_id(k) not in skip)


def operation_count(f: ca.Function, output: str = "ubar") -> int:
    """Number of elementary operations needed for one output of ``f``."""
    args = f.sx_in()
    g = ca.Function("g", args, [f.call(args)[f.index_out(output)]])
    return int(g.n_instructions() - g.nnz_in() - g.nnz_out())
