"""The networked closed loop as CasADi Functions: right-hand side, sparse Jacobian, monitors.

State layout, agent by agent: s_i = [x_i (n), yhat_i..yhat_i^(n-1) (n), thhat_i (d_i), chi_i, w_i (nw_i)],
w_i the family's own controller states (command filters, compensators; most families have none).
The closed loop (paper eq. 15 with the law of eq. 7 and Table I):

* plant:  x_k' = x_{k+1} + theta^T phi_k(x_1..x_k) (k < n),  x_n' = g(x, t) u + theta^T phi_n(x)
* filter: yhat^(m)' = yhat^(m+1) (m < n-1),  yhat^(n-1)' = nu
* law:    thhat' = Gamma tau_n,  chi' = e_n ubar

The agents' law Functions from :mod:`synth.derive` are called on SX and so inlined: the
whole network is one SX graph whose Jacobian CasADi builds with graph colouring, sparse, in
time and memory that grow with the number of agents plus edges. The Functions are evaluated
by CasADi's virtual machine; their cost per call is small next to scipy's per-step overhead
for the paper's network (see benchmarks/simulate.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from synth.errors import SpecError
from synth.law.backstepping import DerivedLaw
from synth.law.per_law import PerLaw
from synth.spec import expr as ex
from synth.spec.model import Case
from synth.status import saturate


@dataclass(frozen=True)
class Layout:
    """Where agent i's pieces sit in the stacked state vector."""
    n: int
    d: tuple[int, ...]
    offset: tuple[int, ...]
    size: int
    nw: tuple[int, ...] = ()        # per agent; empty: none has extra states

    @classmethod
    def of(cls, law: DerivedLaw) -> Layout:
        n = law.n
        offs, pos = [], 0
        for a in law.agents:
            offs.append(pos)
            pos += 2 * n + a.d + 1 + a.nw
        nw = tuple(a.nw for a in law.agents)
        return cls(n=n, d=tuple(a.d for a in law.agents), offset=tuple(offs), size=pos,
                   nw=nw if any(nw) else ())

    @property
    def N(self) -> int:
        return len(self.d)

    def x(self, i: int) -> slice:
        o = self.offset[i]
        return slice(o, o + self.n)

    def yhat(self, i: int) -> slice:
        o = self.offset[i] + self.n
        return slice(o, o + self.n)

    def theta_hat(self, i: int) -> slice:
        o = self.offset[i] + 2 * self.n
        return slice(o, o + self.d[i])

    def chi(self, i: int) -> int:
        return self.offset[i] + 2 * self.n + self.d[i]

    def w(self, i: int) -> slice:
        """Agent i's extra controller states (empty for a family without them)."""
        o = self.chi(i) + 1
        return slice(o, o + (self.nw[i] if self.nw else 0))

    def index_arrays(self) -> dict[str, np.ndarray]:
        """Index arrays that gather x, yhat (N x n), theta_hat (N x d_max; -1 pads agents
        with d_i < d_max) and chi (N) out of a state vector."""
        th = np.full((self.N, max(self.d)), -1, dtype=int)
        for i in range(self.N):
            th[i, :self.d[i]] = np.arange(self.theta_hat(i).start, self.theta_hat(i).stop)
        out = {"x": np.array([np.arange(self.n) + o for o in self.offset]),
               "yhat": np.array([np.arange(self.n) + o + self.n for o in self.offset]),
               "theta_hat": th,
               "chi": np.array([self.chi(i) for i in range(self.N)])}
        if self.nw:         # the family's own states (every agent has as many): N x nw
            out["w"] = np.array([np.arange(self.w(i).start, self.w(i).stop) for i in range(self.N)])
        return out


@dataclass(frozen=True)
class ClosedLoop:
    """CasADi Functions of the closed loop of one simulation case.

    * ``rhs(t, s) -> s'`` and ``jac(t, s) -> ds'/ds`` (sparse);
    * ``plant(t, s, u[N]) -> s'`` with the law's outputs replaced by inputs: only the plant rows
      (x') are filled, for a backend that computes the law elsewhere (the generated C);
    * ``monitor(t, s) -> (zeta_filter[N], zeta_track[N])``: the funnel coordinates;
    * ``signals(t, s) -> (nu, zbar, zeta_filter, u, ubar, chi_dot, zeta_track, u_command, ok)``,
      each [N]: u is the applied input (the law's command u_command saturated to the agent's
      u_max); ``ok`` is 1 where the law is defined as the C decides it (|zeta| < 1 and every
      output finite), 0 where the C would return a non-OK status (and apply u = 0).
    """
    layout: Layout
    rhs: ca.Function
    jac: ca.Function
    plant: ca.Function
    monitor: ca.Function
    signals: ca.Function
    x0: np.ndarray
    # A lifted loop (:func:`lifted_closed_loop`): the plants' true numbers, which rhs, jac and
    # plant then take as their last input p. None: the numbers are constants of the Functions.
    params: np.ndarray | None = None


