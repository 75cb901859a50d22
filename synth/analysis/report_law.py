"""The report's law sections (n <= 3): the general recursion and every agent's law step by step."""

from __future__ import annotations

from math import comb

import sympy as sp

from synth import families
from synth.analysis.report_tex import (
    definition_tex,
    display,
    gamma_tex,
    latex_of,
    latex_terms,
    num_tex,
    vec_tex,
    vector_display,
)
from synth.law.sympy_law import Definition, base_latex_names, filter_law, make_symbols, number, structured_law
from synth.spec import expr as ex
from synth.spec.model import Agent, Design


def family_section(design: Design) -> list[str]:
    """The tracking-law family and its certificate; nothing for the paper's law (the default),
    whose report the title section already describes."""
    if design.law == families.DEFAULT and not design.law_saturation:
        return []
    f = families.of(design.law, design.law_saturation)
    steps = "\n".join(f"{k}. {s}" for k, s in enumerate(f.steps, 1))
    params = ", ".join(f"{k} = {v:g}" for k, v in design.law_params)
    sat = "" if not f.saturation else (
        f"\n\nWith `saturation: {f.saturation}` and $u_{{\\max}} = {design.u_max:g}$ the law respects the actuator "
        "limit itself: the equations of each agent below give the designed command $v_i$ (printed as $u_i$)"
        + (" on the reference $\\hat y_i + \\lambda_{i,1}$ of the auxiliary system"
           if f.saturation == "auxiliary" and f.recursion == "tuning-functions" else "")
        + ", and the steps here say how the applied $u_i$ follows from it (docs/saturation.md).")
    return [f"""## The tracking law: `{f.name}`{f" with saturation: {f.saturation}" if f.saturation else ""}

This spec {"replaces the paper's tracking law by" if f.name != families.DEFAULT else "uses"} `law: {f.name}`: \
{f.summary}{f" ({params})" if params else ""}.
The filter is the paper's. The controller's own states are {", ".join(f"`{s}`" for s in f.states)}.{sat}

{steps}

Certificate (the Lyapunov identity synth's tests check at random points):

$$
{f.certificate_tex}
$$
"""]


