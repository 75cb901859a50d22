"""The tune folder: tuned.yaml, tune.json, tune.md and convergence.png, written atomically.

The folder is replaced as a whole (synth.atomic: a staging folder, then one swap): it holds one
search or the one before, never part of either. A folder with files ``synth tune`` did not write
is refused.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

from synth.atomic import check_out_folder, current_umask, staged_write

FILES = ("tuned.yaml", "tune.json", "tune.md", "convergence.png")
_OWN = re.compile("|".join(re.escape(f) for f in FILES))


def is_own_tune(folder: Path) -> bool:
    """True when ``folder`` holds only files ``synth tune`` writes (no folders, no links)."""
    return all(e.is_file() and not e.is_symlink() and _OWN.fullmatch(e.name) for e in Path(folder).iterdir())


def check_tune_out(out: Path) -> None:
    """Refuse, before any work, an ``--out`` that is a link, a file, or a folder of other files."""
    check_out_folder(out, "tune.json", is_own_tune, "synth tune")


def clean(v: Any) -> Any:
    """JSON-safe: NaN and infinities become None (tune.json is strict JSON)."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [clean(x) for x in v]
    return v


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def markdown(doc: dict) -> str:
    """tune.md: the baseline against the best trial, the factors, why the best fails if it does."""
    b, t = doc["baseline"], doc["best"]
    status = ("a feasible design was found" if t["feasible"] else "no trial was feasible; the best infeasible one "
              "is shown")
    out = ["# synth tune", "", f"Spec {doc['spec']}, cases {', '.join(doc['cases'])}"
           + (f", {doc['samples']} samples of {doc['robust']}" if doc.get("robust") else "")
           + f"; {doc['trials_run']} of {doc['trials_asked']} trials (seed {doc['seed']}, batch {doc['batch']}): "
           + status
           + (" (interrupted: the trials that finished)" if doc["interrupted"] else "") + ".", "",
           "| | baseline (trial 0) | best (trial " + str(t["number"]) + ") |", "|---|---|---|"]
    for key in ("held", "feasible", "objective"):
        out.append(f"| {key} | {_fmt(b[key])} | {_fmt(t[key])} |")
    for key, _ in doc["objective"].items():
        out.append(f"| worst {key} | {_fmt(b['worst'].get(key))} | {_fmt(t['worst'].get(key))} |")
    for key in doc["constraints"]:
        out.append(f"| constraint {key} | {_fmt(b['constraints'][key])} | {_fmt(t['constraints'][key])} |")
    for name in doc["parameters"]:
        out.append(f"| factor {name['name']} | 1 | {_fmt(t['params'][name['name']])} |")
    out += ["", "Objective: " + " + ".join(f"{w:g} {k}" for k, w in doc["objective"].items())
            + " of the worst run (synth compare's definitions); constraints (satisfied at <= 0): "
            "funnel = max ratio - 1, horizon = share of the horizon not reached, u_max = max |command|/u_max - 1.", ""]
    if t["failure"]:
        out += [f"The best trial fails: {t['failure']}", ""]
    if b["failure"]:
        out += [f"The baseline fails: {b['failure']}", ""]
    out += ["tuned.yaml is the spec with the best trial's gains; `synth simulate --plant tuned.yaml` runs it.", ""]
    return "\n".join(out)


def convergence_figure(doc: dict, path: Path) -> None:
    """Each trial's objective (feasible: filled), and the best feasible objective so far."""
    from synth.simulate.figures import pyplot
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    best, line_x, line_y = math.inf, [], []
    for t in doc["trials"]:
        obj = t["objective"]
        if obj is not None and obj > 0:
            ax.plot(t["number"], obj, "o", color="tab:blue" if t["feasible"] else "tab:red",
                    fillstyle="full" if t["feasible"] else "none", ms=5)
        if t["feasible"] and obj is not None:
            best = min(best, obj)
        if math.isfinite(best) and best > 0:
            line_x.append(t["number"])
            line_y.append(best)
    if line_x:
        ax.step(line_x, line_y, where="post", color="k", lw=1.2, label="best feasible so far")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("trial")
    ax.set_ylabel("objective (filled: feasible, open: not)")
    ax.set_title(f"synth tune: {doc['spec']}", fontsize=10)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def write_tune(out: Path, doc: dict, tuned_yaml: str) -> None:
    """Write the four files into ``out`` atomically."""
    out = Path(out)
    with staged_write(out, is_own_tune, lambda: check_tune_out(out),
                      "wrote {target}, but files that synth did not write appeared in the previous "
                      "folder while it ran; they are kept in {kept}") as tmp:
        (tmp / "tuned.yaml").write_text(tuned_yaml, encoding="utf-8")
        (tmp / "tune.md").write_text(markdown(doc), encoding="utf-8")
        with open(tmp / "tune.json", "w", encoding="utf-8") as fh:
            json.dump(clean(doc), fh, indent=2, sort_keys=True, allow_nan=False)
            fh.write("\n")
        convergence_figure(doc, tmp / "convergence.png")
        tmp.chmod(0o777 & ~current_umask())         # the staging folder was made 0700
