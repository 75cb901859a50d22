"""The checks every campaign.yaml value passes: each refusal is a SpecError naming the key and line."""

from __future__ import annotations

import math
from typing import Any

from synth.errors import SpecError
from synth.simulate.options import check_sampling
from synth.spec.checks import did_you_mean, kind
from synth.spec.yamlio import LineDict


class Check:
    def __init__(self, path: str) -> None:
        self.path = path

    def error(self, fld: str, message: str, line: int | None) -> SpecError:
        return SpecError(message, path=self.path, field=fld, line=line)

    def mapping(self, value: Any, fld: str, line: int | None) -> LineDict:
        if not isinstance(value, dict):
            raise self.error(fld, f"must be a mapping (key: value), not {kind(value)}", line)
        return value if isinstance(value, LineDict) else LineDict(value)

    def keys(self, m: LineDict, fld: str, required: set[str] | frozenset[str],
             optional: set[str] | frozenset[str]) -> None:
        for k in m:
            if k not in required | optional:
                known = sorted(required | optional)
                raise self.error(f"{fld}.{k}" if fld else str(k),
                                 f"unknown key; {did_you_mean(k, known)}use one of {', '.join(known)}",
                                 m.lines.get(k, m.line))
        for k in sorted(required - set(m)):
            raise self.error(f"{fld}.{k}" if fld else k, "is missing", m.line)

    def number(self, value: Any, fld: str, line: int | None, *, low: float | None = None,
               high: float | None = None, strict_low: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(fld, f"must be a number, not {value!r}", line)
        v = float(value)
        if not math.isfinite(v):
            raise self.error(fld, f"must be finite, not {value!r}", line)
        if low is not None and (v < low or (strict_low and v == low)):
            raise self.error(fld, f"must be {'>' if strict_low else '>='} {low:g}, not {v:g}", line)
        if high is not None and v > high:
            raise self.error(fld, f"must be at most {high:g}, not {v:g}", line)
        return v

    def integer(self, value: Any, fld: str, line: int | None, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(fld, f"must be a whole number, not {value!r}", line)
        if not low <= value <= high:
            raise self.error(fld, f"must be in {low}..{high}, not {value}", line)
        return int(value)

    def choice(self, value: Any, fld: str, line: int | None, options: tuple[str, ...]) -> str:
        if value not in options:
            raise self.error(fld, f"{value!r} is not one of {', '.join(options)}", line)
        return str(value)

def check_period(c: Check, ts: float, horizon: float, fld: str, ln: int | None) -> None:
    """A sample period the simulator runs over the horizon (each sample would refuse it otherwise)."""
    try:
        check_sampling(ts, horizon)
    except SpecError as exc:
        raise c.error(fld, exc.reason, ln) from None