def recursion_section(n: int, law: str = families.DEFAULT) -> str:
    if law != families.DEFAULT:
        return _family_recursion(n, families.get(law))
    last = (r"\bar u_i = c_{i,n} e_{i,n} + e_{i,n-1} + \hat\theta_i^\top \omega_{i,n} - \kappa_{i,n} "
            r"- \frac{\partial \alpha_{i,n-1}}{\partial \hat\theta_i} \Gamma_i \tau_{i,n} "
            r"- \sum_{j=2}^{n-1} \frac{\partial \alpha_{i,j-1}}{\partial \hat\theta_i} \Gamma_i \omega_{i,n} e_{i,j}"
            r" - \nu_i")
    chi_rate = "\\mu_i e_{i,1}" if n == 1 else "e_{i,n}"
    one = ("" if n > 1 else " With a single step there is no virtual control to backstep through: "
           "$\\bar u_i = -\\alpha_{i,1} - \\nu_i$, and $\\dot\\chi_i$ carries the factor $\\mu_i$ that "
           "the paper's steps (written for $n \\ge 2$) leave out.")
    return f"""## The recursion

Every agent's law below instantiates these steps (with $e_{{i,n-1}}$ read as $\\mu_i e_{{i,1}}$
when $n = 2$). Step 1 transforms the tracking error $x_{{i,1}} - \\hat y_i$ through the funnel:

$$
\\zeta_i = \\frac{{x_{{i,1}} - \\hat y_i}}{{\\beta_2}}, \\qquad
e_{{i,1}} = \\ln\\frac{{1 + \\zeta_i}}{{1 - \\zeta_i}}, \\qquad
\\mu_i = \\frac{{2}}{{\\beta_2 (1 - \\zeta_i^2)}}
$$

$$
\\alpha_{{i,1}} = -\\frac{{c_{{i,1}} e_{{i,1}}}}{{\\mu_i}} - \\hat\\theta_i^\\top \\varphi_{{i,1}} + \\zeta_i \\dot\\beta_2,
\\qquad \\tau_{{i,1}} = \\mu_i e_{{i,1}} \\varphi_{{i,1}}
$$

Step $k = 2, \\dots, n$ uses the partial derivatives of $\\alpha_{{i,k-1}}$ and the part of its time
derivative that the controller knows,
$\\kappa_{{i,k}} = \\sum_{{j<k}} \\frac{{\\partial \\alpha_{{i,k-1}}}}{{\\partial x_{{i,j}}}} x_{{i,j+1}}
+ \\sum_{{j \\le k-2}} \\frac{{\\partial \\alpha_{{i,k-1}}}}{{\\partial \\hat y_i^{{(j)}}}} \\hat y_i^{{(j+1)}}
+ \\sum_{{j \\le k-1}} \\frac{{\\partial \\alpha_{{i,k-1}}}}{{\\partial \\beta_2^{{(j)}}}} \\beta_2^{{(j+1)}}$:

$$
e_{{i,k}} = x_{{i,k}} - \\alpha_{{i,k-1}} - \\hat y_i^{{(k-1)}}, \\qquad
\\omega_{{i,k}} = \\varphi_{{i,k}} - \\sum_{{j<k}} \\frac{{\\partial \\alpha_{{i,k-1}}}}{{\\partial x_{{i,j}}}} \\varphi_{{i,j}},
\\qquad \\tau_{{i,k}} = \\tau_{{i,k-1}} + \\omega_{{i,k}} e_{{i,k}}
$$

$$
\\alpha_{{i,k}} = -c_{{i,k}} e_{{i,k}} - e_{{i,k-1}} - \\hat\\theta_i^\\top \\omega_{{i,k}} + \\kappa_{{i,k}}
+ \\frac{{\\partial \\alpha_{{i,k-1}}}}{{\\partial \\hat\\theta_i}} \\Gamma_i \\tau_{{i,k}}
+ \\sum_{{j=2}}^{{k-1}} \\frac{{\\partial \\alpha_{{i,j-1}}}}{{\\partial \\hat\\theta_i}} \\Gamma_i \\omega_{{i,k}} e_{{i,j}}
\\quad (k < n)
$$

$$
{last}
$$

$$
u_i = N(\\chi_i) \\bar u_i, \\qquad \\dot\\chi_i = {chi_rate} \\bar u_i,
\\qquad \\dot{{\\hat\\theta}}_i = \\Gamma_i \\tau_{{i,n}}
$$

With these choices the Lyapunov function
$V_i = \\tfrac12 \\sum_k e_{{i,k}}^2 + \\tfrac12 \\tilde\\theta_i^\\top \\Gamma_i^{{-1}} \\tilde\\theta_i$ obeys
$\\dot V_i = (g_i N(\\chi_i) + 1) \\dot\\chi_i - \\sum_k c_{{i,k}} e_{{i,k}}^2$ exactly, which synth's tests check.
Here $n = {n}$.{one}
"""


