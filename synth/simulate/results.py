"""Writing a simulation's results: NPZ and CSV trajectories, figures, summary.json.

Everything is written into a fresh staging folder beside the target and swapped into place
at the end (:mod:`synth.atomic`), so an interrupted run leaves either the previous results or
the new ones, never a half-written mix. A target folder that holds anything but a previous
run's results (recognised by its summary.json, which names the cases) is refused, and so is
one with files besides those synth writes; an empty folder is fine. The cases of the previous
run that this one does not redo are carried into the staging folder (files and summary.json
entries) before the swap, so a run of one case keeps the others.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
import shutil
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path

import numpy as np

from synth.atomic import current_umask, probe, staged_write
from synth.errors import OutputError
from synth.numfmt import cell
from synth.safe_read import read_json
from synth.simulate.records import VERDICT_BROKEN
from synth.simulate.signals import CHATTER_SIGN_CHANGES
from synth.spec.paper import is_paper
from synth.words import plural

PER_AGENT = ("yhat", "zbar", "delta", "nu", "eps", "e", "chi", "u")
COMMON = ("y0", "rho", "beta1", "beta2", "beta")
# summary.json holds a few hundred bytes per agent and case (5000 agents, several cases: ~10 MB),
# nested about 5 levels; past these it is not a file synth wrote.
SUMMARY_MAX_BYTES = 64 << 20
SUMMARY_MAX_DEPTH = 16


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
        "spec_digest": result.spec_digest,
        "order": result.order,
        "sample_period": result.sample_period,
        "ok": result.ok,
        "bounds": {"sigma_min": b.sigma_min, "kappa": b.kappa,
                   "beta1": {"A": b.beta1.A, "B": b.beta1.B, "iota": b.beta1.iota},
                   "beta": {"A": b.beta.A, "B": b.beta.B, "iota": b.beta.iota}},
        "cases": {
            c.case: {
                "ok": c.ok,
                "verdict": c.verdict,
                "backend": c.backend,
                "failure": asdict(c.failure) if c.failure else None,
                "solver": asdict(c.stats),
                "t_end": float(c.trajectory.t[-1]),
                "agents": {a.agent: {k: v for k, v in asdict(a).items() if k != "agent"}
                           for a in c.summary},
                **({"network": c.network} if c.network is not None else {}),
            } for c in result.cases},
    })


def case_arrays(case, agents) -> dict:
    """What a case's NPZ holds: t, on_grid, the agents' names and every signal of its trajectory."""
    tr = case.trajectory
    arrays = {"t": tr.t, "on_grid": tr.on_grid, "agents": np.array(agents)}
    arrays.update({k: v for k, v in tr.signals.items()})
    return arrays


def _write_mcap(case, agents, folder: Path, metadata: dict) -> None:
    """The case's NPZ record as ``<case>.mcap`` (synth.mcap_log): one channel per array and agent."""
    from synth.mcap_log import record_signals, write_mcap
    write_mcap(folder / f"{case.case}.mcap", record_signals(agents, case_arrays(case, agents)),
               metadata={**metadata, "case": case.case, "backend": case.backend})


def _write_case(case, agents, folder: Path) -> None:
    tr = case.trajectory
    # Stored, not deflated: zlib took 0.2 s a case of the paper's for 16 % of the size (measured).
    np.savez(folder / f"{case.case}.npz", **case_arrays(case, agents))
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
        # numpy's writer, in csv's format (%.10g, commas, CRLF): a Python list per row cost 0.25 ms.
        np.savetxt(fh, np.column_stack(cols), fmt="%.10g", delimiter=",", newline="\r\n")


_CASE = r"[A-Za-z0-9_.-]+"
CASE_SUFFIXES = (".npz", ".csv", "_filter.png", "_controller.png", "_states.png", "_pil_u.png", ".mcap")
_RESULT_FILE = re.compile(rf"{_CASE}(?:\.npz|\.csv|_filter\.png|_controller\.png|_states\.png|_pil_u\.png"
                          r"|\.mcap)")


