"""Writing a simulation's results: NPZ and CSV trajectories, figures, summary.json.

Everything is written into a fresh staging folder beside the target and swapped into place
at the end (:mod:`synth.atomic`), so an interrupted run leaves either the previous results or
the new ones, never a half-written mix. A target folder that holds anything but a previous
run's results (recognised by its summary.json, which names the cases) is refused, and so is
one with files besides those synth writes; an empty folder is fine.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path

import numpy as np

from synth.atomic import staged_write
from synth.errors import OutputError
from synth.spec.paper import is_paper

PER_AGENT = ("yhat", "zbar", "delta", "nu", "eps", "e", "chi", "u")
COMMON = ("y0", "rho", "beta1", "beta2", "beta")


def _json_safe(v):
    """NaN and +-inf (a run that blew up) become null: summary.json stays strict JSON."""
    if isinstance(v, dict):
        return {k: _json_safe(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_json_safe(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v


def summary_dict(result) -> dict:
    """The run as plain JSON values (non-finite numbers as None)."""
    b = result.bounds
    return _json_safe({
        "design": result.design,
        "sample_period": result.sample_period,
        "ok": result.ok,
        "bounds": {"sigma_min": b.sigma_min, "kappa": b.kappa,
                   "beta1": {"A": b.beta1.A, "B": b.beta1.B, "iota": b.beta1.iota},
                   "beta": {"A": b.beta.A, "B": b.beta.B, "iota": b.beta.iota}},
        "cases": {
            c.case: {
                "ok": c.ok,
                "backend": c.backend,
                "failure": asdict(c.failure) if c.failure else None,
                "solver": asdict(c.stats),
                "t_end": float(c.trajectory.t[-1]),
                "agents": {a.agent: {k: v for k, v in asdict(a).items() if k != "agent"}
                           for a in c.summary},
                **({"network": c.network} if c.network is not None else {}),
            } for c in result.cases},
    })


def _write_case(case, agents, folder: Path) -> None:
    tr = case.trajectory
    arrays = {"t": tr.t, "on_grid": tr.on_grid, "agents": np.array(agents)}
    arrays.update({k: v for k, v in tr.signals.items()})
    np.savez_compressed(folder / f"{case.case}.npz", **arrays)
    header = ["t", *COMMON]
    cols = [tr.t] + [tr[k] for k in COMMON]
    for key in PER_AGENT:
        for i, nm in enumerate(agents):
            header.append(f"{key}_{nm}")
            cols.append(tr[key][:, i])
    th = tr["thhat"]
    for i, nm in enumerate(agents):
        for k in range(th.shape[2]):
            if np.any(np.isfinite(th[:, i, k])):
                header.append(f"thhat{k + 1}_{nm}")
                cols.append(th[:, i, k])
    with open(folder / f"{case.case}.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in np.column_stack(cols):
            w.writerow([f"{v:.10g}" for v in row])


_CASE = r"[A-Za-z0-9_.-]+"
_RESULT_FILE = re.compile(rf"{_CASE}(?:\.npz|\.csv|_filter\.png|_controller\.png|_states\.png|_pil_u\.png)")


def _foreign(folder: Path) -> list[str] | None:
    """The entries of a results folder that synth did not write, or None when it has no
    readable summary.json. synth's files are summary.json and, for each case it names, the
    case's NPZ, CSV and three figures; any folder or symlink is foreign."""
    try:
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        cases = [str(c) for c in summary["cases"]]
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return None
    own = {"summary.json"} | {f"{c}{s}" for c in cases for s in (".npz", ".csv", "_filter.png", "_controller.png",
                                                                 "_states.png", "_pil_u.png")}
    return sorted(e.name + ("/" if e.is_dir() else "") for e in folder.iterdir()
                  if e.is_symlink() or not e.is_file() or e.name not in own)


