"""The plant spec: one YAML file describing the paper's whole design problem.

:func:`load_spec` reads and validates a spec into a :class:`PlantSpec`, which may
leave the system order n open. :meth:`PlantSpec.at_order` fixes n and returns a
:class:`Design`, the typed hand-off to the derivation. Every check runs before
anything is derived or written; each error names the file, the field and the
YAML line, and says what to change.

The format (specs/paper.yaml is the full example)::

    name: paper                # C identifier: the symbol prefix of the generated code
    description: free text     # optional
    order: 2                   # optional, 1..12; leave it out and pass --order N for a generic spec
    leader: sin(t)             # y0(t); y0 .. y0^(n-1) must be finite at t = 0
    nussbaum: exp(chi**2)*sin(pi*chi/2)   # optional; this is the default
    u_max: 100                 # optional actuator limit |u| <= u_max
    performance:               # p(t) = (p0 - pinf) exp(-iota t) + pinf, 0 < pinf < p0
      rho:   {p0: 2.0, pinf: 0.03}
      beta2: {p0: 2.4, pinf: 0.03}
      iota: 1
      lambda: 2                # lambda > iota (Proposition 1)
    agents:
      - name: agent1           # C identifier, unique
        d: 1                   # parameter dimension d_i
        phi:                   # phi_{i,k}: d expressions per step k, in x1..xk only
          1: [sin(x1)]
          2: [x2]
          k: ["x[k]*x1"]       # generic entry for every step not listed: x[k], x[k-N], k, x1, ...
        c: [1, 1]              # c_{i,1..n} > 0; one number applies to every step
        gamma: 0.5             # Gamma_i: a number (times I), d diagonal entries, or a d x d SPD matrix
        filter_c: 4            # the filter gain c_i
    graph:
      edges:                   # 'to' hears 'from' with weight a_ij (default 1)
        - {from: agent3, to: agent1, weight: 1}
      leader: {agent3: 1}      # b_i of the pinned agents; every agent needs a path from the leader
    simulation:                # optional; checked by at_order (initial funnels: Theorems 1-2)
      horizon: 20
      agents:
        agent1: {theta: [0.7], x0: [2, 0.6], yhat0: [1, 0.6], theta_hat0: [0], chi0: 0}
      cases:
        case1: {agent1: -0.5 - 0.1*sin(x1*x2), ...}   # g_i(x1..xn, t) for every agent

Expressions follow :mod:`synth.expr` (numbers, names, + - * / **, unary minus and
one-argument calls of a fixed table of math functions).
"""

from __future__ import annotations

import difflib
import hashlib
import keyword
import math
import re
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from math import comb
from pathlib import Path
from typing import Any

import numpy as np

from synth.errors import SpecError
from synth.spec import expr as ex
from synth.spec import names, probe
from synth.spec.yamlio import LineDict, LineList, load_yaml, loads_yaml

DEFAULT_NUSSBAUM = "exp(chi**2)*sin(pi*chi/2)"
MAX_ORDER = 12
MAX_AGENTS = 5000
MAX_DIM = 32
MAX_MAGNITUDE = 1e12        # any number in a spec; larger ones are typos, not designs
MIN_FUNNEL = 1e-9           # pinf; a narrower funnel stalls the solver (5e-324 was a hang)
MIN_HORIZON = 1e-6          # simulation.horizon, s; the output grid is horizon/2000

_C_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,31}$")
_C_KEYWORDS = frozenset("""auto break case char const continue default do double else enum extern
float for goto if inline int long register restrict return short signed sizeof static struct switch
typedef union unsigned void volatile while _Bool _Complex _Imaginary""".split())
_X_NAME = re.compile(r"^x([1-9][0-9]?)$")


# ----------------------------------------------------------------------------- records

@dataclass(frozen=True)
class Performance:
    """A performance function p(t) = (p0 - pinf) exp(-iota t) + pinf."""
    p0: float
    pinf: float

    def value(self, t: float, iota: float, derivative: int = 0) -> float:
        return (self.p0 - self.pinf) * (-iota) ** derivative * math.exp(-iota * t) + (
            self.pinf if derivative == 0 else 0.0)


@dataclass(frozen=True)
class AgentSim:
    """One agent's simulation data: true theta and initial conditions."""
    theta: tuple[float, ...]
    x0: tuple[float, ...]
    yhat0: tuple[float, ...]
    theta_hat0: tuple[float, ...]
    chi0: float


@dataclass(frozen=True)
class Case:
    """A simulation case: the true control gain g_i(x, t) of every agent."""
    name: str
    g: tuple[ex.Expr, ...]
    g_source: tuple[str, ...]


@dataclass(frozen=True)
class Simulation:
    horizon: float
    agents: tuple[AgentSim, ...]
    cases: tuple[Case, ...]


@dataclass(frozen=True)
class Agent:
    """Agent i of a design at fixed order n.

    phi[k-1] is the regressor phi_{i,k}(x_1..x_k), d expressions; c[k-1] is c_{i,k};
    gamma is Gamma_i (d x d, positive definite); filter_c is the filter gain c_i;
    neighbors lists the in-neighbours (j, a_ij) by 0-based index; b is b_i.
    """
    index: int
    name: str
    d: int
    phi: tuple[tuple[ex.Expr, ...], ...]
    phi_source: tuple[tuple[str, ...], ...]
    c: tuple[float, ...]
    gamma: tuple[tuple[float, ...], ...]
    filter_c: float
    neighbors: tuple[tuple[int, float], ...]
    b: float


