"""The spec's ``law:`` key (family, parameters, funnels, saturation strategy) and the funnels
``{p0, pinf}`` it and ``performance:`` share: split out of :mod:`synth.spec.parse`."""

from __future__ import annotations

from typing import Any

from synth import families
from synth.families.saturation import C_LAMBDA, C_LAMBDA_DEFAULT, SATURATIONS
from synth.families.saturation import refusal as saturation_refusal
from synth.spec.checks import Ctx, did_you_mean, kind
from synth.spec.fields import SECTIONS
from synth.spec.records import MIN_FUNNEL, Performance
from synth.spec.yamlio import LineDict


def law_needs_gain(law: str) -> bool:
    return families.get(law).needs_gain


# long: the law mapping's keys in turn (family, funnels, saturation, parameters), each with its own refusal.
def parse_law(top: LineDict, ctx: Ctx, u_max: float | None = None
         ) -> tuple[str, tuple[tuple[str, float], ...], tuple[Performance, ...], str]:
    """``law:``: a family name, or ``{family: NAME, parameter: value, ...}``; with the funnels
    (``funnels: [{p0, pinf}, ...]``, step 1 first) of a family that takes them, and the saturation
    strategy (``saturation: auxiliary | smooth``, which needs ``u_max``)."""
    known = families.families()
    DEFAULT = families.DEFAULT
    value = top.get("law", DEFAULT)
    line = top.lines.get("law")
    given: dict = {}
    if isinstance(value, dict):
        m = ctx.mapping(value, "law", line)
        if "family" not in m:
            typo = next((k for k in m if did_you_mean(k, ["family"])), None)     # {famly: ...}
            what = "unknown key; did you mean 'family'?" if typo else "is missing;"
            raise ctx.error(f"law.{typo or 'family'}", f"{what} name the family, as in {{family: tuning-functions}}",
                            m.lines.get(typo, line))
        name = m["family"]
        given = {k: v for k, v in m.items() if k != "family"}
    else:
        name = value
    if not isinstance(name, str) or name not in known:
        shown = repr(name) if isinstance(name, str) else kind(name)
        guess = did_you_mean(name, list(known)) if isinstance(name, str) else ""
        raise ctx.error("law" if not isinstance(value, dict) else "law.family",
                        f"unknown law family {shown}; {guess}use one of: {', '.join(known)}", line)
    family = known[name]
    params = dict(family.params)
    funnels: tuple[Performance, ...] = ()
    if family.takes_funnels and "funnels" in given:
        raw = given.pop("funnels")
        fline = value.lines.get("funnels") if isinstance(value, LineDict) else line
        if not isinstance(raw, list) or not raw:
            raise ctx.error("law.funnels", "expected a list of funnels, one per step: [{p0: 2.4, pinf: 0.03}, ...]",
                            fline)
        funnels = tuple(parse_performance(f, f"law.funnels[{k}]", fline, ctx) for k, f in enumerate(raw))
    saturation = ""
    if "saturation" in given:
        sline = value.lines.get("saturation") if isinstance(value, LineDict) else line
        saturation = given.pop("saturation")
        if not isinstance(saturation, str) or saturation not in SATURATIONS:
            shown = repr(saturation) if isinstance(saturation, str) else kind(saturation)
            raise ctx.error("law.saturation", f"expected one of {', '.join(SATURATIONS)}, got {shown}", sline)
        why = saturation_refusal(family, saturation)
        if why is not None:
            raise ctx.error("law.saturation", why, sline)
        if u_max is None:
            raise ctx.error("law.saturation", f"saturation: {saturation} needs the spec's own actuator limit; add "
                            "u_max (for example u_max: 100) at the top of the spec (agents[i].u_max, where given, "
                            "still overrides it per agent)", sline)
        if saturation == "auxiliary" and family.recursion == "tuning-functions":
            params[C_LAMBDA] = C_LAMBDA_DEFAULT     # the lambda chain's pole (command-filtered: its c_n)
    positive = family.positive + ((C_LAMBDA,) if C_LAMBDA in params else ())
    if "direction" in params and "direction" in given and given["direction"] not in (1, -1):
        raise ctx.error("law.direction", f"expected 1 or -1 (the known sign of g), got {given['direction']!r}", line)
    for key, v in given.items():
        if key not in params:
            names = sorted(params) + (["funnels"] if family.takes_funnels else [])
            takes = (f"it takes {', '.join(names)}" if names else "it takes no parameters")
            if key == C_LAMBDA:
                takes += " (c_lambda is the parameter of saturation: auxiliary on the tuning-function laws)"
            raise ctx.error(f"law.{key}", f"unknown parameter of law family {name}; {did_you_mean(key, names)}{takes}",
                            value.lines.get(key) if isinstance(value, LineDict) else line)
        params[key] = float(ctx.number(v, f"law.{key}", line, positive=key in positive))
    return name, tuple(sorted(params.items())), funnels, saturation


def parse_performance(value: Any, field: str, line: int | None, ctx: Ctx) -> Performance:
    m = ctx.mapping(value, field, line)
    ctx.keys(m, field, *SECTIONS["funnel"])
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
