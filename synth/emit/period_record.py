"""The measured safe sample period, recorded in a generated package (manifest and header).

``synth sample-period --json`` prints a result; ``synth --plant P --sample-period-result
FILE`` reads it back and records it. It is recorded only when it belongs to this package:
same design name, same spec digest (the same spec bytes), same precision, and a confirmed
period. A stale or foreign result is refused rather than printed into a header as a
guarantee. The file is untrusted input: bounded size, plain JSON, checked fields only.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from synth.errors import SpecError
from synth.spec.model import Design

MAX_BYTES = 1 << 20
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
    try:
        raw = Path(path).read_bytes()[:MAX_BYTES + 1]
    except OSError as exc:
        raise SpecError(f"cannot read it ({exc.strerror})", path=p, field=FIELD) from None
    if len(raw) > MAX_BYTES:
        raise SpecError(f"the file is over {MAX_BYTES} bytes; pass the output of `synth sample-period --json`",
                        path=p, field=FIELD)
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise SpecError("not a JSON object; pass the output of `synth sample-period --json`",
                        path=p, field=FIELD) from None
    if not isinstance(doc, dict):
        raise SpecError("not a JSON object; pass the output of `synth sample-period --json`", path=p, field=FIELD)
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
    return {"sample_period": _number(doc, "sample_period", p), "worst_ratio": _number(doc, "worst_ratio", p),
            "failing_period": _number(doc, "failing_period", p, optional=True),
            "horizon": _number(doc, "horizon", p), "cases": list(cases), "precision": precision}