@dataclass(frozen=True)
class Design:
    """A spec at one order n: everything the derivation and the simulator need.

    Attributes
    ----------
    name : str
        The plant name, a C identifier: the prefix of every generated symbol.
    source : str
        The spec's file name without directories, for file headers.
    digest : str
        The sha256 of the spec file's bytes.
    n : int
        The system order.
    agents : tuple of Agent
        Every agent, with its regressors, gains, neighbours and pinning at order n.
    y0 : Expr
        The leader trajectory y0(t), parsed.
    y0_source : str
        The leader trajectory as written in the spec.
    rho : Performance
        The filter funnel rho(t).
    beta2 : Performance
        The tracking funnel beta_2(t).
    iota : float
        The decay rate of both funnels.
    lam : float
        The filter pole lambda.
    nussbaum : Expr
        The Nussbaum function N(chi), parsed.
    nussbaum_source : str
        The Nussbaum function as written in the spec.
    u_max : float or None
        The actuator limit |u| <= u_max, or None for no limit.
    simulation : Simulation or None
        The spec's ``simulation:`` section, checked at order n, or None.
    filter_law : str
        ``"proof"`` (default): nu_i = -(c_i/rho) M_i O_i, the form eqs. (9) and (12) use and
        Theorem 1 covers; ``"printed"``: nu_i = -(c_i/rho) O_i / M_i, eq. (7) as printed.
    """
    name: str
    source: str                 # spec file name (no directories), for file headers
    digest: str                 # sha256 of the spec bytes
    n: int
    agents: tuple[Agent, ...]
    y0: ex.Expr
    y0_source: str
    rho: Performance
    beta2: Performance
    iota: float
    lam: float
    nussbaum: ex.Expr
    nussbaum_source: str
    u_max: float | None
    simulation: Simulation | None
    filter_law: str = "proof"   # FILTER_LAWS; a default so that hand-built Designs keep working

    @property
    def N(self) -> int:
        return len(self.agents)


@dataclass(frozen=True)
class _RawAgent:
    name: str
    d: int
    phi: dict                   # int | "k" -> tuple[ParsedExpr, ...]
    phi_line: int | None
    c: tuple[float, ...]        # length 1 (applies to all k) or n
    c_line: int | None
    gamma: tuple[tuple[float, ...], ...]
    filter_c: float


@dataclass(frozen=True)
class PlantSpec:
    """A validated spec whose order may still be open (``order is None``).

    Use :meth:`at_order` to fix the order; the other stages take the resulting ``Design``.

    Attributes
    ----------
    path : str
        The spec file as given.
    name : str
        The plant name, a C identifier.
    digest : str
        The sha256 of the spec file's bytes.
    order : int or None
        The system order the spec fixes, or None when it is generic.
    agents : tuple
        The agents as parsed, before the order is fixed.
    neighbors : tuple
        Per agent, its in-neighbours as (0-based index, weight) pairs.
    b : tuple of float
        Per agent, its pinning gain b_i.
    y0 : ParsedExpr
        The leader trajectory y0(t).
    rho : Performance
        The filter funnel rho(t).
    beta2 : Performance
        The tracking funnel beta_2(t).
    iota : float
        The decay rate of both funnels.
    lam : float
        The filter pole lambda.
    nussbaum : ParsedExpr
        The Nussbaum function N(chi).
    u_max : float or None
        The actuator limit, or None for no limit.
    simulation : object
        The raw ``simulation:`` section, checked by :meth:`at_order`.
    sim_line : int or None
        The YAML line of the ``simulation:`` section, for messages.
    order_line : int or None
        The YAML line of ``order``, for messages.
    y0_line : int or None
        The YAML line of ``leader``, for messages.
    filter_law : str
        ``"proof"`` or ``"printed"``: which form of the filter input nu_i (see Design).
    """
    path: str
    name: str
    digest: str
    order: int | None
    agents: tuple[_RawAgent, ...]
    neighbors: tuple[tuple[tuple[int, float], ...], ...]
    b: tuple[float, ...]
    y0: ex.ParsedExpr
    rho: Performance
    beta2: Performance
    iota: float
    lam: float
    nussbaum: ex.ParsedExpr
    u_max: float | None
    simulation: Any             # raw simulation data, checked by at_order
    sim_line: int | None
    order_line: int | None = None
    y0_line: int | None = None
    filter_law: str = "proof"

    def at_order(self, order: int | None = None) -> Design:
        """Fix the order n and check everything that depends on it.

        Parameters
        ----------
        order : int, optional
            The system order n. Required when the spec leaves it open; when the spec fixes
            it, ``order`` must be None or the same number.

        Returns
        -------
        Design
            The spec at order n.

        Raises
        ------
        SpecError
            When the order is missing, below 1 or contradicts the spec, or when a check that
            depends on n fails (regressors, initial conditions inside the funnels).
        """
        return _resolve(self, order)


# ----------------------------------------------------------------------------- helpers

