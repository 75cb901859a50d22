"""``synth fmu-test``: the closed loop with every agent as its FMU under fmpy, compared sample
by sample with the host's sampled run.

The FMUs are the ones ``synth --plant P --fmu`` writes, built here in a temporary folder and
kept in ``--out``. fmpy loads each (its binary, through the FMI functions an importer calls),
and this loop plays the co-simulation master the way the host's sampled loop runs: at each
sample t_k = k Ts every agent's inputs are the plants' states and its in-neighbours' filter
states at t_k (the FMUs' yhat outputs, which only doStep changes), u_i(t_k) is read (direct
feedthrough), the plants are integrated over the sample with u held, by the very CasADi
function the host's loop uses, and every FMU steps. The FMUs run the package's own step(), so
u agrees with the host's to the last bit in double.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import casadi as ca
import numpy as np

from synth import families
from synth.analysis.bounds import guaranteed_bounds
from synth.atomic import check_out_folder, probe, staged_write
from synth.compose import require
from synth.emit.fmu.build import build_fmu, require_toolchain
from synth.emit.fmu.model import check_fmi
from synth.emit.package import render
from synth.errors import SpecError
from synth.fmu.result import TOLERANCE, FmuAgreement, FmuTestResult, format_fmu_test
from synth.fmu.slave import Slave, load_slave
from synth.law.backstepping import derive, reference_function
from synth.mcap_log import signal, write_mcap
from synth.safe_read import read_json
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.closed_loop import build_closed_loop
from synth.simulate.options import check_horizon, check_mcap, check_sample_period, check_sampling, sample_count
from synth.simulate.sampled import THIN_ABOVE, integrate_sampled, plant_step_function
from synth.simulate.signals import trajectory_signals
from synth.spec.model import Design, as_design, load_spec
from synth.status import OK
from synth.watchdog import run_folder

MARKER = "summary.json"


def _is_own(folder: Path) -> bool:
    """Only what fmu-test wrote: its summary.json, the FMUs that summary names and its case's MCAP."""
    entries = list(Path(folder).iterdir())
    if not entries:
        return True
    try:
        summary = read_json(Path(folder) / MARKER, max_bytes=1 << 20, max_depth=8)
    except (OSError, ValueError):
        return False
    if not (isinstance(summary, dict) and summary.get("command") == "fmu-test"
            and isinstance(summary.get("fmus"), list)):
        return False
    own = {MARKER} | {f for f in summary["fmus"] if isinstance(f, str) and f.endswith(".fmu") and "/" not in f}
    if isinstance(summary.get("case"), str) and "/" not in summary["case"]:
        own.add(f"{summary['case']}.mcap")
    return all(e.is_file() and not e.is_symlink() and e.name in own for e in entries)


def _check(sample_period: float, horizon: float, fmi: int, out: Path) -> int:
    check_fmi(fmi)
    check_sample_period(sample_period)
    check_horizon(horizon, "--horizon")
    check_sampling(sample_period, horizon)
    K = sample_count(sample_period, horizon)
    if K < 1:
        raise SpecError(f"the horizon {horizon:g} s is shorter than one sample of {sample_period:g} s",
                        field="--horizon")
    if K > THIN_ABOVE:
        raise SpecError(f"{K} samples exceed fmu-test's cap of {THIN_ABOVE} (it compares every sample with the "
                        f"host's); use a horizon of at most {THIN_ABOVE * sample_period:.3g} s", field="--horizon")
    probe(out)
    check_out_folder(out, MARKER, _is_own, "synth fmu-test")
    return K


def _plant(cl, Ts: float):
    """The host's plant step over one sample (synth.simulate.sampled.plant_step_function)."""
    G, reps, xi = plant_step_function(cl, Ts)

    def F(x: np.ndarray, t: float, u: np.ndarray) -> np.ndarray:
        z = np.concatenate([x, [t], u])
        for _ in range(reps):
            z = np.asarray(G(z)).ravel()
        return z[:len(xi)]
    return F, xi


def _start(cl, i: int, has_chi: bool) -> dict[str, float]:
    """The parameters of agent i's FMU for the case: its controller state at t = 0."""
    L, x0 = cl.layout, cl.x0
    p = {f"yhat{k + 1}_start": float(v) for k, v in enumerate(x0[L.yhat(i)])}
    p |= {f"theta_hat{k + 1}_start": float(v) for k, v in enumerate(x0[L.theta_hat(i)])}
    if has_chi:
        p["chi_start"] = float(x0[L.chi(i)])
    p |= {f"w{k + 1}_start": float(v) for k, v in enumerate(x0[L.w(i)])}
    return p


