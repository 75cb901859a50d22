"""What a stored value must be: the checks of every meta entry, design and sample row read back.

A store may come from anyone, so each value is checked for its type and range as a spec field
is, and a wrong one is a :class:`SpecError` naming the table, the row and the column (one line,
exit 2), never a traceback in the report. SQLite keeps a NaN as NULL: a NULL ratio, peak or
time reads back as NaN (or None where the column may be empty).
"""

from __future__ import annotations

import io
import json
import math
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.lib.format as npformat

from synth.errors import SpecError

Bad = Callable[..., SpecError]
MAX_TEXT = 2_000_000           # characters of one stored text (a spec is at most 1 MB)
MAX_POINT = 10_000             # design points of a study (synth.campaign.config.MAX_POINTS)
MAX_INDEX = 10**9              # a sample's index j: more than any budget allows
MAX_ROWS = 1_000_000           # samples x design points of one study (the campaign's budget)
RATIOS = ("zbar_over_rho", "delta_over_beta1", "eps_over_beta2", "e_over_beta")
META_KEYS = ("format", "config", "spec_sha256", "spec", "samples", "horizon", "points", "backend")
PARAM_KEYS = {"case", "theta", "x0", "yhat0", "g", "sample_period", "noise_sigma", "noise_seed"}
SWEPT = {"c", "gamma", "filter_c", "rho.pinf", "beta2.pinf", "lambda", "u_max", "nussbaum", "law", "sample_period",
         "network.delay", "network.loss", "network.period", "network.trigger.sigma", "network.trigger.dwell",
         "network.trigger.floor", "network.trigger.threshold"}
NETWORK_KEYS = {"delay", "loss", "period", "seed"}
TRIGGER_KEYS = {"sigma", "dwell", "floor", "threshold"}       # a sample's swept trigger numbers


@dataclass(frozen=True)
class SampleRow:
    """One sample's outcome, as stored.

    ``ratios`` holds each signal's worst ratio over the agents, ``agents`` the agent it
    belongs to (None when the sample has none), ``worst_agent`` the agent of the largest of them.
    """
    point: int
    j: int
    seed: int
    params: dict[str, Any]
    held: bool
    failure_kind: str | None
    failure_agent: str | None
    failure_time: float | None
    failure_signal: str | None
    message: str | None
    ratios: dict[str, float]
    worst_agent: str | None
    peak_u: float
    peak_chi: float
    wall_time: float
    trajectory: bytes | None = None
    agents: dict[str, str | None] | None = None
    # the worst over the agents of the law's command before the actuator limit, and of the share
    # of the run u sat at the limit (synth.simulate.records.AgentSummary); NaN for an error row
    peak_u_command: float = float("nan")
    u_saturated_fraction: float = float("nan")
    # over the triggered edges (synth.network.channel.Channel.trigger_stats): the packets sent
    # over the periodic ones (total sent / total periodic) and the smallest inter-event time (s);
    # NaN when the run triggers no edge (or it is an error row)
    packet_fraction: float = float("nan")
    min_interval: float = float("nan")

    def agent_of(self, k: str) -> str | None:
        """The agent whose ratio ``k`` is this sample's worst."""
        return (self.agents or {}).get(k)

    def outcome(self) -> tuple:
        """Everything but the wall time: what must not depend on where the sample ran."""
        return (self.point, self.j, self.seed, json.dumps(self.params, sort_keys=True), self.held,
                self.failure_kind, self.failure_agent, self.failure_time, self.failure_signal,
                tuple(self.ratios[k] for k in RATIOS), self.worst_agent,
                tuple(self.agent_of(k) for k in RATIOS), self.peak_u, self.peak_chi, self.peak_u_command,
                self.u_saturated_fraction,
                # NaN (no triggered edge) as None: NaN != NaN would make two equal rows differ
                *(None if math.isnan(v) else v for v in (self.packet_fraction, self.min_interval)))


def _json(text: Any, bad: Bad, fld: str) -> Any:
    if not isinstance(text, str):
        raise bad(f"{fld} is {type(text).__name__}, not JSON text", fld)
    try:
        return json.loads(text)
    except (ValueError, RecursionError):
        raise bad(f"{fld} is not JSON", fld) from None


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v: Any, bad: Bad, fld: str, low: int, high: int) -> int:
    if type(v) is not int or not low <= v <= high:
        raise bad(f"{fld} is {v!r}, not a whole number in {low}..{high}", fld)
    return v


def _text(v: Any, bad: Bad, fld: str, *, empty: bool = True, line: bool = False) -> str | None:
    if v is None and empty:
        return None
    if not isinstance(v, str) or (line and any(ord(ch) < 32 or ord(ch) == 127 for ch in v)):
        raise bad(f"{fld} is {type(v).__name__ if not isinstance(v, str) else 'text with control characters'}, "
                  "not a line of text", fld)
    return v