class _Ctx:
    """Carries the file name so every check can raise a located SpecError."""

    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, field: str, message: str, line: int | None = None) -> SpecError:
        return SpecError(message, path=self.path, field=field, line=line)

    def mapping(self, value: Any, field: str, line: int | None = None) -> LineDict:
        if not isinstance(value, dict):
            raise self.error(field, f"expected a mapping, got {_kind(value)}", line)
        return value if isinstance(value, LineDict) else LineDict(value)

    def keys(self, m: LineDict, field: str, required: set[str], optional: set[str]) -> None:
        for key in m:
            if key not in required | optional:
                known = sorted(required | optional)
                close = difflib.get_close_matches(str(key), known, n=1)
                guess = f"did you mean '{close[0]}'? " if close else ""
                raise self.error(f"{field}.{key}" if field else str(key),
                                 f"unknown key; {guess}expected one of: {', '.join(known)}", m.lines.get(key))
        for key in sorted(required):
            if key not in m:
                raise self.error(f"{field}.{key}" if field else key, "is missing; this key is required", m.line)

    def number(self, value: Any, field: str, line: int | None, *, positive: bool = False,
               integer: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(field, f"expected a number, got {_kind(value)}", line)
        if integer and (not isinstance(value, int)):
            raise self.error(field, f"expected an integer, got {value!r}", line)
        try:
            finite = math.isfinite(value) and abs(float(value)) <= MAX_MAGNITUDE
        except OverflowError:           # an integer beyond double precision
            finite = False
        if not finite:
            raise self.error(field, f"must be a finite number of magnitude at most {MAX_MAGNITUDE:g}", line)
        if positive and value <= 0:
            raise self.error(field, f"must be positive, got {value!r}", line)
        return value

    def vector(self, value: Any, field: str, line: int | None, *, length: int | None = None,
               hint: str = "") -> tuple[float, ...]:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if not isinstance(value, list):
            raise self.error(field, f"expected a list of numbers, got {_kind(value)}", line)
        lines = getattr(value, "lines", [])
        out = tuple(float(self.number(v, f"{field}[{i}]", lines[i] if i < len(lines) else line))
                    for i, v in enumerate(value))
        if length is not None and len(out) != length:
            raise self.error(field, f"has {len(out)} entries; it needs {length}" + (f" ({hint})" if hint else ""),
                             line)
        return out


def _kind(value: Any) -> str:
    for typ, word in ((bool, "a boolean"), (dict, "a mapping"), (list, "a list"), (str, "a string"),
                      (int, "an integer"), (float, "a number")):
        if isinstance(value, typ):
            return word
    return "nothing" if value is None else type(value).__name__


def check_c_identifier(name: Any, field: str, ctx: _Ctx, line: int | None) -> str:
    """Refuse any name that could not be pasted into C as an identifier."""
    if not isinstance(name, str) or not _C_IDENT.match(name) or name in _C_KEYWORDS \
            or keyword.iskeyword(name) or name.startswith("__") or re.match(r"^_[A-Z]", name):
        shown = repr(name) if not isinstance(name, str) or len(name) <= 40 else repr(name[:40] + "...")
        raise ctx.error(field, f"{shown} is not a valid C identifier; use letters, digits and "
                               "underscores (at most 32, not starting with a digit, not a C or Python keyword, "
                               "not starting with __ or _ and a capital), e.g. paper_4agents", line)
    return name


def _refuse_collision(name: str, field: str, ctx: _Ctx, line: int | None, *, plant: bool) -> None:
    why = names.collision(name, plant=plant)
    if why:
        raise ctx.error(field, f"{why}; choose another name, e.g. {name}_{'plant' if plant else 'agent'}", line)


# ----------------------------------------------------------------------------- loading

def load_spec(path: str | Path) -> PlantSpec:
    """Read and validate a plant spec file.

    Parameters
    ----------
    path : str or Path
        The YAML spec file (at most 1 MB).

    Returns
    -------
    PlantSpec
        The validated spec; its order may still be open.

    Raises
    ------
    SpecError
        When the file cannot be read or any field is invalid. The message names the file,
        the field and its YAML line, and says what to change.
    """
    data, raw = load_yaml(path)
    return _parse(data, raw, str(path))


def loads_spec(text: str, name: str = "spec.yaml") -> PlantSpec:
    """Validate a spec given as text (tests, tools).

    Parameters
    ----------
    text : str
        The YAML text of the spec.
    name : str, optional
        The file name to report in messages and generated headers (default ``spec.yaml``).

    Returns
    -------
    PlantSpec
        The validated spec; its order may still be open.

    Raises
    ------
    SpecError
        When any field is invalid.
    """
    raw = text.encode("utf-8")
    return _parse(loads_yaml(raw, name), raw, name)


_TOP_REQUIRED = {"name", "agents", "graph", "leader", "performance"}
_TOP_OPTIONAL = {"order", "nussbaum", "u_max", "simulation", "description", "filter_law"}

# The filter input nu_i. "proof": -(c_i/rho) M_i O_i, the form eqs. (9) and (12) use and the
# only one that grows without bound at the funnel's edge (Theorem 1 needs it); "printed":
# -(c_i/rho) O_i / M_i, eq. (7) literally, which tends to 0 at the edge (docs/paper-corrections.md).
FILTER_LAWS = ("proof", "printed")


# The spec's file name goes into the header line of every generated file.
_SAFE_FILE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,127}$")