# long: the master loop, sample by sample: inputs, u, the plants, doStep, the record.
def _co_simulate(slaves: list[Slave], design: Design, law, cl, K: int, Ts: float) -> dict:
    """Run the loop; the record of u, status and the controller states per agent, and x."""
    L = cl.layout
    n, N = law.n, L.N
    F, xi = _plant(cl, Ts)
    ref = None
    if design.leader_input:
        ts = ca.SX.sym("t")
        ref = ca.Function("synth_plant_reference", [ts], [reference_function(design)(ts)])
    x = cl.x0[xi].astype(float)
    us, sts, xs = np.zeros((K, N)), np.zeros((K, N), dtype=int), []
    qs: list[list[list[float]]] = [[] for _ in range(N)]
    done = 0
    for k in range(K):
        t = k * Ts
        yh = [s.get([f"yhat{j + 1}" for j in range(n)]) for s in slaves]
        y0 = np.asarray(ref(t)).ravel() if ref is not None else None
        for i, (s, a) in enumerate(zip(slaves, law.agents)):
            values = {f"x{j + 1}": float(v) for j, v in enumerate(x[i * n:(i + 1) * n])}
            for nb in a.neighbors:
                values |= {f"{design.agents[nb].name}_yhat{j + 1}": yh[nb][j] for j in range(n)}
            if a.y0_input and y0 is not None:
                values |= {f"y0_{m}": float(y0[m]) for m in range(n + 1)}
            s.set(values)
        u = np.array([s.get(["u"])[0] for s in slaves])
        st = [s.status() for s in slaves]
        us[k], sts[k] = u, st
        if any(v != OK for v in st):
            break
        x = F(x, t, u)
        for i, s in enumerate(slaves):
            s.do_step(t, Ts)
            qs[i].append(s.get(s.state_names))
        xs.append(x.copy())
        done = k + 1
    return {"u": us[:max(done, 1)], "status": sts, "q": [np.array(q) for q in qs], "x": np.array(xs), "done": done}


def _host(design: Design, law, cl, K: int, Ts: float):
    """The host's sampled run of the case through the package's C (the compiled loop), and its u."""
    be = CBackend(law)
    grid = np.linspace(0.0, K * Ts, K + 1)
    names = tuple(a.name for a in design.agents)
    run = integrate_sampled(design, law, cl, be, names, K * Ts, Ts, grid)
    sig = trajectory_signals(design, law, cl, guaranteed_bounds(design), run.t, run.y, be)
    return run, np.asarray(sig["u"], dtype=float)


def _agreement(design: Design, cl, rec: dict, run, u_host: np.ndarray, has_chi: bool) -> tuple[FmuAgreement, ...]:
    L = cl.layout
    out = []
    for i, a in enumerate(design.agents):
        m = min(rec["done"], len(run.t) - 1)
        du = np.abs(rec["u"][:m, i] - u_host[:m, i])
        q_host = np.concatenate([run.y[1:m + 1, L.yhat(i)], run.y[1:m + 1, L.theta_hat(i)]]
                                + ([run.y[1:m + 1, L.chi(i)][:, None]] if has_chi else [])
                                + [run.y[1:m + 1, L.w(i)]], axis=1)
        dq = np.abs(rec["q"][i][:m] - q_host) if m else np.zeros(0)
        dx = np.abs(rec["x"][:m, L.n * i:L.n * (i + 1)] - run.y[1:m + 1, L.x(i)]) if m else np.zeros(0)
        bad = np.flatnonzero(rec["status"][:, i] != OK)
        out.append(FmuAgreement(name=a.name, samples=m, max_du=float(du.max()) if m else math.inf,
                                max_dstate=float(dq.max()) if dq.size else 0.0,
                                max_dx=float(dx.max()) if dx.size else 0.0,
                                first_fault=(int(bad[0]), int(rec["status"][bad[0], i])) if bad.size else None))
    return tuple(out)


