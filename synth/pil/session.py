"""The ``synth pil`` stage function: build, boot, co-simulate, compare, count, write.

The PIL run and the host run are both :func:`synth.simulate.run.simulate` with the sampled
loop: the first with :class:`synth.pil.run.PilBackend` (every selected agent's ``step()`` on
the emulated Cortex-M4), the second with the host build of the same precision. Both log
every sample, and the logs are compared sample by sample. With an event trigger alone
(synth.pil.trigger) the target decides and holds the values sent, and the host's reference is
its networked run, packets per edge too.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synth.errors import SpecError
from synth.law.backstepping import DerivedLaw
from synth.nodes.deploy_trigger import edge_values, triggered_network
from synth.pil.build import ARM_CC, QEMU, build_image, require_tool
from synth.pil.run import INSTRUCTIONS_PER_TICK, HostBackend, PilBackend, PilTarget
from synth.pil.scratch import build_folder
from synth.pil.trigger import edge_packets, host_reference, untriggered
from synth.simulate import run as _run
from synth.simulate.adapters.c_runtime import CBackend
from synth.simulate.options import SimulationOptions, check_mcap
from synth.simulate.records import SimulationResult
from synth.simulate.results import kept_cases, run_identity, write_results
from synth.spec.checks import choose_agent
from synth.spec.model import Design

PRECISIONS = ("float", "double")
TARGET = "qemu-system-arm -M mps2-an386 (Cortex-M4F), -icount shift=0"


@dataclass(frozen=True)
class PilOptions:
    """The options of ``synth pil``, checked when made.

    Attributes
    ----------
    sample_period : float
        The controllers' sample period Ts.
    case : str
        A case of the spec's ``simulation.cases``, or ``"all"``.
    precision : {"float", "double"}
        The generated package's real type (the Cortex-M4's FPU is single precision).
    agents : str
        ``"all"`` or a comma-separated list of the agents that run on the target, by name or
        1-based number.
    horizon : float, optional
        Overrides the spec's ``simulation.horizon``.
    out : Path, optional
        Where to write the results.
    quiet : bool
        No progress bar.
    timeout : float
        Seconds the target may take to answer one sample.
    fault_at, hang_at : int, optional
        Test hooks: the harness faults, or hangs, at that sample.
    mcap : bool
        Also write each case's record of the PIL run as ``<case>.mcap`` into ``out``.
    """
    sample_period: float
    case: str = "all"
    precision: str = "float"
    agents: str = "all"
    horizon: float | None = None
    out: Path | None = None
    quiet: bool = True
    timeout: float = 10.0
    fault_at: int | None = None
    hang_at: int | None = None
    mcap: bool = False

    def __post_init__(self) -> None:
        if self.precision not in PRECISIONS:
            raise SpecError(f"unknown precision {self.precision!r}; use float or double", field="--precision")
        if not (isinstance(self.timeout, (int, float)) and self.timeout > 0):
            raise SpecError(f"the timeout must be positive, not {self.timeout!r}", field="timeout")
        self.sim_options(None)                      # every simulate check, before any build
        if self.mcap:
            check_mcap(self.out)

    def sim_options(self, backend, out: Path | None = None, network=None) -> SimulationOptions:
        """The :class:`SimulationOptions` of one of the two runs (``network``: one that replaces
        the spec's, the synchronous one when the target holds an event trigger's values)."""
        return SimulationOptions(case=self.case, out=out, quiet=self.quiet, backend=backend or "c",
                                 sample_period=self.sample_period, horizon=self.horizon,
                                 figures=out is not None, network=network)

    def agent_mask(self, design: Design) -> np.ndarray:
        """Which agents run on the target."""
        names = [a.name for a in design.agents]
        if self.agents == "all":
            return np.ones(len(names), dtype=bool)
        chosen = [s.strip() for s in self.agents.split(",") if s.strip()]
        if not chosen:
            raise SpecError(f"no agent given; use all or a comma-separated list of names ({', '.join(names[:8])}) "
                            f"or numbers 1..{len(names)}", path=design.source, field="--agents")
        picked = {choose_agent(names, c, "--agents", design.source) - 1 for c in chosen}
        return np.array([i in picked for i in range(len(names))])


@dataclass(frozen=True)
class PilResult:
    """What ``synth pil`` measured: the PIL run, the host run and the ``pil`` summary block."""
    pil: SimulationResult
    host: SimulationResult
    block: dict


def _max_diff(a: np.ndarray, b: np.ndarray) -> dict:
    """Largest |a - b|, and that relative to the reference's peak |b| (0/0 counts as 0)."""
    if a.size == 0:
        return {"abs": 0.0, "rel": 0.0}
    d = float(np.max(np.abs(a - b)))
    peak = float(np.max(np.abs(b)))
    return {"abs": d, "rel": d / peak if peak > 0 else (0.0 if d == 0 else float("inf"))}


