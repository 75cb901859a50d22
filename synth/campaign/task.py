"""What runs on a worker: one sample of one design, from picklable inputs only.

A :class:`DesignPayload` carries the design point's spec text (not a path: a Dask worker may
be another machine) and the sha256 of the package manifest the client rendered. The worker
derives the law from that text once per process, renders the package again and refuses to
run when its manifest differs (another synth, CasADi or template version on that machine would
otherwise simulate other code than the client built). With the C backend it builds the package
in its own cache (:func:`synth.emit.cache.cached_folder`: once per machine, the build is locked)
and keeps the loaded library for every later sample of that design.

Every sample runs with BLAS and OpenMP at one thread (:func:`one_thread`): scipy's OpenBLAS
factors Radau's Newton matrices in another order with two threads than with one, which moves
the last bits of a continuous-mode trajectory (and, for a stiff sample, its outcome). Dask's
nanny starts its workers at one thread, a local pool's would have as many as the machine has
cores: with the limit set here, in the task, a sample's row is the same wherever it ran.
"""

from __future__ import annotations

import hashlib
import io
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from synth.campaign.draws import Draw, sample_design
from synth.campaign.store import RATIOS, SampleRow
from synth.emit.package import MANIFEST, render
from synth.errors import GenerationError, SynthError
from synth.law.backstepping import DerivedLaw, derive
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.continuous import default_integrator
from synth.simulate.options import SimulationOptions
from synth.simulate.run import simulate
from synth.spec.model import Design, loads_spec

TRAJECTORY_ROWS = 400           # rows kept of each sample's trajectory, for the worst-sample figure


@dataclass(frozen=True)
class DesignPayload:
    """One design point, as it travels to a worker."""
    point: int
    spec_text: str
    spec_name: str
    order: int
    backend: str
    manifest_sha256: str
    max_steps: int = 50_000
    # The continuous-time integrator the client's default runs ("CVODE" or "Radau": whether SUNDIALS
    # is installed there); "" where none is (a sampled design point, the casadi backend). A worker
    # whose default would run another refuses, as for another manifest: its rows would differ.
    integrator: str = ""


def manifest_digest(law: DerivedLaw) -> str:
    """The sha256 of the rendered package's manifest (which holds every file's sha256)."""
    return hashlib.sha256(render(law).files[MANIFEST].encode("utf-8")).hexdigest()


_LOADED: dict[tuple[str, str], tuple[Design, DerivedLaw, Any]] = {}


def load_design(payload: DesignPayload) -> tuple[Design, DerivedLaw, Any]:
    """The design, its law and its backend on this worker (derived and built once per process)."""
    key = (payload.manifest_sha256, payload.backend)
    if key not in _LOADED:
        design = loads_spec(payload.spec_text, payload.spec_name).at_order(payload.order)
        law = derive(design)
        got = manifest_digest(law)
        if got != payload.manifest_sha256:
            raise GenerationError(f"design point {payload.point}: this worker renders a package with manifest "
                                  f"sha256 {got[:16]}, not the client's {payload.manifest_sha256[:16]}; "
                                  "install the same synth, CasADi and templates on every worker")
        backend = CBackend(law) if payload.backend == "c" else "casadi"
        _LOADED[key] = (design, law, backend)
    # On every call: a worker process outlives a campaign, and a sampled point of the same design
    # (nothing to agree on) may have loaded it first.
    here = default_integrator() if payload.integrator else ""
    if here != payload.integrator:
        raise GenerationError(f"design point {payload.point}: this worker integrates the continuous loop "
                              f"with {here}, the client with {payload.integrator} (SUNDIALS' CVODE is "
                              f"{'missing' if here == 'Radau' else 'installed'} here); install "
                              "libsundials-dev on every machine of the campaign, or on none")
    return _LOADED[key]


def one_thread() -> threadpool_limits:
    """A context in which every BLAS and OpenMP library runs one thread (then as before).

    threadpoolctl limits the libraries loaded when the context opens. scipy's own OpenBLAS comes
    with scipy.linalg, which Radau imports when it first runs (synth.simulate.integrator): loaded
    inside the context it ran unlimited, and a trial's result differed in its last bits between a
    process that had loaded it before and one that had not. So it is loaded first."""
    import scipy.linalg  # noqa: F401

    return threadpool_limits(limits=1)


def _noise(draw: Draw):
    rng = np.random.default_rng(draw.noise_seed)
    sigma = draw.noise_sigma
    # Called once per sample period, in order: the signal is a function of the seed alone.
    return lambda t, x: x + sigma * rng.standard_normal(np.shape(x))


