"""YAML to :class:`PlantSpec`: the top level, the performance funnels and the agents.

Everything that does not depend on the order n is checked here; :mod:`synth.spec.resolve`
checks the rest when the order is fixed.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from synth.errors import SpecError
from synth.spec import expr as ex
from synth.spec import probe, proof
from synth.spec.checks import (
    X_NAME,
    Ctx,
    agent_limit,
    check_c_identifier,
    check_order,
    check_strict_feedback,
    filter_law_of,
    global_limit,
    kind,
    refuse_collision,
    states_upto,
)
from synth.spec.fields import SECTIONS
from synth.spec.graph import parse_graph
from synth.spec.law_spec import law_needs_gain
from synth.spec.law_spec import parse_law as _law
from synth.spec.law_spec import parse_performance as _performance
from synth.spec.records import DEFAULT_NUSSBAUM, MAX_AGENTS, MAX_DIM, RawAgent
from synth.spec.resolve import PlantSpec
from synth.spec.yamlio import LineDict, LineList, load_yaml, loads_yaml
from synth.words import plural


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


_TOP_REQUIRED, _TOP_OPTIONAL = SECTIONS["top"]


# The spec's file name goes into the header line of every generated file.
_SAFE_FILE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]{0,127}$")


# long: the top-level keys in the order of the spec format, a few lines of checks each.
def _parse(data: Any, raw: bytes, path: str) -> PlantSpec:
    ctx = Ctx(path)
    if not _SAFE_FILE_NAME.match(Path(path).name):
        raise SpecError(f"the spec file name {Path(path).name!r} goes into every generated file, so it may "
                        "use only letters, digits and . _ + - (at most 128); rename the file",
                        path=repr(path), field="--plant")
    top = ctx.mapping(data, "(top level)")
    ctx.keys(top, "", _TOP_REQUIRED, _TOP_OPTIONAL)
    name = check_c_identifier(top["name"], "name", ctx, top.lines.get("name"))
    refuse_collision(name, "name", ctx, top.lines.get("name"), plant=True)
    if "description" in top and not isinstance(top["description"], str):
        raise ctx.error("description", f"expected a string, got {kind(top['description'])}",
                        top.lines.get("description"))

    order = None
    if top.get("order") is not None:
        order = int(ctx.number(top["order"], "order", top.lines.get("order"), integer=True))
        check_order(order, ctx, "order", top.lines.get("order"))

    perf = ctx.mapping(top["performance"], "performance", top.lines.get("performance"))
    ctx.keys(perf, "performance", *SECTIONS["performance"])
    iota = ctx.number(perf["iota"], "performance.iota", perf.lines.get("iota"), positive=True)
    lam = ctx.number(perf["lambda"], "performance.lambda", perf.lines.get("lambda"), positive=True)
    if lam <= iota:
        raise ctx.error("performance.lambda", f"lambda = {lam:g} must be larger than iota = {iota:g} "
                        "(Proposition 1); raise lambda or lower iota", perf.lines.get("lambda"))
    rho = _performance(perf["rho"], "performance.rho", perf.lines.get("rho"), ctx)
    beta2 = _performance(perf["beta2"], "performance.beta2", perf.lines.get("beta2"), ctx)

    y0, y0_line, leader_input = _leader(top, path, ctx)
    nussbaum = ex.parse(top.get("nussbaum", DEFAULT_NUSSBAUM), allowed=lambda s: s == "chi",
                        field="nussbaum", path=path, line=top.lines.get("nussbaum"),
                        expected="chi only, as in exp(chi**2)*sin(pi*chi/2)")
    try:
        probe.check_nussbaum(nussbaum.tree)
    except probe.ProbeError as exc:
        raise ctx.error("nussbaum", str(exc), top.lines.get("nussbaum")) from None
    u_max = global_limit(top, ctx)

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

    neighbors, b = parse_graph(top["graph"], seen, ctx, top.lines.get("graph"))
    law, law_params, law_funnels, law_saturation = _law(top, ctx, u_max)
    for i, a in enumerate(agents):
        if law_needs_gain(law) and a.gain is None:
            raise ctx.error(f"agents[{i}] ({a.name}).gain",
                            f"is missing; agent {a.name} needs its nominal control gain b_i(x, t) under "
                            f"law: {law}, e.g. gain: 1 + 0.1*cos(x1)", agents_raw.lines[i])

    return PlantSpec(path=path, name=name, digest=hashlib.sha256(raw).hexdigest(), order=order, law=law,
                     agents=tuple(agents), neighbors=neighbors, b=b, y0=y0, rho=rho, beta2=beta2, iota=float(iota),
                     lam=float(lam), nussbaum=nussbaum, u_max=u_max, simulation=top.get("simulation"),
                     sim_line=top.lines.get("simulation"), order_line=top.lines.get("order"), y0_line=y0_line,
                     leader_input=leader_input, filter_law=filter_law_of(top, ctx), law_params=law_params,
                     law_funnels=law_funnels, law_saturation=law_saturation,
                     proof=proof.parse_proof(top.get("proof"), top.lines.get("proof"), ctx))




# `leader: input`: the reference is an argument of the generated code, not a constant of it.
LEADER_INPUT = "input"


def _leader(top: LineDict, path: str, ctx: Ctx) -> tuple[ex.ParsedExpr, int | None, bool]:
    """The leader's y0(t), its YAML line, and whether the reference is a run-time input.

    With ``leader: input`` the generated code takes y0..y0^(n) as an argument; the
    expression returned is then ``simulation.reference`` (what the simulator feeds in),
    or 0 when the spec has none.
    """
    line = top.lines.get("leader")
    sim = top.get("simulation")
    sim = sim if isinstance(sim, dict) else {}      # a bad section is refused by _simulation
    has_ref = "reference" in sim
    ref_line = sim.lines.get("reference") if isinstance(sim, LineDict) else None
    if isinstance(top["leader"], str) and top["leader"].strip() == LEADER_INPUT:
        if not has_ref:
            return ex.parse("0", allowed=lambda s: s == "t", field="leader", path=path, line=line,
                            expected="t"), line, True
        y0 = ex.parse(sim["reference"], allowed=lambda s: s == "t", field="simulation.reference", path=path,
                      line=ref_line, expected="the time t (the reference y0(t) fed to the pinned agents)")
        return y0, ref_line, True
    if has_ref:
        raise ctx.error("simulation.reference", "the leader is an expression of the spec; drop "
                        "simulation.reference, or write `leader: input` to feed the reference at run time", ref_line)
    return ex.parse(top["leader"], allowed=lambda s: s == "t", field="leader", path=path, line=line,
                    expected="the time t (the leader's y0(t)), or the word input"), line, False


_AGENT_KEYS, _AGENT_OPTIONAL = SECTIONS["agent"]


# long: one agent's keys checked in order; the regressor checks need the d and order checked before them.
def _agent(value: Any, i: int, line: int, order: int | None, ctx: Ctx) -> RawAgent:
    field = f"agents[{i}]"
    m = ctx.mapping(value, field, line)
    ctx.keys(m, field, _AGENT_KEYS, _AGENT_OPTIONAL)
    name = check_c_identifier(m["name"], f"{field}.name", ctx, m.lines.get("name"))
    refuse_collision(name, f"{field}.name", ctx, m.lines.get("name"), plant=False)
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
            raise ctx.error(kfield, f"has {plural(len(items), 'entry')} but d = {d}; give one expression per parameter",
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
            check_strict_feedback(phi[key], key, kfield, kline, ctx)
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
    gain = None
    if "gain" in m:
        gain = ex.parse(m["gain"], allowed=lambda sym: bool(X_NAME.match(sym)) or sym == "t",
                        field=f"{field}.gain", path=ctx.path, line=m.lines.get("gain"),
                        expected="x1..xn and t (the nominal control gain b_i)")
    u_max = agent_limit(m, field, ctx)
    return RawAgent(name=name, d=d, phi=phi, phi_line=m.lines.get("phi"), c=c, c_line=m.lines.get("c"),
                     gamma=gamma, filter_c=filter_c, gain=gain, u_max=u_max, gain_line=m.lines.get("gain"))


def _phi_allowed(key: Any) -> Callable[[str], bool]:
    def allowed(sym: str) -> bool:
        return bool(X_NAME.match(sym)) or (key == "k" and sym == "k")
    return allowed


def _check_generic_feedback(phi: dict, order: int | None, field: str, line: int | None, ctx: Ctx) -> None:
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
    check_strict_feedback(tuple(ex.substitute_k(p.tree, k0) for p in phi["k"]), k0,
                           field, line, ctx, generic=True)


def _gamma(value: Any, d: int, field: str, line: int | None, ctx: Ctx) -> tuple[tuple[float, ...], ...]:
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