def _read_summary(folder: Path) -> dict | None:
    """A results folder's summary.json, or None when it is missing, unreadable, too large or
    not a mapping whose ``cases`` is a mapping of mappings."""
    try:
        # Bounded: a huge or deeply nested summary.json is not one synth wrote.
        summary = read_json(folder / "summary.json", max_bytes=SUMMARY_MAX_BYTES, max_depth=SUMMARY_MAX_DEPTH)
    except (OSError, ValueError, KeyError, TypeError):     # SpecError is a ValueError
        return None
    if not (isinstance(summary, dict) and isinstance(summary.get("cases"), dict)
            and all(isinstance(v, dict) for v in summary["cases"].values())):
        return None
    return summary


def _foreign(folder: Path) -> list[str] | None:
    """The entries of a results folder that synth did not write, or None when it has no
    readable summary.json. synth's files are summary.json and, for each case it names, the
    case's NPZ, CSV and three figures; any folder or symlink is foreign."""
    summary = _read_summary(folder)
    if summary is None:
        return None
    cases = [str(c) for c in summary["cases"]]
    own = {"summary.json"} | {f"{c}{s}" for c in cases for s in CASE_SUFFIXES}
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
    probe(out)
    if out.is_symlink():
        raise OutputError(f"{out} is a symbolic link; pass the folder it points to, or another --out")
    if out.exists():
        if not out.is_dir():
            raise OutputError(f"{out} exists and is not a folder; choose another --out")
        if any(out.iterdir()):
            foreign = _foreign(out)
            if foreign is None:
                raise OutputError(f"{out} exists and does not hold a previous simulation's results "
                                  "(no summary.json that synth could read); choose another --out or an empty folder")
            if foreign:
                raise OutputError(f"{out} holds files that synth did not write: {', '.join(foreign[:5])}"
                                  f"{f' and {len(foreign) - 5} more' if len(foreign) > 5 else ''}; synth never "
                                  "deletes them: move them away or choose another --out")
    if out.parent.exists() and not out.parent.is_dir():
        raise OutputError(f"{out.parent} is not a folder; choose another --out")


# What two runs must share for the cases of one to be kept beside the other's in one folder.
_PIL_IDENTITY = ("target", "precision", "sample_period", "agents_on_target")
_IDENTITY_WORDS = {"design": "design name", "spec_digest": "spec file content", "order": "order",
                   "sample_period": "sample period", "pil": "PIL set-up (or PIL beside simulate)"}


def run_identity(design: str | None, spec_digest: str | None, order: int | None, sample_period: float | None,
                 pil: dict | None = None) -> dict:
    """The identity of a run (see :func:`kept_cases`): its spec, order, sample period and,
    for ``synth pil``, the ``pil`` block's set-up."""
    return {"design": design, "spec_digest": spec_digest, "order": order, "sample_period": sample_period,
            "pil": None if pil is None else {k: pil.get(k) for k in _PIL_IDENTITY}}


def _identity(summary: dict) -> dict:
    pil = summary.get("pil")
    return run_identity(summary.get("design"), summary.get("spec_digest"), summary.get("order"),
                        summary.get("sample_period"), pil if isinstance(pil, dict) else None)


def _kept(out: Path, identity: dict, cases: list[str]) -> tuple[list[str], dict | None]:
    out = Path(out)
    probe(out)
    summary = _read_summary(out) if out.is_dir() and not out.is_symlink() else None
    if summary is None:
        return [], None
    kept = [c for c in summary["cases"] if c not in cases]
    if not kept:
        return [], summary
    bad = [c for c in kept if not re.fullmatch(_CASE, c) or c in (".", "..")]
    if bad:
        raise OutputError(f"{out / 'summary.json'} names a case {bad[0][:40]!r} that is not a plain name; it was "
                          "not written by synth: move the folder away or choose another --out")
    old = _identity(summary)
    diff = [_IDENTITY_WORDS[k] for k in identity if old.get(k) != identity[k]]
    if "spec_digest" not in summary:     # written before summary.json recorded its spec
        diff = ["spec, which its summary.json does not record"]
    if diff:
        raise OutputError(f"{out} holds the results of {plural(len(kept), 'case')} ({', '.join(kept)}) of a run "
                          f"with another {' and '.join(diff)}; this run of {', '.join(cases)} cannot keep them beside "
                          "its own: run those cases too (--case all), or choose another --out")
    return kept, summary