class _Numbers:
    """The true numbers of a lifted loop's plants, each a symbol of its own (p_j) and its value."""

    PREFIX = "\0p"         # no spec name starts with NUL: a lifted number's name cannot be a variable's

    def __init__(self) -> None:
        self.symbols: list[ca.SX] = []
        self.values: list[float] = []

    def lift(self, theta, g: ex.Expr) -> tuple[ca.SX, ex.Expr, dict[str, ca.SX]]:
        """theta as symbols, g with its numbers as names, and those names' symbols."""
        # A zero stays a constant, as in the spec's own loop (see synth.spec.ir.lift_numbers).
        th = [self._symbol(float(v)) if v != 0 else ca.SX(0) for v in theta]
        first = len(self.values)
        values: list[float] = []
        tree = ex.lift_numbers(g, f"{self.PREFIX}{first}_", values)
        env = {f"{self.PREFIX}{first}_{j}": self._symbol(v) for j, v in enumerate(values)}
        return ca.vertcat(*th) if th else ca.SX(0, 1), tree, env

    def _symbol(self, value: float) -> ca.SX:
        sym = ca.SX.sym(f"p{len(self.values)}")
        self.symbols.append(sym)
        self.values.append(value)
        return sym

    def vector(self) -> ca.SX:
        return ca.vertcat(*self.symbols) if self.symbols else ca.SX(0, 1)


def _plant_rows(law: DerivedLaw, i: int, x: ca.SX, t: ca.SX, u: ca.SX, theta, g: ex.Expr,
                lifted: dict[str, ca.SX] | None = None) -> list:
    """Agent i's plant rows under input u: theta numbers (a list) or symbols (an SX, with g's
    lifted numbers' symbols in ``lifted``)."""
    a = law.design.agents[i]
    n = law.n
    env = {f"x{k + 1}": x[k] for k in range(n)}
    env.update(lifted or {})
    th = theta if isinstance(theta, ca.SX) else ca.DM(list(theta))
    rows = []
    for k in range(n):
        phi = ca.vertcat(*[ex.to_casadi(p, env) for p in a.phi[k]])
        drift = ca.dot(th, phi)
        if k < n - 1:
            rows.append(x[k + 1] + drift)
        else:
            gk = ex.to_casadi(g, {**env, "t": t})
            rows.append(gk * u + drift)
    return rows


# The loops built in this process, by law and case name: synth compare builds each law's loop three
# times (its continuous run, then the PIL probe's target and host runs), 35 ms of CasADi each. The
# law is kept beside its loop so that its id is not reused while the entry lives; every hit gets
# its own copy of x0 (the Functions are immutable, the start vector is handed to integrators).
_BUILT: PerLaw[ClosedLoop] = PerLaw(keep=16)      # a case's plain and lifted loops


def build_closed_loop(law: DerivedLaw, case: Case | str) -> ClosedLoop:
    """Assemble the closed loop of ``law`` under simulation case ``case`` (a case named by a
    string: the same loop, with its own x0, for the same law object again)."""
    if not isinstance(case, str):
        return _build(law, case)
    cl = _BUILT.get(law, case, lambda: _build(law, case))
    return replace(cl, x0=cl.x0.copy())


def lifted_closed_loop(law: DerivedLaw, case: str) -> ClosedLoop:
    """The closed loop of ``law`` under case ``case`` with the plants' true numbers (each agent's
    theta, then the numbers of its g) lifted out of the Functions into ``params``: rhs, jac and
    plant take them as their last input. What differs from one campaign sample to another is
    then an input, not the code, so the compiled loop (synth.simulate.cvode_c) generated from
    these Functions is one for every sample of a design (it was built again for each)."""
    cl = _BUILT.get(law, (case, "lifted"), lambda: _build(law, case, lifted=True))
    return replace(cl, x0=cl.x0.copy())


