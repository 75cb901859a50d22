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
        law: [paper, nussbaum]               # tracking-law families (lists only), with their defaults
                                             # (the spec's own law: mapping for the family it names)
        network.delay: [0, 1.0e-4, 1.0e-3]   # also network.loss and network.period (s)
        network.trigger.sigma: [0.02, 0.05]  # also .dwell (s), .floor, .threshold: every triggered edge

Sweepable: ``c`` (every c_{i,k}), ``gamma``, ``filter_c`` (every agent), ``rho.pinf``,
``beta2.pinf``, ``lambda``, ``u_max``, ``nussbaum``, ``law`` (family names of synth.families; a
family that needs ``gain:`` needs it on every agent of the spec), and ``sample_period``, ``network.delay``,
``network.loss``, ``network.period`` and ``network.trigger.sigma``, ``.dwell``, ``.floor`` and
``.threshold`` (these need no new derivation and build; the network ones set every edge of the
spec's ``simulation.network``, see synth.network.model, the trigger ones every edge the spec
triggers, see synth.campaign.trigger_sweep).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from synth.campaign.config_check import Check, check_period
from synth.campaign.config_draws import (
    Draws,
    GDraw,
    NetworkDraw,
    ThetaDraw,
    network_value,
    parse_draws,
)
from synth.campaign.config_schema import (
    DESCRIPTIONS,
    DESIGN_PARAMETERS,
    MAX_HORIZON,
    MAX_POINTS,
    MAX_SAMPLES,
    NETWORK_PARAMETERS,
    SECTIONS,
    SWEEP_PARAMETERS,
    TEXT_PARAMETERS,
)
from synth.compose import COMMANDS, cell, conflicts, features
from synth.simulate.options import MAX_STEPS
from synth.spec.checks import did_you_mean
from synth.spec.yamlio import LineList, load_yaml

# Re-exported: the names this module held before the schema, the checks and the draws moved out.
__all__ = ["DESCRIPTIONS", "DESIGN_PARAMETERS", "MAX_HORIZON", "MAX_POINTS", "MAX_SAMPLES", "NETWORK_PARAMETERS",
           "SECTIONS", "SWEEP_PARAMETERS", "CampaignConfig", "Draws", "GDraw", "NetworkDraw", "Range", "Sweep",
           "ThetaDraw", "load_config", "parse_config"]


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


def _sweep(c: Check, raw: Any, line: int | None, horizon: float) -> Sweep:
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
            raise c.error(fld, f"cannot be swept; {did_you_mean(name, SWEEP_PARAMETERS)}use one of "
                          f"{', '.join(SWEEP_PARAMETERS)}", ln)
        if isinstance(val, list) and not isinstance(val, dict):
            if not val:
                raise c.error(fld, "give at least one value", ln)
            if name == "nussbaum":
                if not all(isinstance(v, str) for v in val):
                    raise c.error(fld, "give Nussbaum functions of chi as strings", ln)
                vals: tuple[Any, ...] = tuple(val)
            elif name == "law":
                vals = tuple(_law_name(c, v, fld, ln) for v in val)
            else:
                vals = tuple(_swept_number(c, name, v, fld, ln) for v in val)
            if len(set(vals)) != len(vals):
                raise c.error(fld, "lists a value twice", ln)
            if name == "sample_period":
                for v in vals:
                    check_period(c, v, horizon, fld, ln)
            params.append((name, vals))
            total *= len(vals)
        elif isinstance(val, dict):
            if mode != "random":
                raise c.error(fld, "a grid needs a list of values; {low, high} is for mode: random", ln)
            if name in TEXT_PARAMETERS:
                raise c.error(fld, "give a list of Nussbaum functions" if name == "nussbaum"
                              else "give a list of law family names", ln)
            r = c.mapping(val, fld, ln)
            c.keys(r, fld, {"low", "high"}, set())
            lo = _swept_number(c, name, r["low"], f"{fld}.low", r.lines.get("low"))
            hi = _swept_number(c, name, r["high"], f"{fld}.high", r.lines.get("high"))
            if hi <= lo:
                raise c.error(f"{fld}.high", f"must be above low = {lo:g}", r.lines.get("high"))
            if name == "sample_period":
                check_period(c, lo, horizon, f"{fld}.low", r.lines.get("low"))
                check_period(c, hi, horizon, f"{fld}.high", r.lines.get("high"))
            params.append((name, Range(lo, hi)))
        else:
            raise c.error(fld, "give a list of values (or {low, high} with mode: random)", ln)
    if mode == "grid" and total > MAX_POINTS:
        raise c.error("sweep.parameters", f"the grid has {total} points, more than {MAX_POINTS}",
                      m.lines.get("parameters"))
    return Sweep(mode=mode, points=points, parameters=tuple(params))