def kept_cases(out: Path, identity: dict, cases: list[str]) -> list[str]:
    """The cases of the results already in ``out`` that a run of ``cases`` does not redo:
    :func:`write_results` carries their files and summary.json entries over into the new folder.

    Raises OutputError when there are such cases but they come from a run with another
    identity (:func:`run_identity`: another spec, order, sample period or PIL set-up), whose
    results would sit beside these as if they were one study: refused, never dropped."""
    return _kept(out, identity, cases)[0]


def _carry(src: Path, dst: Path) -> None:
    """A previous result file into the staging folder: a hard link (same file system, no copy),
    else a copy. The old folder is removed after the swap; the link keeps the data."""
    try:
        os.link(src, dst, follow_symlinks=False)
    except OSError:
        shutil.copy2(src, dst, follow_symlinks=False)


def _merged(old: dict, new: dict, kept: list[str]) -> dict:
    """``new``'s summary with the ``kept`` cases of ``old`` (and of its ``pil`` block) in it,
    in the old folder's order, new cases after them; ``ok`` over every case."""
    def merge(a: dict, b: dict) -> dict:
        order = [*a, *(c for c in b if c not in a)]
        return {c: (b[c] if c in b else a[c]) for c in order if c in b or c in kept}
    out = {**new, "cases": merge(old["cases"], new["cases"])}
    out["ok"] = all(v.get("ok") is True for v in out["cases"].values())
    op, np_ = old.get("pil"), new.get("pil")
    if isinstance(op, dict) and isinstance(np_, dict) and isinstance(op.get("cases"), dict):
        out["pil"] = {**np_, "cases": merge(op["cases"], np_.get("cases", {}))}
    return out


