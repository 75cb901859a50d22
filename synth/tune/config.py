"""TUNE.yaml: what ``synth tune`` searches, validated as strictly as a spec (one line, the key named).

The format (every key is optional; ``synth tune`` without ``--config`` uses these defaults)::

    trials: 40              # trials, the spec's own gains first (--trials overrides)
    seed: 0                 # the sampler's seed: one seed, one result (--seed overrides)
    batch: 4                # trials asked of the sampler at once, run in parallel, told in order
    cases: [case1]          # the spec's cases every trial must hold (--case overrides; default all)
    horizon: 20             # simulated seconds (--horizon overrides; default the spec's)
    backend: c              # c (the generated C) or casadi
    max_steps: 20000        # solver steps per run; a stiffer trial fails ("step limit")
    parameters:             # what is tuned, each a factor on the spec's values in [low, high]
      c: {low: 0.1, high: 10}
      gamma: {}             # {}: the default range 0.1..10
      law.omega_n: {low: 0.5, high: 5}
    objective:              # minimised: the weighted sum of the worst run's figures
      ise: 1                #   (synth compare's definitions)
      rms_u: 0.01
      peak_u: 0.001
      tv_u: 0.001
    robust: robust.yaml     # a campaign file: every one of its samples must hold too

Without ``parameters:`` every tunable parameter the spec has is tuned in the default range.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from synth.campaign.config_check import Check
from synth.simulate.options import MAX_STEPS
from synth.spec.yamlio import LineDict, LineList, load_yaml
from synth.tune.params import DEFAULT_HIGH, DEFAULT_LOW, all_tunables, tunable

METRICS = ("ise", "rms_u", "peak_u", "tv_u")
DEFAULT_WEIGHTS = (("ise", 1.0), ("rms_u", 0.01), ("peak_u", 0.001), ("tv_u", 0.001))
DEFAULT_TRIALS = 40
DEFAULT_BATCH = 4
DEFAULT_MAX_STEPS = 20_000
MAX_TRIALS = 100_000
MAX_FACTOR = 1e6

# Every mapping of TUNE.yaml: its keys and their meaning (docs/tune.md lists the same).
KEYS: dict[str, str] = {
    "trials": f"trials, the spec's own gains first (1..{MAX_TRIALS}; default {DEFAULT_TRIALS}; --trials overrides)",
    "seed": "the sampler's seed (default 0; --seed overrides)",
    "batch": f"trials asked at once and run in parallel, told in trial order (default {DEFAULT_BATCH})",
    "cases": "the spec's cases every trial must hold (default all; --case overrides)",
    "horizon": "simulated seconds per run (default the spec's; --horizon overrides)",
    "backend": "c (the generated C; default) or casadi",
    "max_steps": f"solver steps per run; past it the run fails with \"step limit\" (default {DEFAULT_MAX_STEPS})",
    "parameters": "what is tuned: name: {low, high}, factors on the spec's values (default: every tunable "
                  f"parameter the spec has, {DEFAULT_LOW:g}..{DEFAULT_HIGH:g})",
    "objective": "weights of the minimised sum: " + ", ".join(METRICS) + " (default "
                 + ", ".join(f"{k} {w:g}" for k, w in DEFAULT_WEIGHTS) + ")",
    "robust": "a campaign file (path relative to TUNE.yaml): every one of its samples must hold too",
}


@dataclass(frozen=True)
class Range:
    """A parameter's factor range (log-uniform)."""
    name: str
    low: float
    high: float


@dataclass(frozen=True)
class TuneConfig:
    """A validated TUNE.yaml (or the defaults)."""
    trials: int = DEFAULT_TRIALS
    seed: int = 0
    batch: int = DEFAULT_BATCH
    cases: tuple[str, ...] | None = None
    horizon: float | None = None
    backend: str = "c"
    max_steps: int = DEFAULT_MAX_STEPS
    parameters: tuple[Range, ...] | None = None      # None: every tunable parameter of the spec
    weights: tuple[tuple[str, float], ...] = DEFAULT_WEIGHTS
    robust: Path | None = None
    path: str = "TUNE.yaml"
    lines: dict[str, int | None] = field(default_factory=dict, compare=False, repr=False)


class _Check(Check):
    def unknown(self, key: Any, known: list[str], fld: str, line: int | None) -> None:
        close = difflib.get_close_matches(str(key), known, n=1)
        guess = f"did you mean '{close[0]}'? " if close else ""
        raise self.error(f"{fld}.{key}" if fld else str(key),
                         f"unknown key; {guess}expected one of: {', '.join(known)}", line)