def _law_name(c: Check, v: Any, fld: str, ln: int | None) -> str:
    from synth import families
    if not isinstance(v, str) or v not in families.names():
        shown = repr(v) if isinstance(v, str | int | float) and len(repr(v)) <= 40 else "this value"
        raise c.error(fld, f"{shown} is not a law family; {did_you_mean(v, families.names())}use one of: "
                      f"{', '.join(families.names())}", ln)
    return v


def _swept_number(c: Check, name: str, v: Any, fld: str, ln: int | None) -> float:
    if name in NETWORK_PARAMETERS:
        return network_value(c, name, v, fld, ln)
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
    c = Check(path)
    m = c.mapping(data, "", None)
    c.keys(m, "", *SECTIONS[""])
    ln = m.lines.get
    cases = None
    if "cases" in m:
        cv = m["cases"]
        if not isinstance(cv, LineList | list) or not cv or not all(isinstance(x, str) for x in cv):
            raise c.error("cases", "give a list of case names of the spec, such as [case1, case2]", ln("cases"))
        if len(set(cv)) < len(cv):      # a repeated case would weigh double in every hold rate
            twice = next(x for x in cv if list(cv).count(x) > 1)
            raise c.error("cases", f"names the case {twice!r} twice; list each case once", ln("cases"))
        cases = tuple(cv)
    horizon = c.number(m["horizon"], "horizon", ln("horizon"), low=1e-6, high=MAX_HORIZON)
    draws = parse_draws(c, m["draws"], ln("draws"), horizon) if "draws" in m else Draws()
    sweep = _sweep(c, m["sweep"], ln("sweep"), horizon) if "sweep" in m else Sweep()
    swept = {k for k, _ in sweep.parameters}
    has_ts = draws.sample_period is not None or "sample_period" in swept
    if (draws.network is not None or swept & set(NETWORK_PARAMETERS)) and not has_ts:
        raise c.error("draws.network" if draws.network is not None else "sweep.parameters",
                      _refusal("campaign", "network"), ln("draws") if draws.network is not None else ln("sweep"))
    if draws.noise_sigma > 0 and not has_ts:
        raise c.error("draws.noise", _refusal("campaign", "noise"), ln("draws"))
    if draws.noise_sigma > 0 and draws.network is not None:
        raise c.error("draws.noise", f"{COMMANDS['campaign-sampled']}: draws.noise with draws.network: "
                      f"{conflicts()[frozenset({'noise', 'network'})]}", ln("draws"))
    return CampaignConfig(
        samples=c.integer(m["samples"], "samples", ln("samples"), 1, MAX_SAMPLES),
        seed=c.integer(m["seed"], "seed", ln("seed"), 0, 2**63 - 1),
        horizon=horizon,
        backend=c.choice(m.get("backend", "c"), "backend", ln("backend"), ("c", "casadi")),
        cases=cases, cases_line=ln("cases"), draws=draws, sweep=sweep, path=path,
        max_steps=c.integer(m.get("max_steps", MAX_STEPS), "max_steps", ln("max_steps"), 1, MAX_STEPS))


def _refusal(command: str, feature: str) -> str:
    """The composition table's refusal (synth.compose), told where the campaign file says it."""
    return f"{COMMANDS[command]} does not combine with {features()[feature][0]}: {cell(command, feature).note}"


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