def _real(v: Any, bad: Bad, fld: str, *, empty: bool = True, inf: bool = False) -> float:
    """A REAL column: a number (infinite when ``inf``), or NULL (a NaN stored) when ``empty``."""
    if v is None and empty:
        return float("nan")
    if not (_finite(v) or (inf and isinstance(v, float) and math.isinf(v))):
        raise bad(f"{fld} is {v!r}, not a number", fld)
    return float(v)


def _fraction(v: Any, bad: Bad, fld: str) -> float:
    """A share in [0, 1], or NULL (an error row)."""
    x = _real(v, bad, fld)
    if not (math.isnan(x) or 0 <= x <= 1):
        raise bad(f"{fld} is {v!r}, not a share between 0 and 1", fld)
    return x


def check_lengths(query: Callable[[str], list[tuple]], table: str, cols: tuple[str, ...], bad: Bad) -> None:
    """No stored text longer than :data:`MAX_TEXT` (each is read whole)."""
    got = query(f"SELECT {', '.join(f'max(length({c}))' for c in cols)} FROM {table}")[0]
    for c, n in zip(cols, got):
        if n is not None and n > MAX_TEXT:
            raise bad(f"{table}.{c} holds {n} characters, more than {MAX_TEXT}", f"{table}.{c}")


def parameters(p: Any, bad: Bad, fld: str) -> dict[str, Any]:
    """A design point's parameters: swept names -> a finite number (or a Nussbaum string)."""
    if not isinstance(p, dict):
        raise bad(f"{fld} is {type(p).__name__}, not a mapping of swept parameters", fld)
    for k, v in p.items():
        if k not in SWEPT:
            raise bad(f"{fld} names {k!r}, which is not a sweep parameter", fld)
        if k.startswith("network.trigger."):
            if not (_finite(v) and v >= 0):
                raise bad(f"{fld}.{k} is {v!r}, not a number >= 0", fld)
        elif k in ("network.delay", "network.loss"):
            if not (_finite(v) and 0 <= v and (k == "network.delay" or v < 1)):
                raise bad(f"{fld}.{k} is {v!r}, not a number in range", fld)
        elif k == "law":
            if not isinstance(v, str):
                raise bad(f"{fld}.law is {v!r}, not the name of a law family", fld)
        elif not (_finite(v) and v > 0) and not (k == "nussbaum" and isinstance(v, str)):
            raise bad(f"{fld}.{k} is {v!r}, not a positive number", fld)
    return p


def meta(rows: list[tuple], bad: Bad) -> dict[str, str]:
    """The meta table: every key of :data:`META_KEYS`, as text, each of its kind."""
    m: dict[str, str] = {}
    for k, v in rows:
        if isinstance(k, str) and k in META_KEYS:
            m[k] = _text(v, bad, f"meta.{k}", empty=False) or ""
    for k in META_KEYS:
        if k not in m:
            raise bad(f"meta.{k} is missing", f"meta.{k}")
    _text(m["spec"], bad, "meta.spec", line=True)
    try:
        samples, horizon = int(m["samples"]), float(m["horizon"])
    except ValueError:
        raise bad(f"meta.samples {m['samples'][:40]!r} and meta.horizon {m['horizon'][:40]!r} must be numbers",
                  "meta") from None
    _integer(samples, bad, "meta.samples", 0, MAX_ROWS)
    if not (math.isfinite(horizon) and 1e-6 <= horizon <= 1e4):
        raise bad(f"meta.horizon is {horizon!r}, not a horizon in 1e-06..10000 s", "meta.horizon")
    points = _json(m["points"], bad, "meta.points")
    if not isinstance(points, list) or not 1 <= len(points) <= MAX_POINT:
        raise bad(f"meta.points is not a list of 1..{MAX_POINT} design points", "meta.points")
    for i, p in enumerate(points):
        parameters(p, bad, f"meta.points[{i}]")
    if m["backend"] not in ("c", "casadi"):
        raise bad(f"meta.backend is {m['backend'][:40]!r}, not c or casadi", "meta.backend")
    return m


def designs(rows: list[tuple], bad: Bad) -> dict[int, tuple[dict[str, Any], str, str | None]]:
    """point -> (parameters, spec text, error)."""
    out: dict[int, tuple[dict[str, Any], str, str | None]] = {}
    for point, params, spec, err in rows:
        p = _integer(point, bad, "designs.point", 0, MAX_POINT - 1)
        fld = f"designs (point {p})"
        out[p] = (parameters(_json(params, bad, f"{fld}.params"), bad, f"{fld}.params"),
                  _text(spec, bad, f"{fld}.spec", empty=False) or "", _text(err, bad, f"{fld}.error"))
    return out


