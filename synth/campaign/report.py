"""summary.json and the figures of a campaign, from its store alone (``synth campaign report DIR``)."""

from __future__ import annotations

import copy
import json
import math
import shlex
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from synth.campaign.design_figures import (  # noqa: E402
    design_label,
    law_sweep,
    per_design_figure,
    wanted,
    worst_of_each,
    worst_per_design_figure,
)
from synth.campaign.draws import plain, replay_network  # noqa: E402
from synth.campaign.files import check_folder, subfolder, write_file, write_text  # noqa: E402
from synth.campaign.packet_report import MARKDOWN, packets_figure, packets_markdown, triggered  # noqa: E402
from synth.campaign.packet_report import per_point as packets_of  # noqa: E402
from synth.campaign.store import RATIOS, SampleRow, Store  # noqa: E402
from synth.campaign.stored import MAX_BLOB, trajectory  # noqa: E402
from synth.errors import SpecError  # noqa: E402
from synth.simulate.figure_marks import FAIL_COLOR, u_limits_of_data  # noqa: E402
from synth.spec.parse import loads_spec  # noqa: E402
from synth.spec.yamlio import loads_yaml  # noqa: E402

# The failure kind of a sample that could not run (synth.campaign.task.run_sample), and how many
# of their distinct messages summary.json keeps.
ERROR = "error"
ERROR_MESSAGES = 5

LABELS = {"zbar_over_rho": "|zbar|/rho", "delta_over_beta1": "|delta|/beta_1",
          "eps_over_beta2": "|eps|/beta_2", "e_over_beta": "|e|/beta"}


