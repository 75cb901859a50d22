"""campaign.yaml: the study a campaign runs, validated as strictly as a plant spec.

The format (campaigns/paper_robustness.yaml and campaigns/paper_ts_sweep.yaml are examples)::

    samples: 200            # random draws per design point (--samples overrides it)
    seed: 1                 # the master seed: sample k's draws depend on (seed, k) only
    horizon: 2.0            # simulated seconds per sample
    backend: c              # c (the generated C, built once per design) or casadi
    max_steps: 50000        # optional: solver steps per sample; past it the sample fails ("step limit")
    cases: [case1, case2]   # optional: the spec's cases whose g a sample starts from (default: all)
    draws:                  # optional; every entry is optional
      theta: {dist: uniform, spread: 0.3}    # theta (1 + U(-s, s)); normal: theta (1 + s N(0, 1))
      g: {family: scale, low: 0.5, high: 1.5, both_signs: false}
         # scale:  g = a g_spec(x, t),  a ~ U(low, high)  (both_signs: a random sign too)
         # smooth: g = sign (a + b sin(w t + p)), a ~ U(low, high), b = amplitude a, w ~ U(0, omega)
      initial: {fraction: 0.5}   # yhat(0), x(0) drawn inside this fraction of each initial funnel
      noise: {sigma: 0.001}      # Gaussian noise on the sampled x (needs a sample period)
      sample_period: 0.001       # Ts of the firmware; absent: continuous-time controllers
      network: {delay: {low: 0, high: 1.0e-3}, loss: {low: 0, high: 0.2}}
                                 # every edge's delay (s) and loss probability drawn per sample
                                 # (the spec's simulation.network, or an ideal one, otherwise);
                                 # its seed is the sample's (needs a sample period)
    sweep:                  # optional: design points; every point gets `samples` draws
      mode: grid            # grid: every combination; random: `points` draws in [low, high]
      points: 8             # random only
      parameters:
        sample_period: [0.0005, 0.001]       # grid: a list of values; random: {low: , high: }
        beta2.pinf: [0.03, 0.1]
        nussbaum: ["exp(chi**2)*sin(pi*chi/2)", "chi**2*cos(chi)"]   # lists only
        network.delay: [0, 1.0e-4, 1.0e-3]   # also network.loss and network.period (s)

Sweepable: ``c`` (every c_{i,k}), ``gamma``, ``filter_c`` (every agent), ``rho.pinf``,
``beta2.pinf``, ``lambda``, ``u_max``, ``nussbaum``, and ``sample_period``, ``network.delay``,
``network.loss`` and ``network.period`` (these four need no new derivation and build; the
network ones set every edge of the spec's ``simulation.network``, see synth.network.model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from synth.errors import SpecError
from synth.simulate.options import MAX_STEPS, check_sampling
from synth.spec.yamlio import LineDict, LineList, load_yaml

DESIGN_PARAMETERS = ("c", "gamma", "filter_c", "rho.pinf", "beta2.pinf", "lambda", "u_max", "nussbaum")
NETWORK_PARAMETERS = ("network.delay", "network.loss", "network.period")
SWEEP_PARAMETERS = DESIGN_PARAMETERS + ("sample_period",) + NETWORK_PARAMETERS
MAX_SAMPLES = 1_000_000

# Every mapping of campaign.yaml: (required keys, optional keys), and each key's meaning. The
# validator below checks each mapping against this table and docs/ prints its reference from
# it (docs/gen_reference.py), so the two cannot disagree on which keys exist.
SECTIONS: dict[str, tuple[frozenset[str], frozenset[str]]] = {
    "": (frozenset({"samples", "seed", "horizon"}), frozenset({"backend", "cases", "draws", "sweep", "max_steps"})),
    "draws": (frozenset(), frozenset({"theta", "g", "initial", "noise", "sample_period", "network"})),
    "draws.theta": (frozenset({"dist", "spread"}), frozenset()),
    "draws.g": (frozenset({"family"}), frozenset({"low", "high", "both_signs", "amplitude", "omega"})),
    "draws.initial": (frozenset({"fraction"}), frozenset()),
    "draws.noise": (frozenset({"sigma"}), frozenset()),
    "draws.network": (frozenset(), frozenset({"delay", "loss"})),
    "sweep": (frozenset({"parameters"}), frozenset({"mode", "points"})),
}
DESCRIPTIONS: dict[str, str] = {
    "samples": "random draws per design point (1..1000000; --samples overrides it)",
    "seed": "the master seed: sample k's draws depend on (seed, k) only",
    "horizon": "simulated seconds per sample",
    "backend": "c (the generated C, built once per design; default) or casadi",
    "cases": "the spec's cases whose g a sample starts from (default: all)",
    "max_steps": "solver steps per sample; past it the sample fails with \"step limit\"",
    "draws": "what is drawn per sample; every entry is optional",
    "draws.theta": "the true parameters: uniform: theta (1 + U(-s, s)); normal: theta (1 + s N(0, 1))",
    "draws.theta.dist": "none, uniform or normal",
    "draws.theta.spread": "s, the relative spread (0..10)",
    "draws.g": "the control gain g of a sample",
    "draws.g.family": "none; scale: g = a g_spec(x, t), a ~ U(low, high); "
                      "smooth: g = sign (a + b sin(w t + p)), b = amplitude a, w ~ U(0, omega)",
    "draws.g.low": "lower end of a's range (> 0; default 1)",
    "draws.g.high": "upper end of a's range (>= low; default low)",
    "draws.g.both_signs": "scale: a random sign too (default false)",
    "draws.g.amplitude": "smooth: b = amplitude a, 0 <= amplitude < 1 keeps the sign (default 0.2)",
    "draws.g.omega": "smooth: w ~ U(0, omega), rad/s (default 1)",
    "draws.initial": "draw yhat(0) and x(0) inside a fraction of each initial funnel",
    "draws.initial.fraction": "that fraction (0..0.99)",
    "draws.noise": "Gaussian noise on the sampled x (needs a sample period)",
    "draws.noise.sigma": "its standard deviation",
    "draws.sample_period": "Ts of the firmware, s; absent: continuous-time controllers",
    "draws.network": "every edge's delay and loss drawn per sample on the spec's simulation.network "
                     "(or an ideal one); needs a sample period",
    "draws.network.delay": "s: a number, or {low, high} drawn uniformly",
    "draws.network.loss": "drop probability below 1: a number, or {low, high} drawn uniformly",
    "sweep": "design points; every point gets `samples` draws",
    "sweep.mode": "grid (every combination; default) or random (`points` draws in [low, high])",
    "sweep.points": "random only: the number of design points",
    "sweep.parameters": "name: a list of values (grid), or {low, high} (random; not nussbaum); "
                        "names: " + ", ".join(SWEEP_PARAMETERS),
}
MAX_POINTS = 10_000
MAX_HORIZON = 1e4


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


@dataclass(frozen=True)
class Range:
    """A parameter of a random sweep drawn uniformly in [low, high]."""
    low: float
    high: float


@dataclass(frozen=True)
class Sweep:
    mode: str = "grid"
    points: int = 1
    # name -> a tuple of values (grid: every one; random: one drawn per point) or a Range
    parameters: tuple[tuple[str, tuple[Any, ...] | Range], ...] = ()


@dataclass(frozen=True)
class CampaignConfig:
    """A validated campaign.yaml.

    Attributes
    ----------
    samples : int
        Random draws per design point.
    seed : int
        The master seed.
    horizon : float
        Simulated seconds per sample.
    backend : str
        ``"c"`` or ``"casadi"``.
    cases : tuple of str or None
        The spec cases a sample's g starts from (None: all).
    draws : Draws
        What is drawn per sample.
    sweep : Sweep
        The design points.
    source : str
        The file's text, stored with the results so that a resume can check it.
    path : str
        The file's name, for messages.
    max_steps : int
        The implicit solver's step cap per sample (a stiff sample fails with "step limit").
    """
    samples: int
    seed: int
    horizon: float
    backend: str = "c"
    cases: tuple[str, ...] | None = None
    draws: Draws = Draws()
    sweep: Sweep = Sweep()
    source: str = field(default="", repr=False)
    path: str = "campaign.yaml"
    max_steps: int = MAX_STEPS
    cases_line: int | None = None


class _Check:
    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, fld: str, message: str, line: int | None) -> SpecError:
        return SpecError(message, path=self.path, field=fld, line=line)

    def mapping(self, value: Any, fld: str, line: int | None) -> LineDict:
        if not isinstance(value, dict):
            raise self.error(fld, f"must be a mapping (key: value), not {type(value).__name__}", line)
        return value if isinstance(value, LineDict) else LineDict(value)

    def keys(self, m: LineDict, fld: str, required: set[str] | frozenset[str],
             optional: set[str] | frozenset[str]) -> None:
        for k in m:
            if k not in required | optional:
                allowed = ", ".join(sorted(required | optional))
                raise self.error(f"{fld}.{k}" if fld else str(k), f"unknown key; use one of {allowed}",
                                 m.lines.get(k, m.line))
        for k in sorted(required - set(m)):
            raise self.error(f"{fld}.{k}" if fld else k, "is missing", m.line)

    def number(self, value: Any, fld: str, line: int | None, *, low: float | None = None,
               high: float | None = None, strict_low: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(fld, f"must be a number, not {value!r}", line)
        v = float(value)
        if not math.isfinite(v):
            raise self.error(fld, f"must be finite, not {value!r}", line)
        if low is not None and (v < low or (strict_low and v == low)):
            raise self.error(fld, f"must be {'>' if strict_low else '>='} {low:g}, not {v:g}", line)
        if high is not None and v > high:
            raise self.error(fld, f"must be at most {high:g}, not {v:g}", line)
        return v

    def integer(self, value: Any, fld: str, line: int | None, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(fld, f"must be a whole number, not {value!r}", line)
        if not low <= value <= high:
            raise self.error(fld, f"must be in {low}..{high}, not {value}", line)
        return int(value)

    def choice(self, value: Any, fld: str, line: int | None, options: tuple[str, ...]) -> str:
        if value not in options:
            raise self.error(fld, f"{value!r} is not one of {', '.join(options)}", line)
        return str(value)


def _draws(c: _Check, raw: Any, line: int | None, horizon: float) -> Draws:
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
        _period(c, ts, horizon, "draws.sample_period", ln("sample_period"))
    net = None
    if "network" in m:
        nm = c.mapping(m["network"], "draws.network", ln("network"))
        c.keys(nm, "draws.network", *SECTIONS["draws.network"])
        bounds = {}
        for key in ("delay", "loss"):
            if key not in nm:
                continue
            fld, v, vl = f"draws.network.{key}", nm[key], nm.lines.get(key)
            if isinstance(v, dict):
                r = c.mapping(v, fld, vl)
                c.keys(r, fld, {"low", "high"}, set())
                lo = _network_value(c, key, r["low"], f"{fld}.low", r.lines.get("low"))
                hi = _network_value(c, key, r["high"], f"{fld}.high", r.lines.get("high"))
                if hi < lo:
                    raise c.error(f"{fld}.high", f"must be at least low = {lo:g}, not {hi:g}", r.lines.get("high"))
            else:
                lo = hi = _network_value(c, key, v, fld, vl)
            bounds[key] = (lo, hi)
        net = NetworkDraw(**bounds)
    return Draws(theta=theta, g=g, initial_fraction=frac, noise_sigma=sigma, sample_period=ts, network=net)


def _network_value(c: _Check, key: str, v: Any, fld: str, ln: int | None) -> float:
    """A network parameter: delay and period in seconds (period > 0), loss a probability below 1."""
    if key in ("delay", "network.delay"):
        return c.number(v, fld, ln, low=0, high=1e3)
    if key in ("loss", "network.loss"):
        x = c.number(v, fld, ln, low=0, high=1)
        if x >= 1:
            raise c.error(fld, "a loss of 1 drops every packet; give a probability below 1", ln)
        return x
    return c.number(v, fld, ln, low=0, high=1e3, strict_low=True)


def _sweep(c: _Check, raw: Any, line: int | None, horizon: float) -> Sweep:
    m = c.mapping(raw, "sweep", line)
    c.keys(m, "sweep", *SECTIONS["sweep"])
    mode = c.choice(m.get("mode", "grid"), "sweep.mode", m.lines.get("mode"), ("grid", "random"))
    if mode == "grid" and "points" in m:
        raise c.error("sweep.points", "is for mode: random; a grid has every combination of the lists",
                      m.lines.get("points"))
    points = c.integer(m.get("points", 1), "sweep.points", m.lines.get("points"), 1, MAX_POINTS)
    pm = c.mapping(m["parameters"], "sweep.parameters", m.lines.get("parameters"))
    if not pm:
        raise c.error("sweep.parameters", "give at least one parameter to sweep", m.lines.get("parameters"))
    params: list[tuple[str, tuple[Any, ...] | Range]] = []
    total = 1
    for name, val in pm.items():
        fld = f"sweep.parameters.{name}"
        ln = pm.lines.get(name)
        if name not in SWEEP_PARAMETERS:
            raise c.error(fld, f"cannot be swept; use one of {', '.join(SWEEP_PARAMETERS)}", ln)
        if isinstance(val, list) and not isinstance(val, dict):
            if not val:
                raise c.error(fld, "give at least one value", ln)
            if name == "nussbaum":
                if not all(isinstance(v, str) for v in val):
                    raise c.error(fld, "give Nussbaum functions of chi as strings", ln)
                vals: tuple[Any, ...] = tuple(val)
            else:
                vals = tuple(_swept_number(c, name, v, fld, ln) for v in val)
            if len(set(vals)) != len(vals):
                raise c.error(fld, "lists a value twice", ln)
            if name == "sample_period":
                for v in vals:
                    _period(c, v, horizon, fld, ln)
            params.append((name, vals))
            total *= len(vals)
        elif isinstance(val, dict):
            if mode != "random":
                raise c.error(fld, "a grid needs a list of values; {low, high} is for mode: random", ln)
            if name == "nussbaum":
                raise c.error(fld, "give a list of Nussbaum functions", ln)
            r = c.mapping(val, fld, ln)
            c.keys(r, fld, {"low", "high"}, set())
            lo = _swept_number(c, name, r["low"], f"{fld}.low", r.lines.get("low"))
            hi = _swept_number(c, name, r["high"], f"{fld}.high", r.lines.get("high"))
            if hi <= lo:
                raise c.error(f"{fld}.high", f"must be above low = {lo:g}", r.lines.get("high"))
            if name == "sample_period":
                _period(c, lo, horizon, f"{fld}.low", r.lines.get("low"))
                _period(c, hi, horizon, f"{fld}.high", r.lines.get("high"))
            params.append((name, Range(lo, hi)))
        else:
            raise c.error(fld, "give a list of values (or {low, high} with mode: random)", ln)
    if mode == "grid" and total > MAX_POINTS:
        raise c.error("sweep.parameters", f"the grid has {total} points, more than {MAX_POINTS}",
                      m.lines.get("parameters"))
    return Sweep(mode=mode, points=points, parameters=tuple(params))


def _period(c: _Check, ts: float, horizon: float, fld: str, ln: int | None) -> None:
    """A sample period the simulator runs over the horizon (each sample would refuse it otherwise)."""
    try:
        check_sampling(ts, horizon)
    except SpecError as exc:
        raise c.error(fld, exc.reason, ln) from None


def _swept_number(c: _Check, name: str, v: Any, fld: str, ln: int | None) -> float:
    if name in NETWORK_PARAMETERS:
        return _network_value(c, name, v, fld, ln)
    # The spec's own validation re-checks every value in context (pinf < p0, lambda > iota, ...).
    return c.number(v, fld, ln, low=0, high=1e12, strict_low=True)


def parse_config(data: Any, path: str) -> CampaignConfig:
    """Validate the parsed YAML of a campaign file.

    Parameters
    ----------
    data : object
        The file's YAML, as :func:`synth.spec.yamlio.load_yaml` returns it.
    path : str
        The file name, for messages.

    Returns
    -------
    CampaignConfig
        The validated study.
    """
    c = _Check(path)
    m = c.mapping(data, "", None)
    c.keys(m, "", *SECTIONS[""])
    ln = m.lines.get
    cases = None
    if "cases" in m:
        cv = m["cases"]
        if not isinstance(cv, LineList | list) or not cv or not all(isinstance(x, str) for x in cv):
            raise c.error("cases", "give a list of case names of the spec, such as [case1, case2]", ln("cases"))
        cases = tuple(cv)
    horizon = c.number(m["horizon"], "horizon", ln("horizon"), low=1e-6, high=MAX_HORIZON)
    draws = _draws(c, m["draws"], ln("draws"), horizon) if "draws" in m else Draws()
    sweep = _sweep(c, m["sweep"], ln("sweep"), horizon) if "sweep" in m else Sweep()
    swept = {k for k, _ in sweep.parameters}
    has_ts = draws.sample_period is not None or "sample_period" in swept
    if (draws.network is not None or swept & set(NETWORK_PARAMETERS)) and not has_ts:
        raise c.error("draws.network" if draws.network is not None else "sweep.parameters",
                      "a network carries the packets of sampled controllers: give draws.sample_period "
                      "(or sweep it)", ln("draws") if draws.network is not None else ln("sweep"))
    if draws.noise_sigma > 0 and not has_ts:
        raise c.error("draws.noise", "measurement noise is added where the firmware samples x: give "
                      "draws.sample_period (or sweep it)", ln("draws"))
    return CampaignConfig(
        samples=c.integer(m["samples"], "samples", ln("samples"), 1, MAX_SAMPLES),
        seed=c.integer(m["seed"], "seed", ln("seed"), 0, 2**63 - 1),
        horizon=horizon,
        backend=c.choice(m.get("backend", "c"), "backend", ln("backend"), ("c", "casadi")),
        cases=cases, cases_line=ln("cases"), draws=draws, sweep=sweep, path=path,
        max_steps=c.integer(m.get("max_steps", MAX_STEPS), "max_steps", ln("max_steps"), 1, MAX_STEPS))


def load_config(path: str | Path) -> CampaignConfig:
    """Read and validate a campaign file.

    Parameters
    ----------
    path : str or Path
        The campaign YAML.

    Returns
    -------
    CampaignConfig
        The validated study, with the file's text in ``source``.
    """
    p = Path(path)
    data, raw = load_yaml(p, what="the campaign config")
    cfg = parse_config(data, str(p))
    return replace(cfg, source=raw.decode("utf-8"))