def sample_id(point: Any, j: Any, bad: Bad) -> tuple[int, int]:
    return (_integer(point, bad, "samples.point", 0, MAX_POINT - 1), _integer(j, bad, "samples.j", 0, MAX_INDEX))


def _vectors(v: Any, bad: Bad, fld: str) -> list[list[float]]:
    if not (isinstance(v, list) and v and all(isinstance(a, list) and a and all(_finite(x) for x in a) for a in v)):
        raise bad(f"{fld} is not a list of lists of finite numbers", fld)
    return v


def sample_params(p: Any, bad: Bad, fld: str) -> dict[str, Any]:
    """A sample's draw (:meth:`synth.campaign.draws.Draw.as_dict`)."""
    if not isinstance(p, dict) or set(p) - {"network"} != PARAM_KEYS:
        raise bad(f"{fld} does not hold exactly the keys {', '.join(sorted(PARAM_KEYS))} (and network)", fld)
    if "network" in p:
        net = p["network"]
        if not isinstance(net, dict) or set(net) - {"trigger"} != NETWORK_KEYS:
            raise bad(f"{fld}.network does not hold exactly the keys {', '.join(sorted(NETWORK_KEYS))} "
                      "(and trigger)", f"{fld}.network")
        trig = net.get("trigger", {})
        if not (isinstance(trig, dict) and set(trig) <= TRIGGER_KEYS and all(_finite(v) and v >= 0
                                                                            for v in trig.values())):
            raise bad(f"{fld}.network.trigger is not a mapping of {', '.join(sorted(TRIGGER_KEYS))} to numbers "
                      ">= 0", f"{fld}.network.trigger")
        for k in ("delay", "loss", "period"):
            v = net[k]
            if v is not None and not (_finite(v) and v >= 0 and (k != "loss" or v < 1) and (k != "period" or v > 0)):
                raise bad(f"{fld}.network.{k} is {v!r}, not a number in range or null", f"{fld}.network.{k}")
        _integer(net["seed"], bad, f"{fld}.network.seed", 0, 2**63 - 1)
    _text(p["case"], bad, f"{fld}.case", empty=False, line=True)
    n = len(_vectors(p["theta"], bad, f"{fld}.theta"))
    for k in ("x0", "yhat0"):
        if len(_vectors(p[k], bad, f"{fld}.{k}")) != n:
            raise bad(f"{fld}.{k} has another number of agents than theta", f"{fld}.{k}")
    g = p["g"]
    if not (isinstance(g, list) and len(g) == n and all(isinstance(s, str) and len(s) <= 10_000 for s in g)):
        raise bad(f"{fld}.g is not a list of one expression string per agent", f"{fld}.g")
    for s in g:
        _text(s, bad, f"{fld}.g", empty=False, line=True)
    ts = p["sample_period"]
    if ts is not None and not (_finite(ts) and ts > 0):
        raise bad(f"{fld}.sample_period is {ts!r}, not a positive number or null", f"{fld}.sample_period")
    if not (_finite(p["noise_sigma"]) and p["noise_sigma"] >= 0):
        raise bad(f"{fld}.noise_sigma is {p['noise_sigma']!r}, not a number >= 0", f"{fld}.noise_sigma")
    _integer(p["noise_seed"], bad, f"{fld}.noise_seed", 0, 2**64 - 1)
    return p


def row(r: dict[str, Any], bad: Bad) -> SampleRow:
    """One samples row (a dict of column -> value) as a checked :class:`SampleRow`."""
    fld = f"samples (row {r['rowid']})"
    point, j = sample_id(r["point"], r["j"], bad)
    held = _integer(r["held"], bad, f"{fld}.held", 0, 1)
    return SampleRow(
        point=point, j=j, seed=_integer(r["seed"], bad, f"{fld}.seed", 0, 2**64 - 1),
        params=sample_params(_json(r["params"], bad, f"{fld}.params"), bad, f"{fld}.params"),
        held=bool(held),
        failure_kind=_text(r["failure_kind"], bad, f"{fld}.failure_kind", line=True),
        failure_agent=_text(r["failure_agent"], bad, f"{fld}.failure_agent", line=True),
        failure_time=None if r["failure_time"] is None else _real(r["failure_time"], bad, f"{fld}.failure_time"),
        failure_signal=_text(r["failure_signal"], bad, f"{fld}.failure_signal", line=True),
        message=_text(r["message"], bad, f"{fld}.message"),
        ratios={k: _real(r[k], bad, f"{fld}.{k}", inf=True) for k in RATIOS},
        worst_agent=_text(r["worst_agent"], bad, f"{fld}.worst_agent", line=True),
        agents={k: _text(r[f"{k}_agent"], bad, f"{fld}.{k}_agent", line=True) for k in RATIOS},
        peak_u=_real(r["peak_u"], bad, f"{fld}.peak_u", inf=True),
        peak_u_command=_real(r["peak_u_command"], bad, f"{fld}.peak_u_command", inf=True),
        u_saturated_fraction=_fraction(r["u_saturated_fraction"], bad, f"{fld}.u_saturated_fraction"),
        peak_chi=_real(r["peak_chi"], bad, f"{fld}.peak_chi", inf=True),
        packet_fraction=_fraction(r["packet_fraction"], bad, f"{fld}.packet_fraction"),
        min_interval=_real(r["min_interval"], bad, f"{fld}.min_interval"),
        wall_time=_real(r["wall_time"], bad, f"{fld}.wall_time", empty=False))