def _family_recursion(n: int, f: families.Family) -> str:
    """The recursion of a family other than the paper's: its step 1 and its input channel."""
    if f.recursion == "low-complexity":
        return f"""## The recursion

Every step $k = 1, \\dots, n$ keeps its own error inside its funnel $\\pm\\rho_k(t)$, with no derivative
of anything and no estimator (Bechlioulis and Rovithakis, Automatica 2014):

$$
\\xi_{{i,1}} = \\frac{{x_{{i,1}} - \\hat y_i}}{{\\rho_1(t)}}, \\qquad
\\xi_{{i,k}} = \\frac{{x_{{i,k}} - \\alpha_{{i,k-1}}}}{{\\rho_k(t)}}, \\qquad
e_{{i,k}} = \\ln\\frac{{1 + \\xi_{{i,k}}}}{{1 - \\xi_{{i,k}}}}, \\qquad \\alpha_{{i,k}} = -c_{{i,k}} e_{{i,k}}
$$

$$
u_i = \\sigma_i \\alpha_{{i,n}}, \\qquad \\sigma_i = \\operatorname{{sign}} b_i(x, t) \\text{{ where the agent gives gain:, else law.direction}}
$$

Certificate: {f.certificate}. Here $n = {n}$.
"""
    if f.recursion == "command-filtered":
        return _command_filtered_recursion(n, f)
    if f.transform == "identity":
        first = ("Step 1 uses the tracking error itself, without a funnel:\n\n$$\ne_{i,1} = x_{i,1} - \\hat y_i, "
                 "\\qquad \\mu_i = 1, \\qquad \\alpha_{i,1} = -c_{i,1} e_{i,1} - \\hat\\theta_i^\\top \\varphi_{i,1}, "
                 "\\qquad \\tau_{i,1} = e_{i,1} \\varphi_{i,1}\n$$\n")
    else:
        first = ("Step 1 transforms the tracking error through the funnel:\n\n$$\n\\zeta_i = \\frac{x_{i,1} - \\hat y_i}"
                 "{\\beta_2}, \\qquad e_{i,1} = \\ln\\frac{1 + \\zeta_i}{1 - \\zeta_i}, \\qquad \\mu_i = "
                 "\\frac{2}{\\beta_2 (1 - \\zeta_i^2)}\n$$\n\n$$\n\\alpha_{i,1} = -\\frac{c_{i,1} e_{i,1}}{\\mu_i} "
                 "- \\hat\\theta_i^\\top \\varphi_{i,1} + \\zeta_i \\dot\\beta_2, \\qquad \\tau_{i,1} = "
                 "\\mu_i e_{i,1} \\varphi_{i,1}\n$$\n")
    if f.has_chi:
        chi_rate = "\\mu_i e_{i,1}" if n == 1 else "e_{i,n}"
        last = (f"u_i = N(\\chi_i) \\bar u_i, \\qquad \\dot\\chi_i = {chi_rate} \\bar u_i, "
                "\\qquad \\dot{\\hat\\theta}_i = \\Gamma_i \\tau_{i,n}")
    else:
        last = ("u_i = -\\frac{\\bar u_i}{b_i(x_i, t)}, \\qquad \\dot{\\hat\\theta}_i = \\Gamma_i \\tau_{i,n}"
                " \\qquad (b_i: \\text{the nominal gain; } u_i \\text{ is withdrawn where } |b_i| < 10^{-6})")
    return f"""## The recursion

{first}
Steps $k = 2, \\dots, n$ are the paper's (Table I, corrected) with this $e_{{i,1}}$ and $\\mu_i$: the
coupling at step 2 is $\\mu_i e_{{i,1}}$, then $e_{{i,k-1}}$; $\\omega_{{i,k}}$, $\\tau_{{i,k}}$ and the
cross terms as there, and $\\bar u_i = -\\alpha_{{i,n}} - \\nu_i$. The input channel:

$$
{last}
$$

With these choices $V_i = \\tfrac12 \\sum_k e_{{i,k}}^2 + \\tfrac12 \\tilde\\theta_i^\\top \\Gamma_i^{{-1}} \\tilde\\theta_i$
obeys ${f.certificate_tex}$ exactly. Here $n = {n}$.
"""