def _parse(data: Any, raw: bytes, path: str) -> PlantSpec:
    ctx = _Ctx(path)
    if not _SAFE_FILE_NAME.match(Path(path).name):
        raise SpecError(f"the spec file name {Path(path).name!r} goes into every generated file, so it may "
                        "use only letters, digits and . _ + - (at most 128); rename the file",
                        path=repr(path), field="--plant")
    top = ctx.mapping(data, "(top level)")
    ctx.keys(top, "", _TOP_REQUIRED, _TOP_OPTIONAL)
    name = check_c_identifier(top["name"], "name", ctx, top.lines.get("name"))
    _refuse_collision(name, "name", ctx, top.lines.get("name"), plant=True)
    if "description" in top and not isinstance(top["description"], str):
        raise ctx.error("description", f"expected a string, got {_kind(top['description'])}",
                        top.lines.get("description"))

    order = None
    if top.get("order") is not None:
        order = int(ctx.number(top["order"], "order", top.lines.get("order"), integer=True))
        _check_order(order, ctx, "order", top.lines.get("order"))

    perf = ctx.mapping(top["performance"], "performance", top.lines.get("performance"))
    ctx.keys(perf, "performance", {"rho", "beta2", "iota", "lambda"}, set())
    iota = ctx.number(perf["iota"], "performance.iota", perf.lines.get("iota"), positive=True)
    lam = ctx.number(perf["lambda"], "performance.lambda", perf.lines.get("lambda"), positive=True)
    if lam <= iota:
        raise ctx.error("performance.lambda", f"lambda = {lam:g} must be larger than iota = {iota:g} "
                        "(Proposition 1); raise lambda or lower iota", perf.lines.get("lambda"))
    rho = _performance(perf["rho"], "performance.rho", perf.lines.get("rho"), ctx)
    beta2 = _performance(perf["beta2"], "performance.beta2", perf.lines.get("beta2"), ctx)

    y0 = ex.parse(top["leader"], allowed=lambda s: s == "t", field="leader", path=path,
                  line=top.lines.get("leader"), expected="the time t (the leader's y0(t))")
    nussbaum = ex.parse(top.get("nussbaum", DEFAULT_NUSSBAUM), allowed=lambda s: s == "chi",
                        field="nussbaum", path=path, line=top.lines.get("nussbaum"),
                        expected="chi only, as in exp(chi**2)*sin(pi*chi/2)")
    try:
        probe.check_nussbaum(nussbaum.tree)
    except probe.ProbeError as exc:
        raise ctx.error("nussbaum", str(exc), top.lines.get("nussbaum")) from None
    u_max = None
    if top.get("u_max") is not None:
        u_max = float(ctx.number(top["u_max"], "u_max", top.lines.get("u_max"), positive=True))
    filter_law = top.get("filter_law", "proof")
    if not isinstance(filter_law, str) or filter_law not in FILTER_LAWS:
        raise ctx.error("filter_law", f"expected 'proof' (the form Theorem 1 covers, the default) or 'printed' "
                        f"(eq. (7) as printed), got {filter_law!r}", top.lines.get("filter_law"))

    agents_raw: LineList = top["agents"]
    if not isinstance(agents_raw, list) or not agents_raw:
        raise ctx.error("agents", "expected a non-empty list of agents", top.lines.get("agents"))
    if len(agents_raw) > MAX_AGENTS:
        raise ctx.error("agents", f"{len(agents_raw)} agents; the limit is {MAX_AGENTS}", top.lines.get("agents"))
    agents = []
    for i, a in enumerate(agents_raw):
        agents.append(_agent(a, i, agents_raw.lines[i], order, ctx))
    seen: dict[str, int] = {}
    for i, a in enumerate(agents):
        if a.name in seen:
            raise ctx.error(f"agents[{i}].name", f"duplicate agent name {a.name!r} (also agents[{seen[a.name]}]); "
                            "give every agent its own name", agents_raw.lines[i])
        seen[a.name] = i

    neighbors, b = _graph(top["graph"], seen, ctx, top.lines.get("graph"))

    return PlantSpec(path=path, name=name, digest=hashlib.sha256(raw).hexdigest(), order=order,
                     agents=tuple(agents), neighbors=neighbors, b=b, y0=y0, rho=rho, beta2=beta2,
                     iota=float(iota), lam=float(lam), nussbaum=nussbaum, u_max=u_max,
                     simulation=top.get("simulation"), sim_line=top.lines.get("simulation"),
                     order_line=top.lines.get("order"), y0_line=top.lines.get("leader"),
                     filter_law=filter_law)


def _check_order(order: int, ctx: _Ctx, field: str, line: int | None) -> None:
    if order < 1:
        raise ctx.error(field, f"the order n = {order} must be at least 1", line)
    if order > MAX_ORDER:
        raise ctx.error(field, f"the order n = {order} is above the supported maximum {MAX_ORDER}", line)


def _performance(value: Any, field: str, line: int | None, ctx: _Ctx) -> Performance:
    m = ctx.mapping(value, field, line)
    ctx.keys(m, field, {"p0", "pinf"}, set())
    p0 = float(ctx.number(m["p0"], f"{field}.p0", m.lines.get("p0")))
    pinf = float(ctx.number(m["pinf"], f"{field}.pinf", m.lines.get("pinf")))
    if pinf <= 0:
        raise ctx.error(f"{field}.pinf", f"pinf = {pinf:g} must be positive: the funnel may shrink but never "
                        "close; use a small positive limit such as 0.03", m.lines.get("pinf"))
    if pinf < MIN_FUNNEL:
        raise ctx.error(f"{field}.pinf", f"pinf = {pinf:g} is below {MIN_FUNNEL:g}: so narrow a funnel makes "
                        "the closed loop too stiff to simulate; use a limit such as 0.03", m.lines.get("pinf"))
    if p0 <= pinf:
        raise ctx.error(f"{field}.p0", f"p0 = {p0:g} must be larger than pinf = {pinf:g} (the funnel shrinks "
                        "from p0 to pinf); raise p0 or lower pinf", m.lines.get("p0"))
    return Performance(p0, pinf)


_AGENT_KEYS = {"name", "d", "phi", "c", "gamma", "filter_c"}


