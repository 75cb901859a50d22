"""A Markdown report of the derived law, with LaTeX in the paper's notation.

:func:`render_report` writes, for people, what synth derived from a spec: the parameters,
the topology, design warnings (the magnitudes the law reaches at moderate states), and
for n <= 3 every agent's law step by step: the filter (eqs. 3, 4, 7), the PPC transform
and the virtual controls alpha_{i,k} of Table I (corrected as in docs/paper-corrections.md), the
tuning functions tau_{i,k}, ubar_i and the update laws. The equations are printed by
``sympy.latex`` from :func:`synth.sympy_law.structured_law`, whose intermediate
quantities stay named, so no display is one huge expanded expression. Beyond n = 3 the
LaTeX is omitted and the sizes of the CasADi law are given instead.
"""

from __future__ import annotations

import os
import tempfile
from math import comb
from pathlib import Path

import numpy as np
import sympy as sp
from sympy.printing.latex import LatexPrinter

from synth.spec import expr as ex
from synth.law.backstepping import DerivedLaw, operation_count
from synth.errors import OutputError
from synth.spec.model import Agent, Design
from synth.law.sympy_law import MAX_SYMPY_ORDER, Definition, filter_law, number, performance_t, structured_law

# Where the paper's corrections are explained, with their evidence (shipped with synth's source).
CORRECTIONS_DOC = "`docs/paper-corrections.md` of the synth project"
LINE_CHARS = 420          # LaTeX characters per line of a broken display
WARN_MEDIAN_U = 1e6       # a median |u| above this is reported as a design warning


def render_report(law: DerivedLaw, *, samples: int = 200, seed: int = 0) -> str:
    """The Markdown report of a derived law (its design fixes the order n).

    Parameters
    ----------
    law : DerivedLaw
        The law, from :func:`synth.derive`.
    samples : int
        Random states at which the median |u| of the design warning is measured.
    seed : int
        Seed of those states, so the report is deterministic.

    Returns
    -------
    str
        The Markdown text.
    """
    design = law.design
    parts = [_title(design), _parameters(design), _topology(design), _warnings(design, law, samples, seed),
             _sizes(design, law)]
    if design.n <= MAX_SYMPY_ORDER:
        parts.append(_general_recursion(design.n))
        parts.extend(_agent_section(design, a) for a in design.agents)
    else:
        parts.append(f"## The law\n\nAt n = {design.n} the LaTeX of the law is omitted: the SymPy "
                     f"derivation is kept to n <= {MAX_SYMPY_ORDER}, and the expressions would not be "
                     "readable. The sizes above describe the CasADi law that synth generates code from.\n")
    return "\n".join(parts).rstrip() + "\n"


def write_report(law: DerivedLaw, path: str | Path, *, samples: int = 200, seed: int = 0) -> Path:
    """Render the report and write it atomically (a temporary file renamed into place).

    Parameters
    ----------
    law : DerivedLaw
        The law, from :func:`synth.derive`.
    path : str or Path
        The Markdown file to write.
    samples, seed : int
        As in :func:`render_report`.

    Returns
    -------
    Path
        The file written.
    """
    text = render_report(law, samples=samples, seed=seed)
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        raise OutputError(f"cannot write the report to {path}: {exc.strerror or exc}") from exc
    return path


# ----------------------------------------------------------------------------- LaTeX helpers

def _tex(expr, names: dict | None = None) -> str:
    return sp.latex(expr, symbol_names=names or {}, ln_notation=True)


def _display(lhs: str, rhs_terms: list[str]) -> str:
    """``$$lhs = t1 + t2 ...$$``, broken over aligned lines when it is long."""
    pieces = []
    for k, term in enumerate(rhs_terms):
        if k == 0:
            pieces.append(term)
        elif term.startswith("-"):
            pieces.append("- " + term[1:].lstrip())
        else:
            pieces.append("+ " + term)
    if sum(len(p) for p in pieces) <= LINE_CHARS:
        return f"$$\n{lhs} = {' '.join(pieces) if pieces else '0'}\n$$\n"
    lines, cur = [], ""
    for p in pieces:
        if cur and len(cur) + len(p) > LINE_CHARS:
            lines.append(cur)
            cur = ""
        cur = f"{cur} {p}".strip()
    lines.append(cur)
    body = " \\\\\n  &\\quad ".join(lines)
    return f"$$\n\\begin{{aligned}}\n{lhs} = {{}} & {body}\n\\end{{aligned}}\n$$\n"