def _command_filtered_recursion(n: int, f: families.Family) -> str:
    """Farrell, Polycarpou, Sharma and Dong (2009): no partial derivative of any alpha."""
    return rf"""## The recursion

Every step tracks a command: $x_{{i,1}}^c = \hat y_i$ with $\dot x_{{i,1}}^c = \dot{{\hat y}}_i$, and for
$k = 1, \dots, n-1$ the raw virtual control passes a second-order command filter whose two states are the
next command and its derivative, so no virtual control is ever differentiated (Farrell, Polycarpou, Sharma and
Dong, IEEE TAC 2009). With $\tilde z_{{i,k}} = x_{{i,k}} - x_{{i,k}}^c$, the compensated errors
$v_{{i,k}} = \tilde z_{{i,k}} - \xi_{{i,k}}$ ($\xi_{{i,n}} = 0$, $v_{{i,0}} = 0$):

$$
\alpha_{{i,k}}^0 = -c_{{i,k}} \tilde z_{{i,k}} - \hat\theta_i^\top \varphi_{{i,k}} + \dot x_{{i,k}}^c - v_{{i,k-1}},
\qquad \ddot x_{{i,k+1}}^c = \omega_n^2 (\alpha_{{i,k}}^0 - x_{{i,k+1}}^c) - 2 \zeta \omega_n \dot x_{{i,k+1}}^c
$$

$$
\dot\xi_{{i,k}} = -c_{{i,k}} \xi_{{i,k}} + \xi_{{i,k+1}} + (x_{{i,k+1}}^c - \alpha_{{i,k}}^0), \qquad
u_i = \frac{{-c_{{i,n}} \tilde z_{{i,n}} - \hat\theta_i^\top \varphi_{{i,n}} + \dot x_{{i,n}}^c - v_{{i,n-1}}}}{{b_i(x_i, t)}},
\qquad \dot{{\hat\theta}}_i = \Gamma_i \sum_k \varphi_{{i,k}} v_{{i,k}}
$$

The filters' states and the compensators are controller states ($3(n-1)$ per agent). The couplings
$\pm v_{{i,k}} v_{{i,k+1}}$ cancel in pairs and the filters' error enters only through $\xi$, so
${f.certificate_tex}$ exactly (with $g_i \ne b_i$ the extra term is $v_{{i,n}} (g_i - b_i) u_i$). Here $n = {n}$.
"""


def _command_filtered_agent(design: Design, a: Agent) -> str:
    """The regressors, gains, nominal gain and filter of one agent (the recursion is generic)."""
    i, n = a.index + 1, design.n
    s = make_symbols(n, a.d, len(a.neighbors))
    names = base_latex_names(s, i, [j for j, _ in a.neighbors])
    env = {f"x{k + 1}": s.x[k] for k in range(n)}
    phis = ", ".join(rf"\varphi_{{{i},{k}}} = {vec_tex([ex.to_sympy(p, env) for p in a.phi[k - 1]], names)}"
                     for k in range(1, n + 1))
    gains = ", ".join(f"c_{{{i},{k}}} = {num_tex(v)}" for k, v in enumerate(a.c, 1))
    b = latex_of(ex.to_sympy(a.gain, {**env, "t": s.t}), names) if a.gain is not None else f"b_{{{i}}}"
    p = dict(design.law_params)
    return "\n".join([f"## Agent {i}: `{a.name}`", "", f"$${phis}$$", "",
                      rf"Gains: ${gains}$, $\Gamma_{{{i}}} = {gamma_tex(a)}$, $b_{{{i}}} = {b}$, command filters "
                      rf"$\omega_n = {num_tex(p['omega_n'])}$, $\zeta = {num_tex(p['zeta'])}$.", "",
                      _filter_section(design, a, s, names)])


def agent_section(design: Design, a: Agent) -> str:
    i, n = a.index + 1, design.n
    if families.get(design.law).recursion == "low-complexity":
        return _low_complexity_agent(design, a)
    if families.get(design.law).recursion == "command-filtered":
        return _command_filtered_agent(design, a)
    law = structured_law(design, a)
    names = dict(law.names)
    s = law.symbols
    out = [f"## Agent {i}: `{a.name}`", "", "### Plant", "",
           "The controller does not know $\\theta_i$ or $g_i$; it knows the regressors:", ""]
    env = {f"x{k + 1}": s.x[k] for k in range(n)}
    th_tex = r"\theta_{" + str(i) + "}"
    if a.d > 1:
        out.append(f"Vectors have $d_{{{i}}} = {a.d}$ entries; $\\omega_{{{i},k,l}}$ and $\\tau_{{{i},k,l}}$ are the "
                   f"$l$-th entries of $\\omega_{{{i},k}}$ and $\\tau_{{{i},k}}$.\n")
    for k in range(1, n + 1):
        nxt = f"x_{{{i},{k + 1}}}" if k < n else f"g_{{{i}}}(x_{{{i}}}, t)\\, u_{{{i}}}"
        out.append(f"$$\n\\dot x_{{{i},{k}}} = {nxt} + {th_tex}^\\top \\varphi_{{{i},{k}}}, \\qquad "
                   f"\\varphi_{{{i},{k}}} = {vec_tex([ex.to_sympy(p, env) for p in a.phi[k - 1]], names)}\n$$\n")
    gains = ", ".join(f"c_{{{i},{k}}} = {num_tex(v)}" for k, v in enumerate(a.c, 1))
    out.append(f"Gains: ${gains}$, $\\Gamma_{{{i}}} = {gamma_tex(a)}$, filter gain $c_{{{i}}} = {num_tex(a.filter_c)}$.\n")
    out.append(_filter_section(design, a, s, names))
    defs = law.definitions
    for step in range(1, n + 1):
        out.append(_step_section(step, n, [df for df in defs if df.step == step], names, i))
    out.append(_update_section(design, a, law, names))
    return "\n".join(out)