def _agent(value: Any, i: int, line: int, order: int | None, ctx: _Ctx) -> _RawAgent:
    field = f"agents[{i}]"
    m = ctx.mapping(value, field, line)
    ctx.keys(m, field, _AGENT_KEYS, set())
    name = check_c_identifier(m["name"], f"{field}.name", ctx, m.lines.get("name"))
    _refuse_collision(name, f"{field}.name", ctx, m.lines.get("name"), plant=False)
    field = f"agents[{i}] ({name})"
    d = int(ctx.number(m["d"], f"{field}.d", m.lines.get("d"), positive=True, integer=True))
    if d > MAX_DIM:
        raise ctx.error(f"{field}.d", f"d = {d} is above the supported maximum {MAX_DIM}", m.lines.get("d"))

    phi_m = ctx.mapping(m["phi"], f"{field}.phi", m.lines.get("phi"))
    phi: dict = {}
    for key, val in phi_m.items():
        kline = phi_m.lines.get(key)
        kfield = f"{field}.phi.{key}"
        if key == "k":
            generic = True
        elif isinstance(key, int) and not isinstance(key, bool) and key >= 1:
            generic = False
            if order is not None and key > order:
                raise ctx.error(kfield, f"step {key} is beyond the order n = {order}", kline)
        else:
            raise ctx.error(kfield, "regressor keys are step numbers 1, 2, ... or 'k' for every other step", kline)
        items = val if isinstance(val, list) else [val]
        if len(items) != d:
            raise ctx.error(kfield, f"has {len(items)} entries but d = {d}; give one expression per parameter",
                            kline)
        allowed = _phi_allowed(key)
        expected = ("x1, x2, ..., x[k], x[k-1], ... and k" if generic
                    else f"{states_upto(key)} (phi_{key} depends on the first {key} states)" if key > 1
                    else "x1 only (phi_1 depends on the first state)")
        ilines = val.lines if isinstance(val, LineList) else []
        phi[key] = tuple(ex.parse(v, allowed=allowed, field=f"{kfield}[{j}]", path=ctx.path,
                                  line=ilines[j] if j < len(ilines) else kline, allow_indexed=generic,
                                  expected=expected) for j, v in enumerate(items))
        if not generic:
            _check_strict_feedback(phi[key], key, kfield, kline, ctx)
    if not phi:
        raise ctx.error(f"{field}.phi", "is empty; give phi_k for k = 1..n, as in {1: [sin(x1)], 2: [x2]}",
                        m.lines.get("phi"))
    if "k" not in phi and order is None:
        raise ctx.error(f"{field}.phi", "the spec gives no 'order', so n comes from --order N and phi needs a "
                        "generic 'k' entry for the steps it does not list; add one, as in "
                        "k: [\"x[k]*x1\"], or set 'order'", m.lines.get("phi"))
    if "k" in phi:
        _check_generic_feedback(phi, order, f"{field}.phi.k", phi_m.lines.get("k"), ctx)
    if order is not None:
        for k in range(1, order + 1):
            if k not in phi and "k" not in phi:
                raise ctx.error(f"{field}.phi", f"phi_{k} is missing; give step {k} or a generic 'k' entry",
                                m.lines.get("phi"))

    c = ctx.vector(m["c"], f"{field}.c", m.lines.get("c"))
    if any(v <= 0 for v in c):
        raise ctx.error(f"{field}.c", "every gain c_k must be positive", m.lines.get("c"))
    if order is not None and len(c) not in (1, order):
        raise ctx.error(f"{field}.c", f"has {len(c)} gains; give one number for every step or n = {order}",
                        m.lines.get("c"))

    gamma = _gamma(m["gamma"], d, f"{field}.gamma", m.lines.get("gamma"), ctx)
    filter_c = float(ctx.number(m["filter_c"], f"{field}.filter_c", m.lines.get("filter_c"), positive=True))
    return _RawAgent(name=name, d=d, phi=phi, phi_line=m.lines.get("phi"), c=c, c_line=m.lines.get("c"),
                     gamma=gamma, filter_c=filter_c)


def _phi_allowed(key: Any) -> Callable[[str], bool]:
    def allowed(sym: str) -> bool:
        return bool(_X_NAME.match(sym)) or (key == "k" and sym == "k")
    return allowed


def _check_generic_feedback(phi: dict, order: int | None, field: str, line: int | None, ctx: _Ctx) -> None:
    """Check the generic entry at the first step it serves, before any order is chosen.

    If phi_k = f(x[k+o], x_j) is strict-feedback at the smallest step k0 it applies to
    (offsets o <= 0, j <= k0, k0 + o >= 1), it is strict-feedback at every later step too.
    """
    k0 = 1
    while k0 in phi:
        k0 += 1
    if order is not None and k0 > order:
        return                          # every step is listed; the generic entry is unused
    for item in phi["k"]:
        for sym in ex.free_symbols(item.tree):
            if sym.startswith("x[k"):
                offset = int(sym[3:-1])
                if offset > 0:
                    raise ctx.error(field, f"'{item.source}' uses {sym}, a state after x[k]; a strict-feedback "
                                    "plant lets phi_k depend on x1..x[k] only", line)
                if k0 + offset < 1:
                    raise ctx.error(field, f"'{item.source}' uses {sym}, which at step k = {k0} is x{k0 + offset}, "
                                    f"a state below x1; list phi_{k0} explicitly", line)
    _check_strict_feedback(tuple(ex.substitute_k(p.tree, k0) for p in phi["k"]), k0,
                           field, line, ctx, generic=True)