def _terms(expr, names: dict) -> list[str]:
    printer = LatexPrinter({"symbol_names": names, "ln_notation": True})
    if not isinstance(expr, sp.Basic):  # a plain number (never a string)
        expr = sp.Integer(expr) if isinstance(expr, int) else sp.Float(expr)
    if expr.is_Add:
        return [printer.doprint(t) for t in printer._as_ordered_terms(expr)]
    return [printer.doprint(expr)]


def _definition(df: Definition, names: dict) -> str:
    terms = [t for term in df.terms for t in _terms(term, names)] if df.terms else _terms(df.expr, names)
    return _display(df.latex_name, terms)


def _perf_tex(p0: float, pinf: float, iota: float) -> str:
    t = sp.Symbol("t")
    return _tex(performance_t(p0, pinf, iota, t, 1)[0])


def _num(v: float) -> str:
    return _tex(number(v))


# ----------------------------------------------------------------------------- sections

def _title(design: Design) -> str:
    return f"""# The control law of `{design.name}`

Generated by synth from `{design.source}` (sha256 `{design.digest[:16]}`), at order
$n = {design.n}$ with {design.N} agent{'s' if design.N != 1 else ''}.

Each agent $i$ runs two parts. A **distributed filter** produces the agent's own reference
$\\hat y_i$ from its neighbours' filter states and, for agents pinned to the leader, from
$y_0(t)$; it keeps the consensus error $\\bar z_i$ inside the funnel $\\pm\\rho(t)$. A
**backstepping controller** then makes $x_{{i,1}}$ track $\\hat y_i$ with the tracking error
kept inside $\\pm\\beta_2(t)$ (prescribed performance), estimates the unknown parameters
$\\theta_i$ by $\\hat\\theta_i$, and handles the unknown sign and size of the control gain
$g_i$ with the Nussbaum gain $N(\\chi_i)$. The equations follow Li, Wang and Huang, Table I,
with the corrections listed in {CORRECTIONS_DOC}: the known part of $\\dot\\alpha_{{i,k-1}}$ uses
$x_{{i,j+1}}$ and $\\hat y_i^{{(j)}}$, the coupling at step 2 is $\\mu_i e_{{i,1}}$, and the cross
term enters $\\bar u_i$ with a minus sign. The filter input uses the paper's printed eq. (7),
$\\nu_i = -(c_i/\\rho) O_i / M_i$; that page also explains why the proof of Theorem 1 needs
$M_i O_i$ instead.
"""


def _parameters(design: Design) -> str:
    t, chi = sp.Symbol("t"), sp.Symbol("chi")
    y0 = _tex(ex.to_sympy(design.y0, {"t": t}))
    N = _tex(ex.to_sympy(design.nussbaum, {"chi": chi}), {chi: r"\chi"})
    rows = [
        ("order", "$n$", f"${design.n}$"),
        ("leader", "$y_0(t)$", f"${y0}$"),
        ("filter funnel", r"$\rho(t)$", f"${_perf_tex(design.rho.p0, design.rho.pinf, design.iota)}$"),
        ("tracking funnel", r"$\beta_2(t)$",
         f"${_perf_tex(design.beta2.p0, design.beta2.pinf, design.iota)}$"),
        ("decay rate", r"$\iota$", f"${_num(design.iota)}$"),
        ("filter pole", r"$\lambda$", f"${_num(design.lam)}$"),
        ("Nussbaum function", r"$N(\chi)$", f"${N}$"),
        ("actuator limit", r"$u_{\max}$", "none" if design.u_max is None else f"${_num(design.u_max)}$"),
    ]
    out = ["## Spec parameters", "", "| quantity | symbol | value |", "|---|---|---|"]
    out += [f"| {a} | {b} | {c} |" for a, b, c in rows]
    out += ["", "| agent | $d_i$ | $c_{i,1..n}$ | $\\Gamma_i$ | filter gain $c_i$ |", "|---|---|---|---|---|"]
    for a in design.agents:
        gains = ", ".join(_num(v) for v in a.c)
        out.append(f"| {a.index + 1}: `{a.name}` | {a.d} | ${gains}$ | ${_gamma_tex(a)}$ | ${_num(a.filter_c)}$ |")
    return "\n".join(out) + "\n"


