"""The comparison's folder: compare.json, compare.md and one overlay per case, written atomically.

The folder is replaced as a whole (synth.atomic: a staging folder, then one swap), so it
holds one comparison or the one before, never part of either; nothing is left on a failure
or an interrupt. A folder that holds anything but synth's comparison files is refused.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from synth.atomic import check_out_folder, current_umask, staged_write
from synth.numfmt import HUGE, engineering

_OWN = re.compile(r"compare\.json|compare\.md|overlay_[A-Za-z_][A-Za-z0-9_]*\.png|tuned_[a-z0-9-]+\.yaml")

# The table's columns: (key, heading, format).
COLUMNS = (("law", "law", "{}"), ("case", "case", "{}"), ("held", "held", "{}"),
           ("peak_u", "peak abs(u)", "{:.3g}"), ("peak_u_command", "peak abs(command)", "{:.3g}"),
           ("u_saturated_fraction", "u at limit", "{:.0%}"),
           ("rms_u", "RMS u", "{:.3g}"), ("tv_u", "TV(u)/s", "{:.3g}"),
           ("worst_eps_ratio", "max abs(eps)/beta_2", "{:.3f}"),
           ("worst_zbar_ratio", "max abs(zbar)/rho", "{:.3f}"),
           ("ise", "ISE", "{:.3g}"), ("settle_s", "settle [s]", "{:.2f}"), ("ops", "ops", "{}"),
           ("text_bytes", ".text [B]", "{}"), ("pil_instructions", "instr/step", "{:.0f}"),
           ("safe_ts", "safe Ts [s]", "{:.3g}"))


def is_own_compare(folder: Path) -> bool:
    """True when ``folder`` holds only files ``synth compare`` writes (no folders, no links)."""
    return all(e.is_file() and not e.is_symlink() and _OWN.fullmatch(e.name) for e in Path(folder).iterdir())


def check_compare_out(out: Path) -> None:
    """Refuse, before any work, an ``--out`` that is a link, a file, or a folder with files
    that are not an earlier comparison's. An empty folder is fine."""
    check_out_folder(out, "compare.json", is_own_compare, "synth compare")


def _cell(row: dict, key: str, fmt: str) -> str:
    v = row.get(key)
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float) and abs(v) >= HUGE:
        return engineering(v)
    return fmt.format(v)


def table(doc: dict, columns=COLUMNS) -> list[str]:
    """The Markdown table of ``doc``'s rows (the safe Ts column only when it was searched, the
    actuator columns only when a law ran under an actuator limit)."""
    limited = any(r.get("u_limited") for r in doc["rows"])
    cols = [c for c in columns if (c[0] != "safe_ts" or any(r.get("safe_ts") is not None for r in doc["rows"]))
            and (limited or c[0] not in ("peak_u_command", "u_saturated_fraction"))]
    lines = ["| " + " | ".join(h for _, h, _ in cols) + " |", "|" + "---|" * len(cols)]
    return lines + ["| " + " | ".join(_cell(r, k, f) for k, _, f in cols) + " |" for r in doc["rows"]]


def stopped(doc: dict) -> list[str]:
    """One line per run that stopped before the horizon."""
    return [f"- {r['law']}, {r['case']}: {r['failure']}" for r in doc["rows"] if r.get("failure")]


def markdown(doc: dict) -> str:
    """compare.md: the table of ``doc`` (compare.json's content), the runs that stopped early,
    what was not measured and why, and the definitions."""
    notes = sorted({f"- {k}: {v}" for r in doc["rows"] for k, v in r.get("notes", {}).items()})
    out = ["# Tracking laws compared", "", "Specs: " + ", ".join(f"{s['file']} ({s['law']})" for s in doc["specs"]),
           "", *table(doc), ""]
    if stopped(doc):
        out += ["Runs that stopped early:", "", *stopped(doc), ""]
    if notes:
        out += ["Not measured:", "", *notes, ""]
    if doc.get("tune"):
        out += ["Tuned first by synth tune, the same budget for every law (tuned_<law>.yaml holds each design):", ""]
        for law, t in doc["tune"].items():
            factors = ", ".join(f"{k} x{v:.4g}" for k, v in t["params"].items())
            out.append(f"- {law}: {t['trials']} trials (seed {t['seed']}), best trial {t['best_trial']} ({factors}), "
                       + ("feasible" if t["feasible"] else f"none feasible: {t['failure']}"))
        out.append("")
    out += ["Definitions: " + doc["definitions"], ""]
    return "\n".join(out)


def write_compare(out: Path, doc: dict, draw) -> list[Path]:
    """Write compare.json, compare.md and (``draw(folder)``) the overlays into ``out`` atomically."""
    out = Path(out)
    with staged_write(out, is_own_compare, lambda: check_compare_out(out),
                      "wrote {target}, but files that synth did not write appeared in the previous "
                      "folder while it ran; they are kept in {kept}") as tmp:
        draw(tmp)
        (tmp / "compare.md").write_text(markdown(doc), encoding="utf-8")
        with open(tmp / "compare.json", "w", encoding="utf-8") as fh:
            json.dump(doc, fh, indent=2, sort_keys=True, allow_nan=False)
            fh.write("\n")
        tmp.chmod(0o777 & ~current_umask())         # the staging folder was made 0700
    return sorted(out.iterdir())