def _check_strict_feedback(items: tuple, k: int, field: str, line: int | None, ctx: _Ctx,
                           generic: bool = False) -> None:
    for item in items:
        tree = item.tree if isinstance(item, ex.ParsedExpr) else item
        for sym in ex.free_symbols(tree):
            mt = _X_NAME.match(sym)
            if mt and int(mt.group(1)) > k:
                if generic:
                    last = int(mt.group(1)) - 1
                    steps = f"phi_{k}" if last == k else f"phi_{k} to phi_{last}"
                    raise ctx.error(field, f"the generic entry serves step {k} and uses {sym}, but a strict-feedback "
                                    f"plant lets phi_{k} depend on {states_upto(k)} only; list {steps} "
                                    f"explicitly or drop {sym}", line)
                raise ctx.error(field, f"phi_{k} uses {sym}, but a strict-feedback plant lets phi_{k} depend "
                                f"on {states_upto(k)} only; move that term to a later step", line)


def states_upto(k: int) -> str:
    """'x1' or 'x1..xk' (never 'x1..x1'): the first k states, for messages."""
    return "x1" if k == 1 else f"x1..x{k}"


def _gamma(value: Any, d: int, field: str, line: int | None, ctx: _Ctx) -> tuple[tuple[float, ...], ...]:
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        rows = [ctx.vector(r, f"{field}[{i}]", line, length=d, hint=f"a full Gamma is a {d}x{d} matrix")
                for i, r in enumerate(value)]
        if len(rows) != d:
            raise ctx.error(field, f"is {len(rows)}x{d}; Gamma must be {d}x{d}", line)
        mat = np.array(rows)
    else:
        diag = ctx.vector(value, field, line)
        if len(diag) == 1:
            diag = diag * d
        if len(diag) != d:
            raise ctx.error(field, f"has {len(diag)} diagonal entries; it needs 1 or d = {d}", line)
        mat = np.diag(diag)
    if not np.allclose(mat, mat.T, rtol=0, atol=1e-12 * max(1.0, float(np.abs(mat).max()))):
        raise ctx.error(field, "Gamma must be symmetric", line)
    eig = np.linalg.eigvalsh(mat)
    if eig.min() <= 0:
        raise ctx.error(field, f"Gamma must be positive definite; its smallest eigenvalue is {eig.min():g}", line)
    return tuple(tuple(float(v) for v in row) for row in mat)


def _graph(value: Any, index: dict[str, int], ctx: _Ctx, line: int | None):
    g = ctx.mapping(value, "graph", line)
    ctx.keys(g, "graph", {"leader"}, {"edges"})
    N = len(index)
    inn: list[dict[int, float]] = [dict() for _ in range(N)]
    edges = g.get("edges") or []
    if not isinstance(edges, list):
        raise ctx.error("graph.edges", "expected a list of {from: A, to: B, weight: w}", g.lines.get("edges"))
    for e_i, e in enumerate(edges):
        eline = edges.lines[e_i] if isinstance(edges, LineList) else None
        f = f"graph.edges[{e_i}]"
        em = ctx.mapping(e, f, eline)
        ctx.keys(em, f, {"from", "to"}, {"weight"})
        src, dst = (_agent_ref(em[k], index, f"{f}.{k}", eline, ctx) for k in ("from", "to"))
        w = float(ctx.number(em.get("weight", 1.0), f"{f}.weight", eline, positive=True))
        if src == dst:
            raise ctx.error(f, "an agent cannot hear itself; remove the self-loop", eline)
        if src in inn[dst]:
            raise ctx.error(f, "duplicate edge; list each edge once", eline)
        inn[dst][src] = w
    lead = ctx.mapping(g["leader"], "graph.leader", g.lines.get("leader"))
    b = [0.0] * N
    for nm, w in lead.items():
        j = _agent_ref(nm, index, f"graph.leader.{nm}", lead.lines.get(nm), ctx)
        b[j] = float(ctx.number(w, f"graph.leader.{nm}", lead.lines.get(nm), positive=True))
    if not any(b):
        raise ctx.error("graph.leader", "no agent hears the leader; pin at least one agent", g.lines.get("leader"))

    # Assumption 1: a directed spanning tree rooted at the leader.
    reached = [b[i] > 0 for i in range(N)]
    out: list[list[int]] = [[] for _ in range(N)]
    for dst in range(N):
        for src in inn[dst]:
            out[src].append(dst)
    queue = deque(i for i in range(N) if reached[i])
    while queue:
        u = queue.popleft()
        for v in out[u]:
            if not reached[v]:
                reached[v] = True
                queue.append(v)
    names = list(index)
    lost = [names[i] for i in range(N) if not reached[i]]
    if lost:
        who = f"agent {lost[0]} has" if len(lost) == 1 else f"agents {', '.join(lost)} have"
        raise ctx.error("graph", f"{who} no directed path from the leader (Assumption 1); add edges "
                        "that reach them or pin them in graph.leader", line)
    neighbors = tuple(tuple(sorted(inn[i].items())) for i in range(N))
    return neighbors, tuple(b)


def _agent_ref(name: Any, index: dict[str, int], field: str, line: int | None, ctx: _Ctx) -> int:
    if not isinstance(name, str) or name not in index:
        raise ctx.error(field, f"{name!r} is not an agent name; known agents: {', '.join(index)}", line)
    return index[name]


# ----------------------------------------------------------------------------- fixing n