def wilson(held: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The 95% Wilson score interval of a proportion ``held / n``."""
    if n == 0:
        return (0.0, 1.0)
    p = held / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def _finite(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None


@dataclass(frozen=True)
class Stored:
    """A campaign store read back and checked: its meta, designs (with each spec's data) and rows."""
    meta: dict[str, str]
    designs: dict[int, tuple[dict[str, Any], str, str | None]]
    specs: dict[int, dict[str, Any]]        # point -> the design's spec, as plain YAML data
    rows: list[SampleRow]


def _read(store: Store) -> Stored:
    """Everything the report uses, checked against itself (a store may come from anyone)."""
    meta = store.meta()
    designs = store.designs()
    points = json.loads(meta["points"])
    rows = list(store.rows(limit=int(meta["samples"])))
    specs: dict[int, dict[str, Any]] = {}
    parsed: dict[str, tuple[dict[str, Any], tuple[str, ...]]] = {}
    drawn = {r.point for r in rows}
    for p, (params, text, _err) in designs.items():
        fld = f"designs (point {p})"
        if p >= len(points) or params != points[p]:
            raise store._bad(f"{fld} is not the study's design point {p}", fld)
        if text not in parsed:
            try:
                names = tuple(a.name for a in loads_spec(text, meta["spec"]).agents)
            except SpecError as exc:
                raise store._bad(f"{fld}.spec is not a valid spec ({exc.reason})", f"{fld}.spec") from None
            parsed[text] = (plain(loads_yaml(text.encode("utf-8"), meta["spec"])), names)
        specs[p] = parsed[text][0]
    lost = sorted(drawn - set(designs))
    if lost:
        raise store._bad(f"samples of design point {lost[0]}, which the store does not hold", "samples.point")
    agents = {p: parsed[designs[p][1]][1] for p in designs}
    for r in rows:
        if len(r.params["theta"]) != len(agents[r.point]):
            raise store._bad(f"sample {r.j} of point {r.point} draws for {len(r.params['theta'])} agents, "
                             f"its spec has {len(agents[r.point])}", "samples.params")
        # summary.json names these agents as the ones that failed or came closest to a funnel
        named = {"failure_agent": r.failure_agent, "worst_agent": r.worst_agent,
                 **{f"{k}_agent": v for k, v in (r.agents or {}).items()}}
        for col, name in named.items():
            if name is not None and name not in agents[r.point]:
                raise store._bad(f"sample {r.j} of point {r.point} names the agent {name[:40]!r} in {col}, "
                                 "which its spec does not have", f"samples.{col}")
    return Stored(meta=meta, designs=designs, specs=specs, rows=rows)


def _replay(out: Path, row: SampleRow, spec: dict[str, Any], horizon: float, spec_name: str) -> str:
    """Write a spec whose simulation is this sample; return the command that replays it."""
    data = copy.deepcopy(spec)
    p = row.params
    names = [a["name"] for a in data["agents"]]
    old = (data.get("simulation") or {}).get("agents", {})
    agents = {}
    for i, nm in enumerate(names):
        a = {"theta": p["theta"][i], "x0": p["x0"][i], "yhat0": p["yhat0"][i]}
        for k in ("theta_hat0", "chi0"):
            if k in old.get(nm, {}):
                a[k] = old[nm][k]
        agents[nm] = a
    data["simulation"] = {"horizon": horizon, "agents": agents, "cases": {p["case"]: dict(zip(names, p["g"]))},
                          **replay_network((data.get("simulation") or {}).get("network"), p.get("network"))}
    folder = subfolder(out, "replay")
    # The name is made of the two checked integers of the sample id, never of stored text.
    stem = f"point{int(row.point)}_sample{int(row.j)}"
    path = write_text(folder, f"{stem}.yaml", f"# sample {row.j} of design point {row.point} of a campaign on "
                      f"{spec_name}\n" + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=1000))
    cmd = ["synth", "simulate", "--plant", str(path), "--case", p["case"], "--out", str(folder / stem)]
    if p.get("sample_period") is not None:
        cmd += ["--sample-period", repr(p["sample_period"])]
    line = shlex.join(cmd)
    if p.get("noise_sigma"):
        line += "  # without the measurement noise"
    return line


def _open(out: Path) -> Store:
    check_folder(out, create=False)
    return Store(out)


def summarize(out: Path) -> dict[str, Any]:
    """summary.json's content, from the store in ``out`` (it also writes the replay specs).

    Parameters
    ----------
    out : Path
        A campaign folder.

    Returns
    -------
    dict
        ``samples``, ``held``, ``hold_rate``, ``wilson95``, ``per_design`` and ``worst``.
    """
    out = Path(out)
    store = _open(out)
    try:
        data = _read(store)
    finally:
        store.close()
    return _summary(out, data)


def _worst_rows(rows: list[SampleRow]) -> dict[str, SampleRow]:
    """Each signal's worst sample (a NaN ratio, an "error" sample's, is no candidate)."""
    worst = {}
    for k in RATIOS:
        cand = [r for r in rows if not math.isnan(r.ratios[k])]
        if cand:
            worst[k] = max(cand, key=lambda r: r.ratios[k])
    return worst


def _summary(out: Path, data: Stored) -> dict[str, Any]:
    meta, designs, rows = data.meta, data.designs, data.rows
    horizon = float(meta["horizon"])
    n = len(rows)
    held = sum(r.held for r in rows)
    # A sample that could not run (an error: its set-up was refused) is no outcome of the law;
    # the hold rate is over the samples that ran, and the errors are counted apart.
    errors = [r for r in rows if r.failure_kind == ERROR]
    ran = n - len(errors)
    lo, hi = wilson(held, ran)
    per = []
    packets = triggered(rows)       # the packet entries only for a triggered study (others as before)
    for p, (params, _spec, _err) in designs.items():
        rs = [r for r in rows if r.point == p]
        h = sum(r.held for r in rs)
        e = sum(r.failure_kind == ERROR for r in rs)
        wl, wh = wilson(h, len(rs) - e)
        per.append({"point": p, "parameters": params, "samples": len(rs), "held": h, "failed": len(rs) - e - h,
                    "errors": e, "hold_rate": h / (len(rs) - e) if len(rs) > e else None, "wilson95": [wl, wh],
                    **(packets_of(rows, p) if packets else {})})
    worst = {}
    for k, r in _worst_rows(rows).items():
        # The agent of this signal's worst ratio, not of the sample's worst signal.
        worst[k] = {"ratio": _finite(r.ratios[k]), "point": r.point, "sample": r.j, "agent": r.agent_of(k),
                    "held": r.held, "replay": _replay(out, r, data.specs[r.point], horizon, meta["spec"])}
    failures: dict[str, int] = {}
    for r in rows:
        if not r.held and r.failure_kind != ERROR:
            failures[r.failure_kind or "?"] = failures.get(r.failure_kind or "?", 0) + 1
    messages = list(dict.fromkeys(r.message or "?" for r in errors))[:ERROR_MESSAGES]
    return {"samples": n, "expected": int(meta["samples"]), "held": held, "failed": ran - held,
            "errors": len(errors), "error_messages": messages,
            "hold_rate": held / ran if ran else None, "wilson95": [lo, hi], "failures": failures,
            "peak_u": _finite(max((r.peak_u for r in rows if not math.isnan(r.peak_u)), default=math.nan)),
            "peak_u_command": _finite(max((r.peak_u_command for r in rows if not math.isnan(r.peak_u_command)),
                                          default=math.nan)),
            "u_saturated_fraction": _finite(max((r.u_saturated_fraction for r in rows
                                                 if not math.isnan(r.u_saturated_fraction)), default=math.nan)),
            "peak_chi": _finite(max((r.peak_chi for r in rows if not math.isnan(r.peak_chi)), default=math.nan)),
            "wall_time_per_sample": sum(r.wall_time for r in rows) / n if n else None,
            "per_design": per, "worst": worst}


def _save(fig, out: Path, name: str) -> None:
    try:
        write_file(out, name, lambda fh: fig.savefig(fh, format="png", dpi=110, metadata={"Software": None}))
    finally:
        plt.close(fig)


def write_report(out: str | Path) -> dict[str, Any]:
    """Write summary.json and the figures of the campaign in ``out`` from its store.

    Parameters
    ----------
    out : str or Path
        A campaign folder.

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    out = Path(out)
    store = _open(out)
    try:
        data = _read(store)
        worst = _worst_rows(data.rows)
        pick = worst.get("eps_over_beta2") or next(iter(worst.values()), None)
        blob = store.trajectory(pick.point, pick.j, MAX_BLOB) if pick is not None else None
        tr = trajectory(blob, store._bad) if blob else None      # checked before anything is written
        each = {}
        if law_sweep(data.designs):
            for p, r in worst_of_each(data.rows).items():
                b = store.trajectory(p, r.j, MAX_BLOB)
                if b:
                    each[p] = (r, trajectory(b, store._bad))
    finally:
        store.close()
    summary = _summary(out, data)
    w = summary["worst"].get("eps_over_beta2") or next(iter(summary["worst"].values()), None)
    write_text(out, "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
    rows = data.rows
    fig, axes = plt.subplots(1, len(RATIOS), figsize=(4 * len(RATIOS), 3.2))
    for ax, k in zip(axes, RATIOS):
        v = np.array([r.ratios[k] for r in rows], dtype=float)
        v = v[np.isfinite(v)]
        ax.hist(np.minimum(v, 1.5), bins=30, color="tab:blue")
        ax.axvline(1.0, color="tab:red", lw=1, label="bound (ratio 1)")
        ax.set_xlabel(f"worst {LABELS[k]} over the horizon")
    axes[0].set_ylabel("samples")
    axes[-1].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Worst funnel ratio per sample ({len(rows)} samples; right of the red line: bound broken, "
                 "values above 1.5 drawn at 1.5)", fontsize=10)
    fig.tight_layout()
    _save(fig, out, "worst_ratios.png")
    _hold_map(out, data.designs, rows)
    if triggered(rows):
        _packets(out, summary, data)
    if wanted(data.designs):
        per_design_figure(summary["per_design"], rows, lambda fig, name: _save(fig, out, name), plt)
    if each:
        worst_per_design_figure(each, {p: design_label(data.designs[p][0]) for p in each},
                                {p: u_limits_of_data(data.specs[p]) for p in each},
                                lambda fig, name: _save(fig, out, name), plt,
                                tuple(str(a.get("name")) for a in data.specs[min(each)].get("agents") or ()))
    if tr is not None and w is not None:
        _worst_figure(out, tr, w, pick, u_limits_of_data(data.specs[pick.point]) if pick is not None else (),
                      design_label(data.designs[pick.point][0]) if pick is not None else "")
    return summary


def _packets(out: Path, summary: dict[str, Any], data: Stored) -> None:
    """A triggered study's packets_map.png and packets.md (synth.campaign.packet_report)."""
    packets_figure(summary["per_design"], lambda fig, name: _save(fig, out, name), plt)
    write_text(out, MARKDOWN, packets_markdown(summary["per_design"], float(data.meta["horizon"]), data.meta["spec"]))


# The swept parameters as the axes of the hold-rate map call them (units where they have one).
_AXIS_LABELS = {"sample_period": "sample period Ts [s]", "rho.pinf": "rho.pinf (steady width of rho)",
                "beta2.pinf": "beta2.pinf (steady width of beta_2)", "lambda": "lambda [1/s]",
                "network.delay": "network delay [s]", "network.loss": "network loss probability",
                "network.period": "network send period [s]", "network.trigger.sigma": "trigger sigma",
                "network.trigger.dwell": "trigger dwell [s]", "network.trigger.floor": "trigger floor",
                "network.trigger.threshold": "trigger threshold", "u_max": "u_max (actuator limit)",
                "c": "c (backstepping gains)", "gamma": "gamma (adaptation gain)", "filter_c": "filter_c (filter gain)"}


def _axis_label(name: str) -> str:
    return _AXIS_LABELS.get(name, name)


def _hold_map(out: Path, designs: dict, rows: list[SampleRow]) -> None:
    """For a sweep of two parameters: the hold rate over the grid (the feasible region)."""
    if not designs:
        return
    names = list(next(iter(designs.values()))[0])
    if len(names) != 2 or any(isinstance(designs[p][0][nm], str) for p in designs for nm in names):
        return
    xs = sorted({designs[p][0][names[0]] for p in designs})
    ys = sorted({designs[p][0][names[1]] for p in designs})
    rate = np.full((len(ys), len(xs)), np.nan)
    count = np.zeros((len(ys), len(xs)), dtype=int)
    for p, (params, _s, _e) in designs.items():
        rs = [r for r in rows if r.point == p]
        if rs:
            rate[ys.index(params[names[1]]), xs.index(params[names[0]])] = sum(r.held for r in rs) / len(rs)
            count[ys.index(params[names[1]]), xs.index(params[names[0]])] = len(rs)
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    im = ax.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], rotation=45)
    ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
    ax.set_xlabel(_axis_label(names[0]))
    ax.set_ylabel(_axis_label(names[1]))
    for (i, j), v in np.ndenumerate(rate):
        if np.isfinite(v):
            ax.text(j, i, f"{v:.2f}\nn = {count[i, j]}", ha="center", va="center", fontsize=7)
    fig.colorbar(im, ax=ax, label="hold rate (samples that kept every funnel)")
    ax.set_title("Hold rate per design point (n: samples in the cell)", fontsize=10)
    fig.tight_layout()
    _save(fig, out, "hold_rate_map.png")