def _agreement(names, mask, law: DerivedLaw, p: dict, h: dict) -> dict:
    K = min(len(p["t"]), len(h["t"]))
    per: dict[str, dict] = {}
    for i, nm in enumerate(names):
        d = law.agents[i].d
        sig = {"u": (p["u"][:K, i], h["u"][:K, i])}
        for k in range(law.n):
            sig[f"x{k + 1}"] = (p["x"][:K, i, k], h["x"][:K, i, k])
            sig[f"yhat{k}"] = (p["yhat"][:K, i, k], h["yhat"][:K, i, k])
        for k in range(d):
            sig[f"theta_hat{k + 1}"] = (p["theta_hat"][:K, i, k], h["theta_hat"][:K, i, k])
        sig["chi"] = (p["chi"][:K, i], h["chi"][:K, i])
        row: dict = {s: _max_diff(a, b) for s, (a, b) in sig.items()}
        row["on_target"] = bool(mask[i])
        row["bit_identical"] = all(np.array_equal(a, b) for a, b in sig.values())
        per[nm] = row
    return {"samples_compared": K, "agents": per,
            "bit_identical": all(v["bit_identical"] for v in per.values()),
            "max_abs_u": max(v["u"]["abs"] for v in per.values()),
            "max_rel_u": max(v["u"]["rel"] for v in per.values())}


def _cost(names, mask, p: dict) -> dict:
    out = {}
    ticks = p["ticks"]
    for i, nm in enumerate(names):
        if not mask[i] or ticks.size == 0:
            continue
        ins = ticks[:, i].astype(float) * INSTRUCTIONS_PER_TICK
        out[nm] = {"min": float(ins.min()), "median": float(np.median(ins)), "max": float(ins.max())}
    return out