def _resolve(spec: PlantSpec, order: int | None) -> Design:
    ctx = _Ctx(spec.path)
    if order is not None:
        if isinstance(order, bool) or not isinstance(order, (int, np.integer)):
            raise ctx.error("--order", f"expected an integer order, got {order!r}", None)
        order = int(order)
        _check_order(order, ctx, "--order", None)
        if spec.order is not None and order != spec.order:
            raise ctx.error("order", f"the spec fixes n = {spec.order} but --order {order} was given; "
                            f"drop --order (or pass --order {spec.order}) or change 'order' in the spec",
                            spec.order_line)
    n = order if order is not None else spec.order
    if n is None:
        raise ctx.error("order", "the spec leaves the order open (its regressors are generic in k); "
                        "pass --order N", None)

    agents = []
    for i, ra in enumerate(spec.agents):
        field = f"agents[{i}] ({ra.name})"
        phi, src = [], []
        for k in range(1, n + 1):
            items = ra.phi.get(k, ra.phi.get("k"))
            if items is None:
                raise ctx.error(f"{field}.phi", f"phi_{k} is missing; give step {k} or a generic 'k' entry",
                                ra.phi_line)
            trees = tuple(ex.substitute_k(p.tree, k) for p in items)
            for j, t in enumerate(trees):
                bad = ex.nonfinite_constant(t) if k not in ra.phi else None    # listed steps: checked at parse
                if bad is not None:
                    raise ctx.error(f"{field}.phi.k[{j}]", f"at step k = {k} the generic entry simplifies to the "
                                    f"constant {bad}; list phi_{k} explicitly or rewrite the entry", ra.phi_line)
                for sym in ex.free_symbols(t):
                    mt = _X_NAME.match(sym)
                    if not mt or int(mt.group(1)) < 1:
                        raise ctx.error(f"{field}.phi.{'k' if k not in ra.phi else k}",
                                        f"at step k = {k} the regressor refers to a state below x1", ra.phi_line)
            _check_strict_feedback(trees, k, f"{field}.phi.{'k' if k not in ra.phi else k}", ra.phi_line, ctx)
            phi.append(trees)
            src.append(tuple(p.source for p in items))
        if len(ra.c) not in (1, n):
            raise ctx.error(f"{field}.c", f"has {len(ra.c)} gains; give one number or n = {n}", ra.c_line)
        c = ra.c * n if len(ra.c) == 1 else ra.c
        agents.append(Agent(index=i, name=ra.name, d=ra.d, phi=tuple(phi), phi_source=tuple(src), c=c,
                            gamma=ra.gamma, filter_c=ra.filter_c, neighbors=spec.neighbors[i], b=spec.b[i]))
    agents_t = tuple(agents)
    y0d = _leader_at_zero(spec, n, ctx)
    sim = None
    if spec.simulation is not None:
        sim = _simulation(spec, agents_t, n, ctx, y0d)
    return Design(name=spec.name, source=Path(spec.path).name, digest=spec.digest, n=n, agents=agents_t,
                  y0=spec.y0.tree, y0_source=spec.y0.source, rho=spec.rho, beta2=spec.beta2, iota=spec.iota,
                  lam=spec.lam, nussbaum=spec.nussbaum.tree, nussbaum_source=spec.nussbaum.source,
                  u_max=spec.u_max, simulation=sim, filter_law=spec.filter_law)


def _simulation(spec: PlantSpec, agents: tuple[Agent, ...], n: int, ctx: _Ctx,
                y0d: list[float] | None = None) -> Simulation:
    s = ctx.mapping(spec.simulation, "simulation", spec.sim_line)
    ctx.keys(s, "simulation", {"agents", "cases"}, {"horizon"})
    horizon = float(ctx.number(s.get("horizon", 20.0), "simulation.horizon", s.lines.get("horizon"),
                               positive=True))
    if horizon < MIN_HORIZON:
        raise ctx.error("simulation.horizon", f"horizon = {horizon:g} s is shorter than {MIN_HORIZON:g} s; "
                        "give the simulated time in seconds, such as 20", s.lines.get("horizon"))
    am = ctx.mapping(s["agents"], "simulation.agents", s.lines.get("agents"))
    names = [a.name for a in agents]
    for key in am:
        if key not in names:
            raise ctx.error(f"simulation.agents.{key}", f"{key!r} is not an agent name", am.lines.get(key))
    sims = []
    lines: dict[str, tuple[int | None, int | None]] = {}
    for a in agents:
        f = f"simulation.agents.{a.name}"
        if a.name not in am:
            raise ctx.error(f, "is missing; give theta and x0 for every agent", s.lines.get("agents"))
        m = ctx.mapping(am[a.name], f, am.lines.get(a.name))
        ctx.keys(m, f, {"theta", "x0"}, {"yhat0", "theta_hat0", "chi0"})
        ln = m.lines.get
        lines[a.name] = (ln("yhat0", am.lines.get(a.name)), ln("x0", am.lines.get(a.name)))
        sims.append(AgentSim(
            theta=ctx.vector(m["theta"], f"{f}.theta", ln("theta"), length=a.d, hint=f"d = {a.d}"),
            x0=ctx.vector(m["x0"], f"{f}.x0", ln("x0"), length=n, hint=f"x1(0)..x{n}(0) at n = {n}"),
            yhat0=ctx.vector(m.get("yhat0", [0.0] * n), f"{f}.yhat0", ln("yhat0"), length=n,
                             hint=f"yhat(0) and its first {n - 1} derivatives at n = {n}"),
            theta_hat0=ctx.vector(m.get("theta_hat0", [0.0] * a.d), f"{f}.theta_hat0", ln("theta_hat0"),
                                  length=a.d, hint=f"d = {a.d}"),
            chi0=float(ctx.number(m.get("chi0", 0.0), f"{f}.chi0", ln("chi0")))))
    cm = ctx.mapping(s["cases"], "simulation.cases", s.lines.get("cases"))
    if not cm:
        raise ctx.error("simulation.cases", "give at least one case", s.lines.get("cases"))
    state_names = {f"x{j}" for j in range(1, n + 1)} | {"t"}
    cases = []
    for cname, cval in cm.items():
        f = f"simulation.cases.{cname}"
        if not isinstance(cname, str) or not _C_IDENT.match(cname):
            raise ctx.error(f, "case names must be identifiers such as case1", cm.lines.get(cname))
        gm = ctx.mapping(cval, f, cm.lines.get(cname))
        ctx.keys(gm, f, set(names), set())
        g = tuple(ex.parse(gm[nm], allowed=lambda sym: sym in state_names, field=f"{f}.{nm}", path=ctx.path,
                           line=gm.lines.get(nm), expected=f"{states_upto(n)} and t") for nm in names)
        cases.append(Case(name=cname, g=tuple(p.tree for p in g), g_source=tuple(p.source for p in g)))
    sim = Simulation(horizon=horizon, agents=tuple(sims), cases=tuple(cases))
    _check_initial_funnels(spec, agents, sim, n, ctx, lines, y0d)
    return sim