def _gamma_tex(a: Agent) -> str:
    G = np.array(a.gamma)
    if a.d == 1:
        return _num(G[0, 0])
    if np.allclose(G, np.diag(np.diag(G))):
        return r"\operatorname{diag}(" + ", ".join(_num(v) for v in np.diag(G)) + ")"
    return _tex(sp.Matrix([[number(v) for v in row] for row in a.gamma]))


def _topology(design: Design) -> str:
    N = design.N
    out = ["## Topology", "",
           "Agent $i$ hears agent $j$ with weight $a_{ij}$; $b_i > 0$ pins agent $i$ to the leader, "
           "which is the only way $y_0$ and its derivatives enter the network.", "",
           "| agent | hears (weight $a_{ij}$) | pinned $b_i$ |", "|---|---|---|"]
    for a in design.agents:
        hears = ", ".join(f"{j + 1} `{design.agents[j].name}` ({w:g})" for j, w in a.neighbors) or "none"
        out.append(f"| {a.index + 1}: `{a.name}` | {hears} | {a.b:g} |")
    if N <= 12:
        M = np.zeros((N, N))
        for a in design.agents:
            for j, w in a.neighbors:
                M[a.index, j] -= w
                M[a.index, a.index] += w
            M[a.index, a.index] += a.b
        sig = float(np.linalg.svd(M, compute_uv=False).min())
        tex = _tex(sp.Matrix([[number(v) for v in row] for row in M]))
        out += ["", "The Laplacian plus pinning matrix and its smallest singular value (Proposition 1):", "",
                f"$$\nL + B = {tex}, \\qquad \\sigma_{{\\min}}(L + B) = {sig:.5f}\n$$"]
    return "\n".join(out) + "\n"


def _sample_points(rng, design: Design, d: int, m: int):
    n = design.n
    t = rng.uniform(0.0, 1.0, m)
    beta = (design.beta2.p0 - design.beta2.pinf) * np.exp(-design.iota * t) + design.beta2.pinf
    yhat = rng.normal(size=(n, m))
    x = rng.normal(size=(n, m))
    x[0] = yhat[0] + beta * rng.uniform(-0.9, 0.9, m)
    return [t[None, :], x, yhat, rng.normal(size=(d, m)), rng.uniform(-1, 1, m)[None, :],
            rng.normal(size=m)[None, :]]


def _warnings(design: Design, law, samples: int, seed: int) -> str:
    out = ["## Design warnings", "",
           f"The law evaluated by synth's CasADi functions at {samples} seeded random moderate states: "
           "$t \\in [0, 1]$, $\\zeta_i$ uniform in $(-0.9, 0.9)$, the other states, $\\hat\\theta_i$ and $\\nu_i$ "
           "standard normal, $\\chi_i$ uniform in $(-1, 1)$. Prescribed-performance gains grow like "
           "$1/\\beta_2$ at every step, so these magnitudes grow quickly with $n$.", "",
           "| agent | median $\\lvert u_i\\rvert$ | 90th percentile $\\lvert u_i\\rvert$ | "
           "median $\\lvert\\bar u_i\\rvert$ | non-finite |", "|---|---|---|---|---|"]
    warned = []
    seen: dict[str, tuple] = {}
    for a, al in zip(design.agents, law.agents):
        key = al.control.name()
        if key not in seen:
            rng = np.random.default_rng(seed)
            f = al.control.map(samples)
            with np.errstate(all="ignore"):
                res = f(*_sample_points(rng, design, a.d, samples))
            u, ubar = np.abs(np.asarray(res[0]).ravel()), np.abs(np.asarray(res[1]).ravel())
            ok = np.isfinite(u)
            stats = (np.median(u[ok]) if ok.any() else np.inf, np.percentile(u[ok], 90) if ok.any() else np.inf,
                     np.median(ubar[ok]) if ok.any() else np.inf, 1 - ok.mean())
            seen[key] = stats
        med, p90, mub, bad = seen[key]
        out.append(f"| {a.index + 1}: `{a.name}` | {med:.3g} | {p90:.3g} | {mub:.3g} | {bad:.0%} |")
        if med > WARN_MEDIAN_U or bad > 0:
            warned.append((a, med, bad))
    out.append("")
    if warned:
        for a, med, bad in warned:
            text = f"- **Warning** (agent {a.index + 1}, `{a.name}`): the median $\\lvert u\\rvert$ is {med:.3g}"
            if bad:
                text += f", and {bad:.0%} of the samples overflow double precision"
            out.append(text + ". Such inputs exceed any real actuator; consider a lower order, wider "
                       "funnels (larger $\\beta_2$), smaller gains, or an actuator limit `u_max`.")
    else:
        out.append(f"No warnings: every median $\\lvert u_i\\rvert$ is below {WARN_MEDIAN_U:.0e}.")
    return "\n".join(out) + "\n"