def _worst_figure(out: Path, tr, w: dict, row: SampleRow | None = None, limits=(), design_name: str = "") -> None:
    """The worst sample's ratios, u (with +-u_max) and chi, and when its run stopped."""
    t = tr["t"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    with np.errstate(all="ignore"):
        panels = ((axes[0, 0], tr["zbar"] / tr["rho"][:, None], "$\\bar z_i / \\rho$"),
                  (axes[0, 1], tr["eps"] / tr["beta2"][:, None], "$\\varepsilon_i / \\beta_2$"),
                  (axes[1, 0], tr["u"], "$u_i$"), (axes[1, 1], tr["chi"], "$\\chi_i$"))
    names = [str(a) for a in tr["agents"]] if "agents" in tr else [f"agent {i + 1}" for i in range(tr["u"].shape[1])]
    for ax, v, label in panels:
        lines = ax.plot(t, v)
        if "/" in label:
            ax.axhline(1, color="k", lw=0.6, ls="--")
            ax.axhline(-1, color="k", lw=0.6, ls="--")
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
    for v in sorted({v for v in limits if v is not None}):
        axes[1, 0].axhline(v, color="k", ls="-.", lw=0.8, gid="u_max")
        axes[1, 0].axhline(-v, color="k", ls="-.", lw=0.8, gid="u_max")
    if row is not None and row.failure_time is not None and math.isfinite(row.failure_time):
        for ax in axes.flat:
            ax.axvline(row.failure_time, color=FAIL_COLOR, ls=":", lw=1.2, gid="failure")
    axes[0, 0].legend(lines, names, fontsize=7, ncol=2, loc="best")
    for ax in axes[1]:
        ax.set_xlabel("t [s]")
    stop = (f"; stopped at t = {row.failure_time:.4g} s ({row.failure_kind})"
            if row is not None and row.failure_time is not None and math.isfinite(row.failure_time) else "")
    design = f" [{design_name.replace(chr(10), ', ')}]" if design_name else ""
    fig.suptitle(f"worst sample: point {w['point']}{design}, sample {w['sample']} (agent {w['agent']}){stop}")
    fig.tight_layout()
    _save(fig, out, "worst_sample.png")