def write_results(result, out: Path, *, figures: bool = True, extra: dict | None = None,
                  extra_files: Callable[[Path], None] | None = None, design=None, mcap: bool = False,
                  command: str = "simulate", drawn: Callable[[], Mapping[str, bytes]] | None = None) -> list[Path]:
    """Write every case of ``result`` into ``out`` atomically; returns the files written.

    The cases of a previous run in ``out`` that this one does not redo are kept: their files
    and summary.json entries are carried into the new folder before the swap (refused when
    they come from another kind of run: :func:`kept_cases`).
    ``extra`` is merged into summary.json (``synth pil`` adds its ``pil`` block), and
    ``extra_files(folder)`` writes more files into the staging folder before the swap; the
    figures mark ``design``'s actuator limits and true theta (None: neither). ``mcap`` writes
    each case's record as ``<case>.mcap`` too (:mod:`synth.mcap_log`; ``command`` names the
    command in its metadata). ``drawn``: the figures already drawn (PNG bytes by file name,
    :mod:`synth.simulate.figure_pool`), written in place of drawing them here: ``drawn()`` is
    called once the cases' own files are written (the figures still being drawn meanwhile)."""
    out = Path(out)
    summary = {**summary_dict(result), **(extra or {})}
    with staged_write(out, is_own_results, lambda: check_out(out),
                      "wrote {target}, but files that synth did not write appeared in the previous "
                      "results while it ran; they are kept in {kept}") as tmp:
        # Under the lock, and after check_out found only synth's files in out.
        kept, old = _kept(out, _identity(summary), [c.case for c in result.cases])
        for c in kept:
            for suffix in CASE_SUFFIXES:
                src = out / f"{c}{suffix}"
                if src.is_file() and not src.is_symlink():
                    _carry(src, tmp / src.name)
        if kept and old is not None:
            summary = _merged(old, summary, kept)
        for c in result.cases:
            _write_case(c, result.agents, tmp)
            if mcap:
                _write_mcap(c, result.agents, tmp, {"command": command, "design": result.design,
                                                    "spec_digest": str(result.spec_digest),
                                                    "sample_period": repr(result.sample_period)})
            if figures and drawn is None:
                from synth.simulate.figure_marks import marks_of
                from synth.simulate.figures import controller_figure, filter_figure, states_figure
                paper = is_paper(result.design)
                marks = marks_of(design) if design is not None else None
                filter_figure(c, result.agents, tmp / f"{c.case}_filter.png", paper, marks)
                controller_figure(c, result.agents, tmp / f"{c.case}_controller.png", paper, marks)
                states_figure(c, result.agents, tmp / f"{c.case}_states.png", c.trajectory["x"].shape[2],
                              paper, marks)
        pngs = drawn() if drawn is not None else {}
        for name in sorted(pngs):
            (tmp / name).write_bytes(pngs[name])
        if extra_files is not None:
            extra_files(tmp)
        with open(tmp / "summary.json", "w") as fh:
            json.dump(summary, fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.chmod(tmp, 0o777 & ~current_umask())     # the staging folder was made 0700
    return sorted(out.iterdir())


def chatter_warning(a) -> str:
    """The console's warning column: "chatter" when u changes sign more than
    :data:`synth.simulate.signals.CHATTER_SIGN_CHANGES` times a second over the last quarter of
    the record. A warning, not a verdict: the bounds may hold while u chatters."""
    return "chatter" if a.u_sign_changes > CHATTER_SIGN_CHANGES else ""


def format_result(result) -> str:
    """A short human-readable account of a run, for ``synth simulate``."""
    lines = []
    # The actuator columns (peak of the law's command, share of time at the limit) only for a
    # design with a limit: without one they repeat peak |u| and 0.
    limited = bool(getattr(result, "u_limited", False))
    for c in result.cases:
        st = c.stats
        verdict = c.verdict if c.verdict != VERDICT_BROKEN else c.verdict.upper()
        lines.append(f"{c.case} ({c.backend}): {verdict}; {st.method}: "
                     f"{plural(st.steps, 'step')}, nfev {st.nfev}, njev {st.njev}, nlu {st.nlu}, {st.wall_time:.2f} s")
        if getattr(c, "network", None) is not None:
            lines.append(f"  networked: {c.network.get('model', 'see summary.json')}")
            sent = [f"{e['edge']} {100 * e['fraction']:.3g} %" for e in c.network.get("edges", ()) if "fraction" in e]
            if sent:        # a triggered run: its packets against the periodic ones, per edge
                lines.append(f"  packets sent of the periodic: {', '.join(sent)}")
        lines.append(f"  {'agent':10} {'|zbar|/rho':>10} {'|delta|/b1':>10} {'|eps|/b2':>10} {'|e|/beta':>10} "
                     f"{'peak |u|':>10} {'peak chi':>9} {'final |e|':>10} {'TV(u)/s':>9} {'u sgn/s':>8}"
                     + (f" {'peak |cmd|':>10} {'u sat %':>7}" if limited else "") + "  warning")
        for a in c.summary:
            lines.append(f"  {a.agent:10} {cell(a.zbar_over_rho, '10.4f')} {cell(a.delta_over_beta1, '10.4f')} "
                         f"{cell(a.eps_over_beta2, '10.4f')} {cell(a.e_over_beta, '10.4f')} {cell(a.peak_u, '10.4g')} "
                         f"{cell(a.peak_chi, '9.4f')} {cell(a.final_e, '10.3g')} {cell(a.u_total_variation, '9.3g')} "
                         f"{cell(a.u_sign_changes, '8.3g')}"
                         + (f" {cell(a.peak_u_command, '10.4g')} {100 * a.u_saturated_fraction:7.1f}"
                            if limited else "")
                         + f"  {chatter_warning(a)}".rstrip())
        if c.failure is not None:
            lines.append(f"  stopped: {c.failure.message}")
    if result.out is not None:
        kept = f" (kept {plural(len(result.kept), 'case')} of an earlier run: {', '.join(result.kept)})" \
            if result.kept else ""
        lines.append(f"results in {result.out}{kept}")
    return "\n".join(lines) + "\n"