# long: the command in order: check, derive, build the FMUs, co-simulate, the host's run, compare, write.
def fmu_test(plant: str | Path | Design, case: str, sample_period: float, horizon: float, *, out: str | Path,
             order: int | None = None, fmi: int = 3, mcap: bool = False) -> FmuTestResult:
    """Run the closed loop with every agent as its FMU (FMI ``fmi``) under fmpy and compare it
    with the host's sampled run; writes ``out``/summary.json and the FMUs.

    Parameters
    ----------
    plant : str, Path or Design
        The spec (with a ``simulation:`` section).
    case : str
        The simulation case.
    sample_period : float
        Ts, every agent's period and the FMUs' fixed step.
    horizon : float
        Simulated seconds; the run takes floor(horizon / Ts) samples.
    out : str or Path
        The folder for summary.json and the FMUs (written atomically).
    order : int, optional
        The system order, when the spec leaves it open.
    fmi : {3, 2}
        The FMI version of the FMUs.
    mcap : bool
        Also write the FMUs' record (u and status at t_k, the controller states and the plants'
        x from t_{k+1}) as ``<case>.mcap`` into ``out`` (:mod:`synth.mcap_log`).

    Returns
    -------
    FmuTestResult
        Per agent the largest |u_FMU - u_host| and the states' differences.
    """
    out = Path(out)
    K = _check(sample_period, horizon, fmi, out)
    if mcap:
        check_mcap(out)
    design = as_design(load_spec(plant) if isinstance(plant, (str, Path)) else plant, order)
    require("fmu-test", design, sample_period=float(sample_period), mcap=mcap)     # what composes (synth.compose)
    require("fmu", design)
    require_toolchain()
    law = derive(design)
    cl = build_closed_loop(law, case)
    package = render(law, "double", fmu={"fmi": fmi, "sample_period": float(sample_period)})
    has_chi = families.of(design.law, design.law_saturation).has_chi
    # The FMUs and fmpy's unpacked copies in a run folder: removed at the end, by its watchdog after a SIGKILL.
    with run_folder("synth-fmu-test-") as (tmp, _dog):
        blobs = {f.name: build_fmu(f) for f in package.fmus}
        for name, data in blobs.items():
            (tmp / name).write_bytes(data)
        wall = time.perf_counter()
        slaves = [load_slave(tmp / f.name, tmp / f.model_identifier, fmi) for f in package.fmus]
        try:
            for i, s in enumerate(slaves):
                s.initialize(_start(cl, i, has_chi))
            rec = _co_simulate(slaves, design, law, cl, K, float(sample_period))
        finally:
            for s in slaves:
                s.close()
        wall_fmu = time.perf_counter() - wall
    wall = time.perf_counter()
    run, u_host = _host(design, law, cl, K, float(sample_period))
    result = FmuTestResult(design=design.name, case=case, fmi=fmi, sample_period=float(sample_period),
                           horizon=float(horizon), samples=K, agents=_agreement(design, cl, rec, run, u_host, has_chi),
                           host_failure=run.failure.message if run.failure is not None else None,
                           wall_fmu=wall_fmu, wall_host=time.perf_counter() - wall, fmus=tuple(sorted(blobs)))
    with staged_write(out, _is_own, lambda: check_out_folder(out, MARKER, _is_own, "synth fmu-test"),
                      "wrote {target}, but files that synth did not write appeared in the previous folder while "
                      "it ran; they are kept in {kept}") as folder:
        (folder / MARKER).write_text(json.dumps(result.to_json(), indent=2) + "\n", encoding="utf-8")
        for name, data in blobs.items():
            (folder / name).write_bytes(data)
        if mcap:
            write_mcap(folder / f"{case}.mcap", _signals(design, cl, rec, slaves, float(sample_period)),
                       metadata={"command": "fmu-test", "design": design.name, "case": case,
                                 "sample_period": repr(float(sample_period)), "fmi": str(fmi)})
    return result


def _signals(design: Design, cl, rec: dict, slaves: list[Slave], Ts: float) -> list:
    """The FMU run's record as MCAP signals: u and status as the FMUs gave them at t_k = k Ts, the
    controller state after each step and the plants' x from t_{k+1}, after their start at 0."""
    L = cl.layout
    k = np.arange(len(rec["u"]))
    m = rec["done"]
    out = []
    for i, (a, s) in enumerate(zip(design.agents, slaves)):
        out.append(signal(f"/{a.name}/u", "u", k * Ts, rec["u"][:, i]))
        out.append(signal(f"/{a.name}/status", "status", k * Ts, rec["status"][:len(k), i].astype(np.int64)))
        tq = Ts * np.arange(m + 1)
        x = np.vstack([cl.x0[L.x(i)][None, :].astype(float)] + ([rec["x"][:m, L.n * i:L.n * (i + 1)]] if m else []))
        out.append(signal(f"/{a.name}/x", "x", tq, x))
        q0 = np.array([_start(cl, i, "chi" in s.state_names).get(f"{nm}_start", math.nan) for nm in s.state_names])
        q = np.vstack([q0[None, :]] + ([rec["q"][i][:m]] if m else []))
        out.append(signal(f"/{a.name}/state", "state", tq, q, fields=list(s.state_names)))
    return out


__all__ = ["TOLERANCE", "FmuTestResult", "fmu_test", "format_fmu_test"]