def _filter_section(design: Design, a: Agent, s, names: dict) -> str:
    i, n = a.index + 1, design.n
    y0d, z, rho, zbar, zf, nu = filter_law(design, a, s)
    zsym = [sp.Symbol(f"z{m}") for m in range(n)]
    zname = {zsym[m]: ({0: f"z_{{{i}}}", 1: f"\\dot z_{{{i}}}", 2: f"\\ddot z_{{{i}}}"}.get(m, f"z_{{{i}}}^{{({m})}}"))
             for m in range(n)}
    zb, rh, zf, O = sp.Symbol("zbar"), sp.Symbol("rho"), sp.Symbol("zeta_zbar"), sp.Symbol("O")
    nm = {**names, **zname, zb: rf"\bar z_{{{i}}}", rh: r"\rho", zf: rf"\zeta_{{\bar z_{{{i}}}}}",
          O: f"O_{{{i}}}"}
    parts = ["### Filter", "",
             f"The filter is a chain of integrators, $\\hat y_{{{i}}}^{{({n})}} = \\nu_{{{i}}}$ (eq. 1). Its input "
             "drives the neighbourhood error (eq. 3), combined as in eq. 4, into the funnel $\\pm\\rho(t)$ ("
             f"{'eq. 7 as printed' if design.filter_law == 'printed' else 'the nu of eqs. 9 and 12'})"
             f"{'; the leader enters because this agent is pinned' if a.b else ''}:", ""]
    for m in range(n):
        parts.append(display(zname[zsym[m]], latex_terms(z[m], nm)))
    zbar_disp = sp.Add(*[comb(n - 1, k) * number(design.lam) ** k * zsym[n - 1 - k] for k in range(n)])
    parts.append(display(nm[zb], latex_terms(zbar_disp, nm)))
    parts.append(display(nm[zf], [latex_of(zb / rh, nm)]))
    parts.append(display(nm[O], [latex_of(sp.log((1 + zf) / (1 - zf)), nm)]))
    m_i = (1 - zf ** 2) if design.filter_law == "printed" else 1 / (1 - zf ** 2)
    parts.append(display(rf"\nu_{{{i}}}", [latex_of(-(number(a.filter_c) / rh) * m_i * O, nm)]))
    return "\n".join(parts)


_STEP_TEXT = {
    "zeta": "The normalised tracking error, which must stay in $(-1, 1)$:",
    "e": "The error variable of this step:",
    "mu": "The gain of the transform, $\\mu = \\partial e_1 / \\partial x_1$:",
    "alpha": "The virtual control of this step:",
    "tau": "The tuning function (the adaptation law's regressor so far):",
    "partial": "The partial derivatives of the previous virtual control that this step needs:",
    "partial2": "Second partial derivatives, needed for the partials of $\\alpha$ at this step:",
    "omega": "The regressor seen by this step:",
    "ubar": "The last step gives the control before the Nussbaum gain:",
}


