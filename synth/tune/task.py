"""What runs on a worker: one run of one trial's design (a nominal case or a robustness sample).

The inputs are picklable (a Dask worker may be another machine): the trial's spec text and a
:class:`Job`. The worker derives the law from the text (once per process and trial), simulates
through the generated C (or CasADi) and measures the run with synth compare's definitions
(:func:`synth.compare.metrics.case_row`). Any failure of the run is its outcome, never an error
of the search.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from synth.campaign.draws import Draw, sample_design
from synth.campaign.task import one_thread
from synth.compare.metrics import case_row
from synth.errors import SynthError
from synth.law.backstepping import DerivedLaw, derive
from synth.simulate.options import SimulationOptions
from synth.simulate.run import simulate
from synth.spec.model import Design, loads_spec

RATIO_KEYS = ("zbar_over_rho", "delta_over_beta1", "eps_over_beta2", "e_over_beta")


@dataclass(frozen=True)
class TrialPayload:
    """One trial's design, as it travels to a worker (``point`` and ``manifest_sha256`` are the
    names the campaign engine's Dask runner keys its tasks by)."""
    point: int                  # the trial number
    spec_text: str
    spec_name: str
    order: int
    backend: str
    max_steps: int

    @property
    def manifest_sha256(self) -> str:
        return hashlib.sha256(self.spec_text.encode("utf-8")).hexdigest()


@dataclass(frozen=True)
class Job:
    """One run of a trial: a case of the spec (``sample`` None) or a campaign's sample."""
    point: int                  # the trial number
    index: int                  # the run within the trial
    case: str
    horizon: float
    sample: Draw | None = None
    seed: int = 0               # the Dask runner's key needs one


@dataclass(frozen=True)
class RunResult:
    """One run's outcome: held, why not, how far past a funnel and the figures of the objective."""
    trial: int
    index: int
    label: str                  # "case1" or "sample 3 (case1)"
    held: bool
    failure: str | None
    worst_ratio: float          # max over agents of the four ratios the theory keeps below 1
    simulated_fraction: float   # of the horizon
    peak_command: float         # max |u| the law asked for (NaN: not finite)
    metrics: tuple[tuple[str, float | None], ...]


_LOADED: dict[str, tuple[Design, DerivedLaw, Any]] = {}


def _load(payload: TrialPayload) -> tuple[Design, DerivedLaw, Any]:
    key = payload.manifest_sha256 + payload.backend
    if key not in _LOADED:
        if len(_LOADED) > 8:            # a trial's design is used by its own runs only
            _LOADED.clear()
        design = loads_spec(payload.spec_text, payload.spec_name).at_order(payload.order)
        law = derive(design)
        if payload.backend == "c":
            from synth.simulate.adapters.c_runtime import CBackend
            backend: Any = CBackend(law)
        else:
            backend = "casadi"
        _LOADED[key] = (design, law, backend)
    return _LOADED[key]


def _quiet(message: str) -> None:
    """A run's warning (a projected step limit): the run's outcome says it, a worker prints nothing."""


def _noise(draw: Draw):
    """The campaign's measurement noise of a sample (synth.campaign.task): a function of its seed."""
    rng = np.random.default_rng(draw.noise_seed)
    sigma = draw.noise_sigma
    return lambda t, x: x + sigma * rng.standard_normal(np.shape(x))


def _finite(v: Any) -> float:
    return float(v) if v is not None and math.isfinite(float(v)) else float("nan")


def _label(job: Job) -> str:
    return job.case if job.sample is None else f"sample {job.sample.index} ({job.case})"


def run_job(payload: TrialPayload, job: Job, horizon: float | None = None) -> RunResult:
    """Simulate one run of a trial (``horizon`` is the campaign runner's argument: the job's own
    horizon is used)."""
    try:
        design, law, backend = _load(payload)
        ds, case, ts = design, job.case, None
        if job.sample is not None:
            ds, ts = sample_design(design, job.sample), job.sample.sample_period
            law = replace(law, design=ds)
        opts = SimulationOptions(case=case, quiet=True, backend=backend, horizon=job.horizon, sample_period=ts,
                                 figures=False, max_steps=payload.max_steps, on_warning=_quiet,
                                 measurement_noise=_noise(job.sample) if job.sample and job.sample.noise_sigma > 0
                                 else None)
        with one_thread():
            res = simulate(ds, law, opts)
    except (SynthError, ArithmeticError, ValueError) as exc:
        return RunResult(trial=job.point, index=job.index, label=_label(job), held=False,
                         failure=(str(exc).splitlines() or [type(exc).__name__])[0][:300], worst_ratio=math.inf,
                         simulated_fraction=0.0, peak_command=float("nan"), metrics=())
    cres = res.cases[0]
    row = case_row(ds, cres)
    s = cres.summary
    worst = max(max(getattr(a, k) for k in RATIO_KEYS) for a in s)
    # The unsaturated command where the loop reports it (the actuator-limit work), else the applied u.
    peak_cmd = max(_finite(getattr(a, "peak_u_command", a.peak_u)) for a in s)
    return RunResult(trial=job.point, index=job.index, label=_label(job), held=bool(cres.ok),
                     failure=row["failure"] or (None if cres.ok else f"a bound is broken (max ratio {worst:.3g})"),
                     worst_ratio=_finite(worst) if math.isfinite(worst) else math.inf,
                     simulated_fraction=min(1.0, row["simulated_s"] / job.horizon) if job.horizon > 0 else 1.0,
                     peak_command=peak_cmd,
                     metrics=tuple((k, row[k]) for k in ("ise", "rms_u", "peak_u", "tv_u")))