def is_own_results(folder: Path) -> bool:
    """True when ``folder`` holds only files synth writes into a results folder."""
    folder = Path(folder)
    if (folder / "summary.json").exists():
        return _foreign(folder) == []
    # A staging folder a kill left before summary.json (written last) was in it.
    return all(e.is_file() and not e.is_symlink() and _RESULT_FILE.fullmatch(e.name) for e in folder.iterdir())


def check_out(out: Path) -> None:
    """Refuse a target that holds anything but a previous run's results (before any work).
    An empty folder is fine."""
    out = Path(out)
    if out.is_symlink():
        raise OutputError(f"{out} is a symbolic link; pass the folder it points to, or another --out")
    if out.exists():
        if not out.is_dir():
            raise OutputError(f"{out} exists and is not a folder; choose another --out")
        if any(out.iterdir()):
            foreign = _foreign(out)
            if foreign is None:
                raise OutputError(f"{out} exists and does not hold a previous simulation's results "
                                  "(no summary.json); choose another --out or an empty folder")
            if foreign:
                raise OutputError(f"{out} holds files that synth did not write: {', '.join(foreign[:5])}"
                                  f"{f' and {len(foreign) - 5} more' if len(foreign) > 5 else ''}; synth never "
                                  "deletes them: move them away or choose another --out")
    if out.parent.exists() and not out.parent.is_dir():
        raise OutputError(f"{out.parent} is not a folder; choose another --out")


def write_results(result, out: Path, *, figures: bool = True, extra: dict | None = None,
                  extra_files: Callable[[Path], None] | None = None) -> list[Path]:
    """Write every case of ``result`` into ``out`` atomically; returns the files written.

    ``extra`` is merged into summary.json (``synth pil`` adds its ``pil`` block), and
    ``extra_files(folder)`` writes more files into the staging folder before the swap."""
    out = Path(out)
    with staged_write(out, is_own_results, lambda: check_out(out),
                      "wrote {target}, but files that synth did not write appeared in the previous "
                      "results while it ran; they are kept in {kept}") as tmp:
        for c in result.cases:
            _write_case(c, result.agents, tmp)
            if figures:
                from synth.simulate.figures import controller_figure, filter_figure, states_figure
                paper = is_paper(result.design)
                filter_figure(c, result.agents, tmp / f"{c.case}_filter.png", paper)
                controller_figure(c, result.agents, tmp / f"{c.case}_controller.png", paper)
                states_figure(c, result.agents, tmp / f"{c.case}_states.png", c.trajectory["x"].shape[2],
                              paper)
        if extra_files is not None:
            extra_files(tmp)
        with open(tmp / "summary.json", "w") as fh:
            json.dump({**summary_dict(result), **(extra or {})}, fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.chmod(tmp, 0o755)
    return sorted(out.iterdir())


def format_result(result) -> str:
    """A short human-readable account of a run, for ``synth simulate``."""
    lines = []
    for c in result.cases:
        st = c.stats
        lines.append(f"{c.case} ({c.backend}): {'ok' if c.ok else 'BOUND BROKEN'}; {st.method}: "
                     f"{st.steps} steps, nfev {st.nfev}, njev {st.njev}, nlu {st.nlu}, {st.wall_time:.2f} s")
        lines.append(f"  {'agent':10} {'|zbar|/rho':>10} {'|delta|/b1':>10} {'|eps|/b2':>10} {'|e|/beta':>10} "
                     f"{'peak |u|':>10} {'peak chi':>9} {'final |e|':>10}")
        for a in c.summary:
            lines.append(f"  {a.agent:10} {a.zbar_over_rho:10.4f} {a.delta_over_beta1:10.4f} "
                         f"{a.eps_over_beta2:10.4f} {a.e_over_beta:10.4f} {a.peak_u:10.4g} "
                         f"{a.peak_chi:9.4f} {a.final_e:10.3g}")
        if c.failure is not None:
            lines.append(f"  stopped: {c.failure.message}")
    if result.out is not None:
        lines.append(f"results in {result.out}")
    return "\n".join(lines) + "\n"
