"""summary.json and the figures of a campaign, from its store alone (``synth campaign report DIR``)."""

from __future__ import annotations

import io
import json
import math
import os
import shlex
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from synth.campaign.store import DB_NAME, RATIOS, SampleRow, Store  # noqa: E402
from synth.errors import OutputError  # noqa: E402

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


def write_atomic_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename: never half-written."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _finite(v: float | None) -> float | None:
    return v if v is not None and math.isfinite(v) else None


def _replay(out: Path, row: SampleRow, spec_text: str, horizon: float, spec_name: str) -> str:
    """Write a spec whose simulation is this sample; return the command that replays it."""
    data = yaml.safe_load(spec_text)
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
    data["simulation"] = {"horizon": horizon, "agents": agents, "cases": {p["case"]: dict(zip(names, p["g"]))}}
    folder = out / "replay"
    folder.mkdir(exist_ok=True)
    path = folder / f"point{row.point}_sample{row.j}.yaml"
    write_atomic_text(path, f"# sample {row.j} of design point {row.point} of a campaign on {spec_name}\n"
                      + yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=1000))
    cmd = ["synth", "simulate", "--plant", str(path), "--case", p["case"], "--out", str(out / "replay" /
           f"point{row.point}_sample{row.j}")]
    if p.get("sample_period") is not None:
        cmd += ["--sample-period", repr(p["sample_period"])]
    line = shlex.join(cmd)
    if p.get("noise_sigma"):
        line += "  # without the measurement noise"
    return line


def summarize(out: Path) -> dict[str, Any]:
    """summary.json's content, from the store in ``out``.

    Parameters
    ----------
    out : Path
        A campaign folder.

    Returns
    -------
    dict
        ``samples``, ``held``, ``hold_rate``, ``wilson95``, ``per_design`` and ``worst``.
    """
    if not (out / DB_NAME).is_file():
        raise OutputError(f"{out} holds no campaign ({DB_NAME} is missing)")
    store = Store(out)
    try:
        meta = store.meta()
        designs = store.designs()
        rows = list(store.rows())
    finally:
        store.close()
    horizon = float(meta.get("horizon", "1"))
    n = len(rows)
    held = sum(r.held for r in rows)
    lo, hi = wilson(held, n)
    per = []
    for p, (params, _spec, _err) in designs.items():
        rs = [r for r in rows if r.point == p]
        h = sum(r.held for r in rs)
        wl, wh = wilson(h, len(rs))
        per.append({"point": p, "parameters": params, "samples": len(rs), "held": h,
                    "hold_rate": h / len(rs) if rs else None, "wilson95": [wl, wh]})
    worst = {}
    for k in RATIOS:
        cand = [r for r in rows if r.ratios[k] is not None and not math.isnan(r.ratios[k])]
        if not cand:
            continue
        r = max(cand, key=lambda r: r.ratios[k])
        worst[k] = {"ratio": _finite(r.ratios[k]), "point": r.point, "sample": r.j, "agent": r.worst_agent,
                    "held": r.held, "replay": _replay(out, r, designs[r.point][1], horizon, meta.get("spec", ""))}
    failures: dict[str, int] = {}
    for r in rows:
        if not r.held:
            failures[r.failure_kind or "?"] = failures.get(r.failure_kind or "?", 0) + 1
    return {"samples": n, "expected": int(meta.get("samples", n)), "held": held,
            "hold_rate": held / n if n else None, "wilson95": [lo, hi], "failures": failures,
            "peak_u": _finite(max((r.peak_u for r in rows if r.peak_u == r.peak_u), default=float("nan"))),
            "peak_chi": _finite(max((r.peak_chi for r in rows if r.peak_chi == r.peak_chi),
                                    default=float("nan"))),
            "wall_time_per_sample": sum(r.wall_time for r in rows) / n if n else None,
            "per_design": per, "worst": worst}


def _save(fig, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    fig.savefig(tmp, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    os.replace(tmp, path)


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
    summary = summarize(out)
    write_atomic_text(out / "summary.json", json.dumps(summary, indent=2, allow_nan=False) + "\n")
    store = Store(out)
    try:
        rows = list(store.rows())
        designs = store.designs()
        fig, axes = plt.subplots(1, len(RATIOS), figsize=(4 * len(RATIOS), 3.2))
        for ax, k in zip(axes, RATIOS):
            v = np.array([r.ratios[k] for r in rows], dtype=float)
            v = v[np.isfinite(v)]
            ax.hist(np.minimum(v, 1.5), bins=30, color="tab:blue")
            ax.axvline(1.0, color="tab:red", lw=1)
            ax.set_xlabel(f"worst {LABELS[k]}")
        axes[0].set_ylabel("samples")
        fig.tight_layout()
        _save(fig, out / "worst_ratios.png")
        _hold_map(out, designs, rows)
        w = summary["worst"].get("eps_over_beta2") or next(iter(summary["worst"].values()), None)
        if w is not None:
            blob = store.trajectory(w["point"], w["sample"])
            if blob:
                _worst_figure(out, np.load(io.BytesIO(blob)), w)
    finally:
        store.close()
    return summary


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
    for p, (params, _s, _e) in designs.items():
        rs = [r for r in rows if r.point == p]
        if rs:
            rate[ys.index(params[names[1]]), xs.index(params[names[0]])] = sum(r.held for r in rs) / len(rs)
    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    im = ax.imshow(rate, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], rotation=45)
    ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    for (i, j), v in np.ndenumerate(rate):
        if np.isfinite(v):
            ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=8)
    fig.colorbar(im, ax=ax, label="hold rate")
    ax.set_title("hold rate")
    fig.tight_layout()
    _save(fig, out / "hold_rate_map.png")


def _worst_figure(out: Path, tr, w: dict) -> None:
    t = tr["t"]
    fig, axes = plt.subplots(2, 2, figsize=(10, 6), sharex=True)
    with np.errstate(all="ignore"):
        panels = ((axes[0, 0], tr["zbar"] / tr["rho"][:, None], "zbar/rho"),
                  (axes[0, 1], tr["eps"] / tr["beta2"][:, None], "eps/beta_2"),
                  (axes[1, 0], tr["u"], "u"), (axes[1, 1], tr["chi"], "chi"))
    for ax, v, label in panels:
        ax.plot(t, v)
        if "/" in label:
            ax.axhline(1, color="k", lw=0.6, ls="--")
            ax.axhline(-1, color="k", lw=0.6, ls="--")
        ax.set_ylabel(label)
    for ax in axes[1]:
        ax.set_xlabel("t (s)")
    fig.suptitle(f"worst sample: point {w['point']}, sample {w['sample']} (agent {w['agent']})")
    fig.tight_layout()
    _save(fig, out / "worst_sample.png")