def _trajectory(case) -> bytes:
    tr = case.trajectory
    t = np.asarray(tr.t)
    keep = np.unique(np.linspace(0, len(t) - 1, min(len(t), TRAJECTORY_ROWS)).round().astype(int))
    with np.errstate(all="ignore"):
        arrays = {"t": t[keep], "e": tr["e"][keep], "beta": tr["beta"][keep],
                  "eps": tr["eps"][keep], "beta2": tr["beta2"][keep],
                  "zbar": tr["zbar"][keep], "rho": tr["rho"][keep], "u": tr["u"][keep], "chi": tr["chi"][keep]}
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()


def run_sample(payload: DesignPayload, draw: Draw, horizon: float, keep_trajectory: bool = True) -> SampleRow:
    """Simulate one sample; any failure (a funnel left, an error) is the sample's outcome.

    Parameters
    ----------
    payload : DesignPayload
        The design point.
    draw : Draw
        The sample's parameters.
    horizon : float
        Simulated seconds.
    keep_trajectory : bool
        Store a thinned trajectory with the row (for the worst-sample figure).

    Returns
    -------
    SampleRow
        The row the store keeps.
    """
    wall = time.perf_counter()
    design, law, backend = load_design(payload)
    params = draw.as_dict()
    nan = float("nan")
    try:
        ds = sample_design(design, draw)
        opts = SimulationOptions(case=draw.case, quiet=True, backend=backend, horizon=horizon,
                                 sample_period=draw.sample_period, figures=False, max_steps=payload.max_steps,
                                 measurement_noise=_noise(draw) if draw.noise_sigma > 0 else None)
        with one_thread():
            res = simulate(ds, replace(law, design=ds), opts)
    except (SynthError, ArithmeticError, ValueError) as exc:
        return SampleRow(point=draw.point, j=draw.index, seed=draw.seed, params=params, held=False,
                         failure_kind="error", failure_agent=None, failure_time=None, failure_signal=None,
                         message=(str(exc).splitlines() or [type(exc).__name__])[0][:500],
                         ratios=dict.fromkeys(RATIOS, nan), worst_agent=None, peak_u=nan, peak_chi=nan,
                         wall_time=time.perf_counter() - wall)
    case = res.cases[0]
    # Each signal's worst agent: the one whose ratio of that signal is largest (the agent of
    # the sample's worst signal may have another signal well inside its funnel).
    tops = {k: max(case.summary, key=lambda a: getattr(a, k)) for k in RATIOS}
    ratios = {k: getattr(tops[k], k) for k in RATIOS}
    worst = max(case.summary, key=lambda a: max(getattr(a, k) for k in RATIOS))
    f = case.failure
    msg = f.message if f is not None else ("; ".join(res.messages())[:500] or None)
    return SampleRow(
        point=draw.point, j=draw.index, seed=draw.seed, params=params, held=case.ok,
        failure_kind=f.kind if f is not None else (None if case.ok else "bound broken"),
        failure_agent=f.agent if f is not None else (None if case.ok else worst.agent),
        failure_time=f.time if f is not None else None,
        failure_signal=f.signal if f is not None else None, message=msg,
        ratios=ratios, worst_agent=worst.agent, agents={k: tops[k].agent for k in RATIOS},
        peak_u=max(a.peak_u for a in case.summary),
        peak_u_command=max(a.peak_u_command for a in case.summary),
        u_saturated_fraction=max(a.u_saturated_fraction for a in case.summary),
        peak_chi=max(a.peak_chi for a in case.summary), wall_time=time.perf_counter() - wall,
        trajectory=_trajectory(case) if keep_trajectory else None, **packets(case.network))


def packets(network: dict | None) -> dict[str, float]:
    """Over the run's triggered edges (those with ``periodic`` in the summary's network block):
    total sent / total periodic and the smallest inter-event time; NaN when none is triggered."""
    edges = [e for e in (network or {}).get("edges", ()) if "periodic" in e]
    periodic = sum(e["periodic"] for e in edges)
    gaps = [e["min_interval"] for e in edges if e["min_interval"] is not None]
    return {"packet_fraction": sum(e["sent"] for e in edges) / periodic if periodic else float("nan"),
            "min_interval": min(gaps) if gaps else float("nan")}


def empty_task(payload: DesignPayload, draw: Draw, horizon: float, keep_trajectory: bool = True) -> SampleRow:
    """A task that does nothing: the scheduling overhead per task (benchmarks/campaign.py)."""
    nan = float("nan")
    return SampleRow(point=draw.point, j=draw.index, seed=draw.seed, params={}, held=True, failure_kind=None,
                     failure_agent=None, failure_time=None, failure_signal=None, message=None,
                     ratios=dict.fromkeys(RATIOS, nan), worst_agent=None, peak_u=nan, peak_chi=nan, wall_time=0.0)
