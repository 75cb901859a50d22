"""A run's record as an MCAP file: one channel per agent and signal, JSON messages under a JSON
Schema (the well-known ``json`` / ``jsonschema`` encodings), stamped in simulated time.

Foxglove and PlotJuggler open the file as it is. Foxglove's JSON Schema reader takes one type per
field (``number``, ``integer``, ``boolean``) under an object root, so a value that is not finite
(a failed run's NaN, an overflow) is left out of its message rather than written as ``null``: the
message still validates against its schema, and a plot shows a gap there.

Every message carries its sample's time ``t`` in seconds (the exact float of the record) besides
the log and publish times in integer nanoseconds, and its row of the record as its sequence
number, so that a reader gets the record back bit for bit (:func:`read_mcap`).

The file is a pure function of its signals: messages in (time, signal, row) order, no wall-clock
time in it, the same bytes for the same run (same synth and mcap versions).

Entry points: :func:`record_signals` turns a record of arrays (``t`` and per-agent ``(T, N)`` or
``(T, N, k)`` arrays, as the NPZ of ``synth simulate`` holds) into :class:`Signal` s, and
:func:`write_mcap` writes any list of signals (each with its own times). A command with its own
record (deploy-test, fmu-test) builds its signals and calls :func:`write_mcap` into its staging
folder.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from synth.errors import SynthError

MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"
PROFILE = ""                    # no ROS profile: JSON messages
# One zstd chunk per this many bytes of messages (the mcap package's default is 1 MiB).
CHUNK_SIZE = 1 << 20


class McapMissing(SynthError, ImportError):
    """``--mcap`` without the mcap package."""


def require_mcap(option: str = "--mcap") -> None:
    """Refuse in one line when the optional ``mcap`` package is not installed (before any work)."""
    try:
        import mcap.writer  # noqa: F401
    except ImportError as exc:
        raise McapMissing(f"{option} needs the Python package mcap: pip install 'synth[mcap]' "
                          "(or pip install 'mcap>=1.2,<2')") from exc


@dataclass(frozen=True)
class Signal:
    """One channel: ``topic`` (``/agent1/x``), the message fields and their values over ``t``.

    ``values`` is (T, len(fields)); its dtype says the JSON type of every field (float: number,
    integer: integer, bool: boolean). ``schema`` names the channel's schema (shared by channels
    with the same fields and types)."""
    topic: str
    schema: str
    fields: tuple[str, ...]
    t: np.ndarray
    values: np.ndarray


def _kind(values: np.ndarray) -> str:
    if values.dtype == np.bool_:
        return "boolean"
    if np.issubdtype(values.dtype, np.integer):
        return "integer"
    return "number"


def signal(topic: str, name: str, t: np.ndarray, values: np.ndarray,
           fields: Sequence[str] | None = None) -> Signal:
    """A :class:`Signal` of ``values`` (T,) or (T, k) over ``t``; fields ``name`` or
    ``name1 .. namek`` unless given."""
    v = np.asarray(values)
    v = v.reshape(len(v), -1)
    names = tuple(fields) if fields is not None else ((name,) if v.shape[1] == 1 and np.ndim(values) == 1
                                                      else tuple(f"{name}{k + 1}" for k in range(v.shape[1])))
    if len(names) != v.shape[1] or len(np.asarray(t)) != len(v):
        raise ValueError(f"signal {topic}: {len(names)} fields and {len(np.asarray(t))} times for values "
                         f"of shape {v.shape}")
    return Signal(topic=topic, schema=f"synth.{name}", fields=names, t=np.asarray(t, dtype=float), values=v)


def record_signals(agents: Sequence[str], arrays: Mapping[str, np.ndarray], *,
                   skip: Sequence[str] = ("t", "agents")) -> list[Signal]:
    """The signals of a record: ``arrays["t"]`` (T,) and, in ``arrays``' order, each array of T rows:
    (T,) a common channel ``/<key>``; (T, N) a channel ``/<agent>/<key>`` per agent; (T, N, k) one
    per agent with fields ``<key>1 .. <key>k``, less the components that are NaN at every row (the
    padding of an agent with fewer parameters than the widest, as the CSV leaves it out)."""
    t = np.asarray(arrays["t"], dtype=float)
    N = len(agents)
    out = []
    for key, a in arrays.items():
        a = np.asarray(a)
        if key in skip or a.ndim == 0 or len(a) != len(t):
            continue
        if a.ndim == 1:
            out.append(signal(f"/{key}", key, t, a))
        elif a.shape[1] == N:
            for i, nm in enumerate(agents):
                v = a[:, i]
                if v.ndim == 2:
                    keep = [k for k in range(v.shape[1]) if v.dtype.kind != "f" or not np.all(np.isnan(v[:, k]))]
                    out.append(signal(f"/{nm}/{key}", key, t, v[:, keep], [f"{key}{k + 1}" for k in keep]))
                else:
                    out.append(signal(f"/{nm}/{key}", key, t, v))
    return out


def _schema(s: Signal) -> bytes:
    kind = _kind(s.values)
    props = {"t": {"type": "number", "description": "simulated time (s)"},
             **{f: {"type": kind} for f in s.fields}}
    # A non-finite value is left out of its message: only t is required of a number channel.
    required = ["t"] + (list(s.fields) if kind != "number" else [])
    return json.dumps({"title": s.schema, "type": "object", "properties": props, "required": required},
                      sort_keys=False, separators=(",", ":")).encode()


def _encoder(s: Signal):
    """``row -> the message's JSON bytes`` for row k of ``s`` (``{"t":0.5,"x1":...}``), made as
    each message is written (a record's text at once would be several times its arrays' size);
    non-finite numbers are left out."""
    keys = [json.dumps(f) + ":" for f in s.fields]
    kind = _kind(s.values)
    t, values = s.t, s.values

    def cells(row: list) -> list[str]:
        if kind == "boolean":
            return [k + ("true" if v else "false") for k, v in zip(keys, row)]
        if kind == "integer":
            return [k + str(int(v)) for k, v in zip(keys, row)]
        return [k + repr(float(v)) for k, v in zip(keys, row) if math.isfinite(v)]

    return lambda k: ("{" + ",".join(['"t":' + repr(float(t[k])), *cells(values[k].tolist())]) + "}").encode()


def _nanoseconds(t: np.ndarray) -> np.ndarray:
    if len(t) and not (np.all(np.isfinite(t)) and t.min() >= 0):
        raise ValueError("an MCAP record's times must be finite and not negative")
    return np.round(t * 1e9).astype(np.int64)


def write_mcap(path: str | Path, signals: Sequence[Signal], *, metadata: Mapping[str, str] | None = None) -> Path:
    """Write ``signals`` into the MCAP file ``path`` (a file in a staging folder: the caller makes
    it atomic); returns ``path``. ``metadata`` is one ``synth`` metadata record (strings)."""
    from mcap.writer import CompressionType, Writer
    path = Path(path)
    ns = [_nanoseconds(s.t) for s in signals]
    # Every message in time order; ties by signal, then row (a sort of the integer keys: stable).
    if signals:
        keys = np.concatenate(ns)
        sig = np.concatenate([np.full(len(n), j, dtype=np.int64) for j, n in enumerate(ns)])
        row = np.concatenate([np.arange(len(n), dtype=np.int64) for n in ns])
        order = np.lexsort((row, sig, keys))
        sig_o, row_o, ns_o = sig[order].tolist(), row[order].tolist(), keys[order].tolist()
    else:
        sig_o = row_o = ns_o = []
    encode = [_encoder(s) for s in signals]
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        w.start(profile=PROFILE, library="synth (python mcap)")
        schema_ids: dict[bytes, int] = {}
        channels = []
        for s in signals:
            data = _schema(s)
            if data not in schema_ids:
                schema_ids[data] = w.register_schema(name=s.schema, encoding=SCHEMA_ENCODING, data=data)
            channels.append(w.register_channel(topic=s.topic, message_encoding=MESSAGE_ENCODING,
                                               schema_id=schema_ids[data]))
        for j, k, stamp in zip(sig_o, row_o, ns_o):
            w.add_message(channels[j], log_time=stamp, data=encode[j](k), publish_time=stamp, sequence=k)
        if metadata:
            w.add_metadata("synth", {str(a): str(b) for a, b in metadata.items()})
        w.finish()
    return path


def read_mcap(path: str | Path) -> dict[str, tuple[np.ndarray, dict[str, np.ndarray]]]:
    """Every channel of an MCAP file that :func:`write_mcap` wrote: topic -> (t, {field: values}),
    rows in sequence order, a field left out of a message read as NaN."""
    from mcap.reader import make_reader
    raw: dict[str, list[tuple[int, dict]]] = {}
    fields: dict[str, list[str]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(log_time_order=False):
            if channel.topic not in fields:
                assert schema is not None
                fields[channel.topic] = [f for f in json.loads(schema.data)["properties"] if f != "t"]
            raw.setdefault(channel.topic, []).append((message.sequence, json.loads(message.data)))
    out = {}
    for topic, msgs in raw.items():
        msgs.sort(key=lambda m: m[0])
        t = np.array([m["t"] for _k, m in msgs], dtype=float)
        out[topic] = (t, {f: np.array([m.get(f, math.nan) for _k, m in msgs]) for f in fields[topic]})
    return out