def _build(law: DerivedLaw, case: Case | str, lifted: bool = False) -> ClosedLoop:
    """:func:`build_closed_loop` (``lifted``: :func:`lifted_closed_loop`), every time."""
    design = law.design
    sim = design.simulation
    if sim is None:
        raise SpecError("the spec has no 'simulation:' section; add true theta, g and initial "
                        "conditions to simulate it", path=design.source, field="simulation")
    if isinstance(case, str):
        by_name = {c.name: c for c in sim.cases}
        if case not in by_name:
            raise SpecError(f"no simulation case {case!r}; the spec has {', '.join(by_name)}",
                            path=design.source, field="simulation.cases")
        case = by_name[case]
    L = Layout.of(law)
    n = law.n
    t = ca.SX.sym("t")
    s = ca.SX.sym("s", L.size)
    uin = ca.SX.sym("u", L.N)
    rows, plant_rows = [None] * L.size, [ca.SX(0)] * L.size
    numbers = _Numbers() if lifted else None
    sig: dict[str, list] = {k: [] for k in ("nu", "zbar", "zf", "u", "ubar", "chi_dot", "zt", "u_command", "ok")}
    for i, a in enumerate(law.agents):
        x, yh, th, chi = s[L.x(i)], s[L.yhat(i)], s[L.theta_hat(i)], s[L.chi(i)]
        y_nbr = ca.vertcat(*[s[L.yhat(j)] for j in a.neighbors]) if a.neighbors else ca.SX(0, 1)
        nu, zbar, zf = a.filter(t, yh, y_nbr)
        w = s[L.w(i)]
        outs = a.control(t, x, yh, th, chi, nu, *((w,) if a.nw else ()))
        u_command, ubar, chi_dot, th_dot, _e, _alpha, zt = outs[:7]
        u = saturate(u_command, design.u_max_of(i))     # as the generated C: u only, |u| <= u_max
        # The C's status rule (synth.status.law_status): |zeta| < 1 and every output finite
        # (|v| < inf is false for NaN and +-inf; CasADi would fold the C's v - v to 0).
        ok = (ca.fabs(zf) < 1) * (ca.fabs(zt) < 1)
        for v in (nu, zbar, u_command, ubar, chi_dot, th_dot, _e, _alpha, *((outs[7],) if a.nw else ())):
            for k in range(v.numel()):
                ok = ok * (ca.fabs(v[k]) < ca.inf)
        theta, g, env_p = sim.agents[i].theta, case.g[i], None
        if numbers is not None:
            theta, g, env_p = numbers.lift(theta, g)
        xr = _plant_rows(law, i, x, t, u, theta, g, env_p)
        pr = _plant_rows(law, i, x, t, uin[i], theta, g, env_p)
        o = L.offset[i]
        for k in range(n):
            rows[o + k] = xr[k]
            plant_rows[o + k] = pr[k]
            rows[o + n + k] = yh[k + 1] if k < n - 1 else nu
        for k in range(a.d):
            rows[L.theta_hat(i).start + k] = th_dot[k]
        rows[L.chi(i)] = chi_dot
        for k in range(a.nw):
            rows[L.w(i).start + k] = outs[7][k]
        for key, val in zip(("nu", "zbar", "zf", "u", "ubar", "chi_dot", "zt", "u_command", "ok"),
                            (nu, zbar, zf, u, ubar, chi_dot, zt, u_command, ok)):
            sig[key].append(val)
    return _functions(L, t, s, uin, ca.vertcat(*rows), ca.vertcat(*plant_rows), sig, numbers,
                      _initial_state(law, L, sim))


def _functions(L: Layout, t: ca.SX, s: ca.SX, uin: ca.SX, f: ca.SX, plant_f: ca.SX, sig: dict[str, list],
               numbers: _Numbers | None, x0: np.ndarray) -> ClosedLoop:
    """The loop's Functions of its expressions (a lifted loop's rhs, jac and plant take p last)."""
    p = [numbers.vector()] if numbers is not None else []
    pn = ["p"] if numbers is not None else []
    rhs = ca.Function("cl_rhs", [t, s, *p], [f], ["t", "s", *pn], ["sdot"])
    jac = ca.Function("cl_jac", [t, s, *p], [ca.jacobian(f, s)], ["t", "s", *pn], ["J"])
    plant = ca.Function("cl_plant", [t, s, uin, *p], [plant_f], ["t", "s", "u", *pn], ["sdot"])
    monitor = ca.Function("cl_monitor", [t, s], [ca.vertcat(*sig["zf"]), ca.vertcat(*sig["zt"])],
                          ["t", "s"], ["zeta_filter", "zeta_track"])
    signals = ca.Function("cl_signals", [t, s], [ca.vertcat(*sig[k]) for k in sig], ["t", "s"],
                          list(sig))
    return ClosedLoop(layout=L, rhs=rhs, jac=jac, plant=plant, monitor=monitor, signals=signals, x0=x0,
                      params=np.array(numbers.values, dtype=float) if numbers is not None else None)


def _initial_state(law: DerivedLaw, L: Layout, sim) -> np.ndarray:
    """The stacked start of the simulation section's agents (a family's own states w where its law starts them)."""
    x0 = np.zeros(L.size)
    for i, ag in enumerate(sim.agents):
        x0[L.x(i)] = ag.x0
        x0[L.yhat(i)] = ag.yhat0
        x0[L.theta_hat(i)] = ag.theta_hat0
        x0[L.chi(i)] = ag.chi0
        w0 = law.agents[i].w0
        if w0 is not None:
            x0[L.w(i)] = np.asarray(w0(0.0, ag.x0, ag.yhat0, ag.theta_hat0)).ravel()
    return x0


def state_label(L, k: int) -> tuple[int, str]:
    """The agent owning state ``k`` and the state's name (x1, yhat'', theta_hat[0], chi)."""
    i = int(np.searchsorted(np.asarray(L.offset), k, side="right") - 1)
    r = k - L.offset[i]
    if r < L.n:
        return i, f"x{r + 1}"
    if r < 2 * L.n:
        return i, "yhat" + "'" * (r - L.n)
    if r < 2 * L.n + L.d[i]:
        return i, f"theta_hat[{r - 2 * L.n}]"
    if r == 2 * L.n + L.d[i]:
        return i, "chi"
    return i, f"w[{r - 2 * L.n - L.d[i] - 1}]"
