"""The measured safe sample period, recorded in a generated package (manifest and header).

``synth sample-period --json`` prints a result; ``synth --plant P --sample-period-result
FILE`` reads it back and records it. It is recorded only when it belongs to this package:
same design name, same spec digest (the same spec bytes), same precision, and a confirmed
period. A stale or foreign result is refused rather than printed into a header as a
guarantee. The file is untrusted input: bounded size and depth, plain JSON, checked fields only,
and a record that contradicts itself or the spec (a worst ratio of 1 or more, a failing period
at or below the answer, an answer past the horizon, a case the spec lacks) is refused too.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from synth.errors import SpecError
from synth.safe_read import read_json
from synth.spec.model import Design

MAX_BYTES = 1 << 20
MAX_DEPTH = 8               # the result nests three levels (probes, their first_failure)
FIELD = "--sample-period-result"


def _number(doc: dict, key: str, path: str, *, optional: bool = False) -> float | None:
    v = doc.get(key)
    if v is None and optional:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise SpecError(f"'{key}' must be a positive number, not {v!r}; pass the output of "
                        "`synth sample-period --json`", path=path, field=FIELD)
    return float(v)


def load_sample_period_record(path: str | Path, design: Design, precision: str) -> dict[str, Any]:
    """The recordable part of a ``synth sample-period --json`` result for this design.

    Parameters
    ----------
    path : str or Path
        The JSON file.
    design : Design
        The design being generated; the result must be of the same spec and name.
    precision : {"double", "float"}
        The package's precision; the result must have been measured at it.

    Returns
    -------
    dict
        ``sample_period``, ``worst_ratio``, ``failing_period`` (or None), ``horizon``,
        ``cases`` and ``precision``: what the manifest and the header record.
    """
    p = str(path)
    hint = "pass the output of `synth sample-period --json`"
    doc = read_json(path, max_bytes=MAX_BYTES, max_depth=MAX_DEPTH, field=FIELD, hint=hint)
    if not isinstance(doc, dict):
        raise SpecError(f"not a JSON object; {hint}", path=p, field=FIELD)
    if doc.get("refusal") is not None or doc.get("sample_period") is None:
        raise SpecError("the search found no confirmed sample period; nothing to record", path=p, field=FIELD)
    for key, want in (("design", design.name), ("spec_digest", design.digest), ("precision", precision)):
        if doc.get(key) != want:
            raise SpecError(f"the result is for {key} {doc.get(key)!r}, not {want!r}; run `synth sample-period` "
                            f"on this spec{' with --precision ' + precision if key == 'precision' else ''} again",
                            path=p, field=FIELD)
    cases = doc.get("cases")
    if not (isinstance(cases, list) and cases and all(isinstance(c, str) and c.isidentifier() for c in cases)):
        raise SpecError("'cases' must be a list of case names", path=p, field=FIELD)
    record = {"sample_period": _number(doc, "sample_period", p), "worst_ratio": _number(doc, "worst_ratio", p),
              "failing_period": _number(doc, "failing_period", p, optional=True),
              "horizon": _number(doc, "horizon", p), "cases": list(cases), "precision": precision}
    _check_consistent(record, doc, design, p)
    return record


def _check_consistent(rec: dict[str, Any], doc: dict, design: Design, path: str) -> None:
    """Refuse a record that contradicts itself or the spec: the header would state it as measured.

    What `synth sample-period` reports always satisfies these: the answer held in every case
    (every ratio below 1), no period at or below it failed (the search refuses otherwise), it
    never probes past the horizon, and it runs only the spec's cases, each once.
    """
    ts, fail, T = rec["sample_period"], rec["failing_period"], rec["horizon"]

    def refuse(why: str) -> SpecError:
        return SpecError(f"{why}; the result contradicts itself or this spec, run `synth sample-period` on "
                         "this spec again", path=path, field=FIELD)

    if rec["worst_ratio"] >= 1:
        raise refuse(f"'worst_ratio' {rec['worst_ratio']:g} is not below 1, so a funnel was left at the "
                     f"'sample_period' {ts:g} s it claims safe")
    if ts > T:
        raise refuse(f"'sample_period' {ts:g} s is longer than the 'horizon' {T:g} s it was measured over")
    if fail is not None and fail <= ts:
        raise refuse(f"'failing_period' {fail:g} s is not above the 'sample_period' {ts:g} s")
    if fail is not None and fail > T:
        raise refuse(f"'failing_period' {fail:g} s is longer than the 'horizon' {T:g} s")
    known = [c.name for c in design.simulation.cases] if design.simulation is not None else []
    unknown = [c for c in rec["cases"] if c not in known]
    if unknown:
        raise refuse(f"'cases' names {', '.join(unknown[:3])}, not a case of this spec (it has "
                     f"{', '.join(known) or 'none'})")
    if len(set(rec["cases"])) != len(rec["cases"]):
        raise refuse("'cases' names a case twice")
    _check_probes(doc, ts, path, refuse)


def _check_probes(doc: dict, ts: float, path: str, refuse: Callable[[str], SpecError]) -> None:
    """The optional ``confirmed`` periods and ``probes`` of the search must agree with the answer."""
    confirmed = doc.get("confirmed")
    if confirmed is not None:
        if not (isinstance(confirmed, list) and all(_positive(c) for c in confirmed)):
            raise refuse("'confirmed' must be a list of positive periods")
        if any(c > ts for c in confirmed):
            raise refuse(f"'confirmed' holds a period above the 'sample_period' {ts:g} s")
    probes = doc.get("probes")
    if probes is None:
        return
    if not (isinstance(probes, list) and all(isinstance(q, dict) and _positive(q.get("sample_period"))
                                             and isinstance(q.get("holds"), bool) for q in probes)):
        raise refuse("'probes' must be a list of {sample_period, holds, ...} objects")
    for q in probes:
        if not q["holds"] and q["sample_period"] <= ts:
            raise refuse(f"a probe at {q['sample_period']:g} s, at or below the 'sample_period' {ts:g} s, failed")
        ratio = q.get("worst_ratio")
        if q["holds"] and ratio is not None and not (_positive(ratio) and ratio < 1):
            raise refuse(f"a probe at {q['sample_period']:g} s holds with worst ratio {ratio!r}, not below 1")


def _positive(v: Any) -> bool:
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v) and v > 0