def _step_section(step: int, n: int, defs: list[Definition], names: dict, i: int) -> str:
    if step == n:
        title = ("the funnel transform and " if step == 1 else "") + rf"the control $\bar u_{{{i}}}$"
    else:
        title = ("the funnel transform and " if step == 1 else "") + rf"the virtual control $\alpha_{{{i},{step}}}$"
    out = [f"### Step {step}: {title}", ""]
    # Second partials are derived on demand; show them first, as the inputs of the partials.
    order = {"partial2": 0, "partial": 1}
    defs = sorted(defs, key=lambda df: order.get(df.kind, 2))
    kind = None
    k = 0
    while k < len(defs):
        df = defs[k]
        if df.kind != kind:
            kind = df.kind
            out.append(_STEP_TEXT.get(kind, "") + "\n")
        if df.vector:                          # gather the d components of a vector quantity
            comp = [df]
            while k + 1 < len(defs) and defs[k + 1].vector == df.vector:
                k += 1
                comp.append(defs[k])
            out.append(vector_display(df.vector, comp, names))
        else:
            out.append(definition_tex(df, names))
        k += 1
    return "\n".join(out)


def _update_section(design: Design, a: Agent, law, names: dict) -> str:
    i, n = a.index + 1, design.n
    if not families.get(design.law).has_chi:
        return _known_gain_update(design, a, law, names)
    chi = law.symbols.chi
    N = latex_of(ex.to_sympy(design.nussbaum, {"chi": chi}), names)
    tau_n = vec_tex(list(law.tau_n), names) if a.d > 1 else latex_of(law.tau_n[0], names)
    gain = gamma_tex(a)
    chi_rate = rf"\mu_{{{i}}} e_{{{i},1}}" if n == 1 else rf"e_{{{i},{n}}}"
    return f"""### Update laws

The Nussbaum gain turns $\\bar u_{{{i}}}$ into the applied input whatever the sign of $g_{{{i}}}$; $\\chi_{{{i}}}$
integrates the last error times $\\bar u_{{{i}}}$, and $\\hat\\theta_{{{i}}}$ follows the last tuning function:

$$
u_{{{i}}} = N(\\chi_{{{i}}}) \\bar u_{{{i}}}, \\qquad N(\\chi_{{{i}}}) = {N}
$$

$$
\\dot\\chi_{{{i}}} = {chi_rate} \\bar u_{{{i}}}, \\qquad
\\dot{{\\hat\\theta}}_{{{i}}} = \\Gamma_{{{i}}} \\tau_{{{i},{n}}} = {gain} {tau_n}
$$
"""


def _known_gain_update(design: Design, a: Agent, law, names: dict) -> str:
    i, n = a.index + 1, design.n
    s = law.symbols
    env = {**{f"x{k + 1}": s.x[k] for k in range(n)}, "t": s.t}
    b = latex_of(ex.to_sympy(a.gain, env), names) if a.gain is not None else "b_{" + str(i) + "}"
    tau_n = vec_tex(list(law.tau_n), names) if a.d > 1 else latex_of(law.tau_n[0], names)
    return f"""### Update laws

The nominal gain $b_{{{i}}}$ turns $\\bar u_{{{i}}}$ into the applied input, and $\\hat\\theta_{{{i}}}$ follows the
last tuning function:

$$
u_{{{i}}} = -\\frac{{\\bar u_{{{i}}}}}{{b_{{{i}}}}}, \\qquad b_{{{i}}} = {b}
$$

$$
\\dot{{\\hat\\theta}}_{{{i}}} = \\Gamma_{{{i}}} \\tau_{{{i},{n}}} = {gamma_tex(a)} {tau_n}
$$
"""


def _low_complexity_agent(design: Design, a: Agent) -> str:
    """The funnels and gains of one agent under the low-complexity law (its formulas are the
    recursion's: nothing agent-specific is derived)."""
    i = a.index + 1
    rows = "\n".join(f"| {k} | ${num_tex(f.p0)}$ | ${num_tex(f.pinf)}$ | ${num_tex(c)}$ |"
                     for k, (f, c) in enumerate(zip(design.law_funnels, a.c), 1))
    return f"""## Agent {i}: `{a.name}`

The funnels $\\rho_k(t) = (p_0 - p_\\infty) e^{{-\\iota t}} + p_\\infty$ and gains of its steps:

| step $k$ | $p_0$ | $p_\\infty$ | $c_{{{i},k}}$ |
|---|---|---|---|
{rows}
"""