def as_design(plant: str | Path | PlantSpec | Design, order: int | None = None) -> Design:
    """The one coercion of the public API: a Design from whatever the user holds.

    Parameters
    ----------
    plant : str, Path, PlantSpec or Design
        A spec file, a loaded spec, or a spec already fixed at an order.
    order : int, optional
        The system order n, when the spec leaves it open; for a Design it must match.

    Returns
    -------
    Design
        The spec fixed at its order, with every order-dependent check done.
    """
    if isinstance(plant, Design):
        if order is not None and order != plant.n:
            raise SpecError(f"this design is at order {plant.n}, not {order}", field="--order")
        return plant
    spec = plant if isinstance(plant, PlantSpec) else load_spec(plant)
    return spec.at_order(order)


def initial_z(design_agents: tuple[Agent, ...], yhat0: list[tuple[float, ...]], y0_derivs: list[float],
              n: int) -> list[list[float]]:
    """z_i^(m)(0), m = 0..n-1, for every agent (eq. 3 at t = 0)."""
    out = []
    for a in design_agents:
        zi = []
        for m in range(n):
            z = sum(w * (yhat0[a.index][m] - yhat0[j][m]) for j, w in a.neighbors)
            z += a.b * (yhat0[a.index][m] - y0_derivs[m])
            zi.append(z)
        out.append(zi)
    return out


def zbar_from_z(z: list[float], lam: float) -> float:
    """zbar = sum_k C(n-1,k) lambda^k z^(n-1-k) (eq. 4)."""
    n = len(z)
    return sum(comb(n - 1, k) * lam ** k * z[n - 1 - k] for k in range(n))


def _leader_at_zero(spec: PlantSpec, n: int, ctx: _Ctx) -> list[float]:
    """y0^(m)(0) for m = 0..n-1; the filter of a pinned agent needs them finite.

    Computed in double precision on a size budget (synth.probe): SymPy's exact evalf and
    diff do not return on leaders such as exp(exp(exp(exp(exp(exp(t)))))).
    """
    try:
        return probe.leader_at_zero(spec.y0.tree, n, spec.y0.source)
    except probe.ProbeError as exc:
        raise ctx.error("leader", str(exc), spec.y0_line) from None


def _check_initial_funnels(spec: PlantSpec, agents, sim: Simulation, n: int, ctx: _Ctx,
                           lines: dict[str, tuple[int | None, int | None]] | None = None,
                           y0d: list[float] | None = None) -> None:
    """Theorems 1-2 need |zbar_i(0)| < rho(0) = rho.p0 and |eps_i(0)| < beta_2(0) = beta2.p0."""
    lines = lines or {}
    y0d = y0d if y0d is not None else _leader_at_zero(spec, n, ctx)
    z = initial_z(agents, [a.yhat0 for a in sim.agents], y0d, n)
    for a, s, zi in zip(agents, sim.agents, z):
        zbar = zbar_from_z(zi, spec.lam)
        if abs(zbar) >= spec.rho.p0:
            raise ctx.error(f"simulation.agents.{a.name}.yhat0",
                            f"agent {a.name} starts outside the filter funnel: |zbar(0)| = {abs(zbar):.6g} >= "
                            f"rho.p0 = {spec.rho.p0:g} (Theorem 1); raise performance.rho.p0 above "
                            f"{abs(zbar):.6g} (any p0 > {abs(zbar):.6g} will do) or move the initial filter states "
                            "yhat0 of this agent or its neighbours", lines.get(a.name, (spec.sim_line,))[0])
        eps = s.x0[0] - s.yhat0[0]
        if abs(eps) >= spec.beta2.p0:
            raise ctx.error(f"simulation.agents.{a.name}.x0",
                            f"agent {a.name} starts outside the tracking funnel: |eps(0)| = |x1(0) - yhat(0)| = "
                            f"{abs(eps):.6g} >= beta2.p0 = {spec.beta2.p0:g} (Theorem 2); raise "
                            f"performance.beta2.p0 above {abs(eps):.6g} (any p0 > {abs(eps):.6g} will do) "
                            "or move x0", lines.get(a.name, (None, spec.sim_line))[1])