def _parameters(c: _Check, raw: Any, line: int | None) -> tuple[Range, ...]:
    m = c.mapping(raw, "parameters", line)
    if not m:
        raise c.error("parameters", "give at least one parameter to tune, or leave parameters: out", line)
    out = []
    for name, val in m.items():
        ln = m.lines.get(name, line)
        try:
            t = tunable(str(name))
        except KeyError:
            c.unknown(name, list(all_tunables()), "parameters", ln)
            raise                       # pragma: no cover - unknown() raises
        fld = f"parameters.{name}"
        r = c.mapping({} if val is None else val, fld, ln)
        for k in r:
            if k not in ("low", "high"):
                c.unknown(k, ["high", "low"], fld, r.lines.get(k, ln))
        lo = c.number(r.get("low", t.low), f"{fld}.low", r.lines.get("low", ln), low=1 / MAX_FACTOR,
                      high=1.0)
        hi = c.number(r.get("high", t.high), f"{fld}.high", r.lines.get("high", ln), low=1.0, high=MAX_FACTOR)
        if hi <= lo:
            raise c.error(f"{fld}.high", f"must be above low = {lo:g}", r.lines.get("high", ln))
        out.append(Range(str(name), lo, hi))
    return tuple(out)


def _objective(c: _Check, raw: Any, line: int | None) -> tuple[tuple[str, float], ...]:
    m = c.mapping(raw, "objective", line)
    weights = []
    for k, v in m.items():
        if k not in METRICS:
            c.unknown(k, list(METRICS), "objective", m.lines.get(k, line))
        weights.append((str(k), c.number(v, f"objective.{k}", m.lines.get(k, line), low=0, high=1e12)))
    if not any(w > 0 for _, w in weights):
        raise c.error("objective", "give at least one weight above 0", line)
    return tuple(sorted(weights, key=lambda kw: METRICS.index(kw[0])))


def _cases(c: _Check, raw: Any, line: int | None) -> tuple[str, ...]:
    if not isinstance(raw, LineList | list) or not raw or not all(isinstance(x, str) for x in raw):
        raise c.error("cases", "give a list of case names of the spec, such as [case1, case2]", line)
    if len(set(raw)) < len(raw):
        raise c.error("cases", "names a case twice; list each case once", line)
    return tuple(raw)


def parse_tune_config(data: Any, path: str) -> TuneConfig:
    """Validate the parsed YAML of a TUNE.yaml (``None``, an empty file: the defaults)."""
    c = _Check(path)
    m = c.mapping(LineDict() if data is None else data, "", None)
    for k in m:
        if k not in KEYS:
            c.unknown(k, list(KEYS), "", m.lines.get(k))
    ln = m.lines.get
    robust = None
    if "robust" in m:
        if not isinstance(m["robust"], str) or not m["robust"].strip():
            raise c.error("robust", "give the path of a campaign file, such as robust.yaml", ln("robust"))
        robust = Path(path).parent / m["robust"]
    return TuneConfig(
        trials=c.integer(m.get("trials", DEFAULT_TRIALS), "trials", ln("trials"), 1, MAX_TRIALS),
        seed=c.integer(m.get("seed", 0), "seed", ln("seed"), 0, 2**32 - 1),
        batch=c.integer(m.get("batch", DEFAULT_BATCH), "batch", ln("batch"), 1, 1000),
        cases=_cases(c, m["cases"], ln("cases")) if "cases" in m else None,
        horizon=c.number(m["horizon"], "horizon", ln("horizon"), low=0, high=1e4, strict_low=True)
        if "horizon" in m else None,
        backend=c.choice(m.get("backend", "c"), "backend", ln("backend"), ("c", "casadi")),
        max_steps=c.integer(m.get("max_steps", DEFAULT_MAX_STEPS), "max_steps", ln("max_steps"), 1, MAX_STEPS),
        parameters=_parameters(c, m["parameters"], ln("parameters")) if "parameters" in m else None,
        weights=_objective(c, m["objective"], ln("objective")) if "objective" in m else DEFAULT_WEIGHTS,
        robust=robust, path=path, lines={k: ln(k) for k in m})


def load_tune_config(path: str | Path | None) -> TuneConfig:
    """Read and validate a TUNE.yaml; None: the defaults."""
    if path is None:
        return TuneConfig()
    data, _ = load_yaml(Path(path), what="the tune config")
    return parse_tune_config(data, str(path))
