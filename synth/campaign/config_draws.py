"""The ``draws:`` section of campaign.yaml: what is drawn per sample, validated."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from synth.campaign.config_check import Check, check_period
from synth.campaign.config_schema import MAX_HORIZON, SECTIONS


@dataclass(frozen=True)
class ThetaDraw:
    dist: str = "none"          # none, uniform, normal
    spread: float = 0.0


@dataclass(frozen=True)
class GDraw:
    family: str = "none"        # none, scale, smooth
    low: float = 1.0
    high: float = 1.0
    both_signs: bool = False
    amplitude: float = 0.2      # smooth: b = amplitude * a (0 <= amplitude < 1 keeps the sign)
    omega: float = 1.0          # smooth: w ~ U(0, omega)


@dataclass(frozen=True)
class NetworkDraw:
    """Every edge's delay and loss probability, each fixed or drawn uniformly per sample."""
    delay: tuple[float, float] | None = None        # (low, high) in seconds
    loss: tuple[float, float] | None = None          # (low, high), high < 1


@dataclass(frozen=True)
class Draws:
    theta: ThetaDraw = ThetaDraw()
    g: GDraw = GDraw()
    initial_fraction: float | None = None
    noise_sigma: float = 0.0
    sample_period: float | None = None
    network: NetworkDraw | None = None


def parse_draws(c: Check, raw: Any, line: int | None, horizon: float) -> Draws:
    """The validated ``draws:`` mapping of a campaign file."""
    m = c.mapping(raw, "draws", line)
    c.keys(m, "draws", *SECTIONS["draws"])
    ln = m.lines.get
    theta = ThetaDraw()
    if "theta" in m:
        t = c.mapping(m["theta"], "draws.theta", ln("theta"))
        c.keys(t, "draws.theta", *SECTIONS["draws.theta"])
        theta = ThetaDraw(dist=c.choice(t["dist"], "draws.theta.dist", t.lines.get("dist"),
                                        ("none", "uniform", "normal")),
                          spread=c.number(t["spread"], "draws.theta.spread", t.lines.get("spread"), low=0,
                                          high=10))
    g = GDraw()
    if "g" in m:
        gm = c.mapping(m["g"], "draws.g", ln("g"))
        c.keys(gm, "draws.g", *SECTIONS["draws.g"])
        gl = gm.lines.get
        fam = c.choice(gm["family"], "draws.g.family", gl("family"), ("none", "scale", "smooth"))
        low = c.number(gm.get("low", 1.0), "draws.g.low", gl("low"), low=0, high=1e6, strict_low=True)
        high = c.number(gm.get("high", low), "draws.g.high", gl("high"), low=0, high=1e6, strict_low=True)
        if high < low:
            raise c.error("draws.g.high", f"must be at least low = {low:g}, not {high:g}", gl("high"))
        both = gm.get("both_signs", False)
        if not isinstance(both, bool):
            raise c.error("draws.g.both_signs", f"must be true or false, not {both!r}", gl("both_signs"))
        amp = c.number(gm.get("amplitude", 0.2), "draws.g.amplitude", gl("amplitude"), low=0, high=0.99)
        omega = c.number(gm.get("omega", 1.0), "draws.g.omega", gl("omega"), low=0, high=1e4)
        g = GDraw(family=fam, low=low, high=high, both_signs=both, amplitude=amp, omega=omega)
    frac = None
    if "initial" in m:
        im = c.mapping(m["initial"], "draws.initial", ln("initial"))
        c.keys(im, "draws.initial", *SECTIONS["draws.initial"])
        frac = c.number(im["fraction"], "draws.initial.fraction", im.lines.get("fraction"), low=0, high=0.99)
    sigma = 0.0
    if "noise" in m:
        nm = c.mapping(m["noise"], "draws.noise", ln("noise"))
        c.keys(nm, "draws.noise", *SECTIONS["draws.noise"])
        sigma = c.number(nm["sigma"], "draws.noise.sigma", nm.lines.get("sigma"), low=0, high=1e3)
    ts = None
    if "sample_period" in m:
        ts = c.number(m["sample_period"], "draws.sample_period", ln("sample_period"), low=0, high=MAX_HORIZON,
                      strict_low=True)
        check_period(c, ts, horizon, "draws.sample_period", ln("sample_period"))
    net = _network_draw(c, m["network"], ln("network")) if "network" in m else None
    return Draws(theta=theta, g=g, initial_fraction=frac, noise_sigma=sigma, sample_period=ts, network=net)


def network_value(c: Check, key: str, v: Any, fld: str, ln: int | None) -> float:
    """A network parameter: delay and period in seconds (period > 0), loss a probability below 1, a
    trigger's number (sigma, dwell in s, floor, threshold) at least 0."""
    if key.startswith("network.trigger."):
        return c.number(v, fld, ln, low=0, high=1e3)
    if key in ("delay", "network.delay"):
        return c.number(v, fld, ln, low=0, high=1e3)
    if key in ("loss", "network.loss"):
        x = c.number(v, fld, ln, low=0, high=1)
        if x >= 1:
            raise c.error(fld, "a loss of 1 drops every packet; give a probability below 1", ln)
        return x
    return c.number(v, fld, ln, low=0, high=1e3, strict_low=True)


def _network_draw(c: Check, raw: Any, line: int | None) -> NetworkDraw:
    """``draws.network``: every edge's delay and loss, each a number or {low, high}."""
    nm = c.mapping(raw, "draws.network", line)
    c.keys(nm, "draws.network", *SECTIONS["draws.network"])
    bounds = {}
    for key in ("delay", "loss"):
        if key not in nm:
            continue
        fld, v, vl = f"draws.network.{key}", nm[key], nm.lines.get(key)
        if isinstance(v, dict):
            r = c.mapping(v, fld, vl)
            c.keys(r, fld, {"low", "high"}, set())
            lo = network_value(c, key, r["low"], f"{fld}.low", r.lines.get("low"))
            hi = network_value(c, key, r["high"], f"{fld}.high", r.lines.get("high"))
            if hi < lo:
                raise c.error(f"{fld}.high", f"must be at least low = {lo:g}, not {hi:g}", r.lines.get("high"))
        else:
            lo = hi = network_value(c, key, v, fld, vl)
        bounds[key] = (lo, hi)
    return NetworkDraw(**bounds)