def _sizes(design: Design, law) -> str:
    out = ["## Sizes", "", "Elementary operations of synth's CasADi law, the basis of the generated code.", "",
           "| agent | control kernel | operations for $\\bar u_i$ | filter kernel | operations for $\\nu_i$ |",
           "|---|---|---|---|---|"]
    counts: dict[str, int] = {}
    for a, al in zip(design.agents, law.agents):
        for f, name in ((al.control, "ubar"), (al.filter, "nu")):
            if f.name() not in counts:
                counts[f.name()] = operation_count(f, name)
        out.append(f"| {a.index + 1}: `{a.name}` | `{al.control.name()}` | {counts[al.control.name()]} | "
                   f"`{al.filter.name()}` | {counts[al.filter.name()]} |")
    return "\n".join(out) + "\n"


def _general_recursion(n: int) -> str:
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


def _agent_section(design: Design, a: Agent) -> str:
    i, n = a.index + 1, design.n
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
                   f"\\varphi_{{{i},{k}}} = {_vec_tex([ex.to_sympy(p, env) for p in a.phi[k - 1]], names)}\n$$\n")
    gains = ", ".join(f"c_{{{i},{k}}} = {_num(v)}" for k, v in enumerate(a.c, 1))
    out.append(f"Gains: ${gains}$, $\\Gamma_{{{i}}} = {_gamma_tex(a)}$, filter gain $c_{{{i}}} = {_num(a.filter_c)}$.\n")
    out.append(_filter_section(design, a, s, names))
    defs = law.definitions
    for step in range(1, n + 1):
        out.append(_step_section(step, n, [df for df in defs if df.step == step], names, i))
    out.append(_update_section(design, a, law, names))
    return "\n".join(out)


def _vec_tex(items, names) -> str:
    if len(items) == 1:
        return _tex(items[0], names)
    return _tex(sp.Matrix(items), names)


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
             "drives the neighbourhood error (eq. 3), combined as in eq. 4, into the funnel $\\pm\\rho(t)$ (eq. 7)"
             f"{'; the leader enters because this agent is pinned' if a.b else ''}:", ""]
    for m in range(n):
        parts.append(_display(zname[zsym[m]], _terms(z[m], nm)))
    zbar_disp = sp.Add(*[comb(n - 1, k) * number(design.lam) ** k * zsym[n - 1 - k] for k in range(n)])
    parts.append(_display(nm[zb], _terms(zbar_disp, nm)))
    parts.append(_display(nm[zf], [_tex(zb / rh, nm)]))
    parts.append(_display(nm[O], [_tex(sp.log((1 + zf) / (1 - zf)), nm)]))
    parts.append(_display(rf"\nu_{{{i}}}", [_tex(-(number(a.filter_c) / rh) * (1 - zf ** 2) * O, nm)]))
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
            out.append(_vector_display(df.vector, comp, names))
        else:
            out.append(_definition(df, names))
        k += 1
    return "\n".join(out)


def _vector_display(vector: str, comps: list[Definition], names: dict) -> str:
    rows = [" ".join(_join([t for term in (c.terms or (c.expr,)) for t in _terms(term, names)])) for c in comps]
    if sum(len(r) for r in rows) > 2 * LINE_CHARS:
        return "\n".join(_definition(c, names) for c in comps)
    body = r" \\ ".join(rows)
    return f"$$\n{vector} = \\begin{{bmatrix}} {body} \\end{{bmatrix}}\n$$\n"


def _join(terms: list[str]) -> list[str]:
    return [t if k == 0 else ("- " + t[1:].lstrip() if t.startswith("-") else "+ " + t) for k, t in enumerate(terms)]


def _update_section(design: Design, a: Agent, law, names: dict) -> str:
    i, n = a.index + 1, design.n
    chi = law.symbols.chi
    N = _tex(ex.to_sympy(design.nussbaum, {"chi": chi}), names)
    tau_n = _vec_tex(list(law.tau_n), names) if a.d > 1 else _tex(law.tau_n[0], names)
    gain = _gamma_tex(a)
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