# ----------------------------------------------------------------------------- trajectory blobs

TRAJECTORY = ("t", "e", "beta", "eps", "beta2", "zbar", "rho", "u", "chi")
_PER_TIME = ("t", "beta", "beta2", "rho")           # one value per time; the others one per agent too
MAX_BLOB = 16 << 20            # bytes of one stored trajectory (a real one is a few hundred kB at most)
MAX_MEMBER = 8 << 20           # bytes one array may expand to
MAX_EXPANDED = 32 << 20        # bytes all of them may expand to


def _npy(data: bytes, bad: Bad, fld: str) -> np.ndarray:
    """One .npy of float64 whose header agrees with its length (no pickle, no object dtype)."""
    bio = io.BytesIO(data)
    version = npformat.read_magic(bio)
    if version == (1, 0):
        shape, fortran, dtype = npformat.read_array_header_1_0(bio)
    elif version == (2, 0):
        shape, fortran, dtype = npformat.read_array_header_2_0(bio)
    else:
        raise bad(f"{fld} is an .npy of version {version}", fld)
    if dtype != np.dtype("<f8") or len(shape) not in (1, 2):
        raise bad(f"{fld} holds {dtype} of shape {shape}, not a float64 vector or matrix", fld)
    count = math.prod(shape)
    if count * 8 != len(data) - bio.tell():
        raise bad(f"{fld} declares {count} values but holds {len(data) - bio.tell()} bytes", fld)
    return np.frombuffer(data, dtype=dtype, count=count, offset=bio.tell()).reshape(shape, order="F" if fortran
                                                                                     else "C")


def trajectory(blob: bytes, bad: Bad, fld: str = "samples.trajectory") -> dict[str, np.ndarray]:
    """A stored trajectory (an .npz of :data:`TRAJECTORY`), read with every size capped.

    A blob is a zip archive; its members are checked for their names and declared sizes before
    any is expanded, each is read with a cap, and never unpickled."""
    if len(blob) > MAX_BLOB:
        raise bad(f"{fld} is {len(blob)} bytes, more than {MAX_BLOB}", fld)
    try:
        with zipfile.ZipFile(io.BytesIO(blob)) as zf:
            infos = zf.infolist()
            names = sorted(i.filename for i in infos)
            if names != sorted(f"{k}.npy" for k in TRAJECTORY):
                raise bad(f"{fld} holds {', '.join(names[:12]) or 'nothing'}, not the arrays "
                          f"{', '.join(TRAJECTORY)}", fld)
            if any(i.file_size > MAX_MEMBER for i in infos) or sum(i.file_size for i in infos) > MAX_EXPANDED:
                raise bad(f"{fld} expands past {MAX_EXPANDED} bytes", fld)
            arrays = {}
            for i in infos:
                with zf.open(i) as fh:
                    data = fh.read(MAX_MEMBER + 1)
                if len(data) > MAX_MEMBER:
                    raise bad(f"{fld} expands past {MAX_MEMBER} bytes", fld)
                arrays[i.filename[:-4]] = _npy(data, bad, f"{fld}.{i.filename}")
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, ValueError, EOFError, OSError,
            NotImplementedError, RuntimeError) as exc:
        if isinstance(exc, SpecError):
            raise
        raise bad(f"{fld} is not a readable .npz ({type(exc).__name__})", fld) from None
    n = len(arrays["t"])
    shapes_ok = arrays["t"].ndim == 1 and n >= 1 and all(
        arrays[k].shape == (n,) if k in _PER_TIME else (arrays[k].ndim == 2 and arrays[k].shape[0] == n
                                                        and arrays[k].shape[1] >= 1)
        for k in TRAJECTORY) and len({arrays[k].shape for k in TRAJECTORY if k not in _PER_TIME}) == 1
    if not shapes_ok:
        raise bad(f"{fld}'s arrays do not share one time axis (t has {n} rows)", fld)
    return arrays