def _u_figure(names, p: dict, h: dict, path: Path, marks=None) -> None:
    """u on the target over the host build, and their difference; +-u_max of ``marks``."""
    import matplotlib
    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    from synth.simulate.figure_marks import draw_u_max
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    draw_u_max(axes[0], marks, [f"C{i}" for i in range(10)])
    K = min(len(p["t"]), len(h["t"]))
    # u is held over each sample (zero-order hold): drawn as steps, each value from its sample on.
    for i, nm in enumerate(names):
        line, = axes[0].step(h["t"][:K], h["u"][:K, i], where="post", lw=2.5, alpha=0.4, label=f"{nm}, host build")
        axes[0].step(p["t"][:K], p["u"][:K, i], where="post", lw=1.0, ls="--", color=line.get_color(),
                     label=f"{nm}, PIL")
        axes[1].step(p["t"][:K], p["u"][:K, i] - h["u"][:K, i], where="post", lw=1.0, color=line.get_color(),
                     label=nm)
    axes[0].set_ylabel("$u_i$ (held; the plant's input units)")
    axes[0].legend(fontsize=7, ncol=2)
    axes[0].set_title("$u_i$: PIL (Cortex-M4, QEMU) over the host build")
    axes[1].set_ylabel("$u_i^{PIL} - u_i^{host}$")
    axes[1].legend(fontsize=7, ncol=4)
    axes[1].grid(True, alpha=0.3)
    axes[0].grid(True, alpha=0.3)
    axes[1].set_xlabel("t [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# long: one lock-step session from build to report, so that every exit path reaps QEMU in its finally.
def run_pil(design: Design, law: DerivedLaw, options: PilOptions) -> PilResult:
    """Run the closed loop with the agents' ``step()`` on the emulated Cortex-M4, and the
    same loop on the host build of the same precision; compare, count, write.

    Parameters
    ----------
    design : Design
        The spec at its order, with a ``simulation:`` section.
    law : DerivedLaw
        The law derived from ``design``.
    options : PilOptions
        Sample period, case, precision, agents, horizon, output folder.

    Returns
    -------
    PilResult
        Both runs and the ``pil`` block of summary.json.
    """
    if law.design is not design:
        raise ValueError("run_pil(): the law was derived from another design")
    o = options
    for tool in (ARM_CC, QEMU):                     # before anything is built or run
        require_tool(tool)
    o.sim_options(None).check_design(design, command="pil", precision=o.precision, mcap=o.mcap)
    mask = o.agent_mask(design)
    net = triggered_network(design)     # a trigger alone (synth.compose): the target decides and holds
    if net is not None and not mask.all():
        raise SpecError("synth pil --agents does not combine with simulation.network.trigger: the target holds "
                        "every edge's values last sent, so every agent runs there; use --agents all",
                        path=design.source, field="--agents")
    names = [a.name for a in design.agents]
    on_target = [nm for nm, m in zip(names, mask) if m]
    if o.out is not None:             # before the build: the other cases in out must be of this set-up
        kept_cases(o.out, run_identity(design.name, design.digest, design.n, o.sample_period,
                                       {"target": TARGET, "precision": o.precision,
                                        "sample_period": o.sample_period, "agents_on_target": on_target}),
                   o.sim_options(None).cases_of(design))
    host_c = CBackend(law, precision=o.precision)
    with build_folder() as (tmp, dog):            # removes what killed runs left, too
        image = build_image(law, o.precision, tmp, fault_at=o.fault_at, hang_at=o.hang_at,
                            trigger=edge_values(net, law) if net is not None else None, on_target=list(mask))
        wall = time.perf_counter()
        with PilTarget(image, timeout=o.timeout, started=dog.started) as target:
            pil_be = PilBackend(host_c, target, mask)
            pil_res = _run.simulate(design, law, o.sim_options(pil_be, network=untriggered(net) if net else None))
        pil_wall = time.perf_counter() - wall
    wall = time.perf_counter()
    p_cases = pil_be.log.cases()
    if net is None:
        host_be = HostBackend(host_c)
        host_res = _run.simulate(design, law, o.sim_options(host_be))
        h_cases, host_walls, host_edges = host_be.log.cases(), [hc.stats.wall_time for hc in host_res.cases], None
    else:       # the host's networked run (what synth simulate gives), and the reference deploy-test compares with
        host_res = _run.simulate(design, law, o.sim_options(host_c))
        refs = [host_reference(design, law, host_c, c.case, o.sample_period, o.sim_options(None).horizon_of(design),
                               net) for c in pil_res.cases]
        h_cases, host_edges, host_walls = [r[0] for r in refs], [r[1] for r in refs], [r[2] for r in refs]
    host_wall = time.perf_counter() - wall
    cases: dict[str, dict] = {}
    for k, (c, hw, p, h) in enumerate(zip(pil_res.cases, host_walls, p_cases, h_cases)):
        simulated = float(p["t"][-1] + o.sample_period) if len(p["t"]) else 0.0
        cases[c.case] = {
            "agreement": _agreement(names, mask, law, p, h),
            "worst_funnel_ratio": {nm: {"zeta_filter": float(np.max(np.abs(p["zeta_filter"][:, i]))),
                                        "zeta_track": float(np.max(np.abs(p["zeta_track"][:, i])))}
                                   for i, nm in enumerate(names)} if len(p["t"]) else {},
            "instructions_per_step": _cost(names, mask, p),
            "failure": c.failure.message if c.failure is not None else None,
            "simulated_s": simulated,
            # This case's own sample loop (the block's wall_s adds the build, the boot and the figures).
            "wall_s": {"pil": c.stats.wall_time, "host": hw},
        }
        if host_edges is not None:      # per edge: the target's packets against the host's networked run's
            cases[c.case]["packets"] = edge_packets(law, pil_be.packets[k] if k < len(pil_be.packets) else None,
                                                    host_edges[k])
    block = {"pil": {
        "target": TARGET, "precision": o.precision, "sample_period": o.sample_period,
        "agents_on_target": on_target,
        "cost_unit": (f"instructions (QEMU counts one per virtual ns; SysTick at {25} MHz resolves "
                      f"{INSTRUCTIONS_PER_TICK} instructions), not cycles"),
        "wall_s": {"pil": pil_wall, "host": host_wall},
        "cases": cases}}
    if o.out is not None:
        from synth.simulate.figure_marks import marks_of

        def extra(folder: Path) -> None:
            for c, p, h in zip(pil_res.cases, p_cases, h_cases):
                _u_figure(names, p, h, folder / f"{c.case}_pil_u.png", marks_of(design))
        write_results(pil_res, o.out, extra=block, extra_files=extra, design=design, mcap=o.mcap,
                      command="pil")
    return PilResult(pil=pil_res, host=host_res, block=block)
