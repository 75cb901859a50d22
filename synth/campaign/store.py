"""The campaign's results: one SQLite row per sample, written as each sample finishes.

SQLite in WAL mode commits each row atomically, so a campaign killed at any moment (SIGKILL
included) leaves every finished sample stored and no half-written row; ``--resume`` runs the
missing ones. The primary key is the sample id (point, j), so a sample is never recorded twice.
A ``meta`` table holds the store's format, the campaign file and the spec digest: a resume with
another study is refused rather than mixed into the table.

A store is input, as a spec is (a folder may come from anyone): it is opened only when
``campaign.sqlite`` is a regular file, not a link (nor are its ``-wal`` and ``-shm`` files),
its tables are exactly this format's, and every value read is checked for its type and range
(:mod:`synth.campaign.stored`) before the report uses it. An existing store is never altered
by opening it, and a new one is created with ``O_EXCL | O_NOFOLLOW`` before SQLite sees it.
"""

from __future__ import annotations

import json
import os
import sqlite3
import urllib.parse
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from synth.campaign import stored
from synth.campaign.files import create_empty, member
from synth.campaign.stored import RATIOS, SampleRow
from synth.errors import OutputError, SpecError

DB_NAME = "campaign.sqlite"
# 4: the packet columns packet_fraction and min_interval (event-triggered sending); 3: the actuator
# columns peak_u_command and u_saturated_fraction; 2: the agent of each signal's worst ratio (1
# kept one per sample)
FORMAT = "synth campaign store 4"
AGENTS = tuple(f"{k}_agent" for k in RATIOS)

_TABLES: dict[str, tuple[tuple[str, str], ...]] = {
    "meta": (("key", "TEXT"), ("value", "TEXT")),
    "designs": (("point", "INTEGER"), ("params", "TEXT"), ("spec", "TEXT"), ("error", "TEXT")),
    "samples": (("point", "INTEGER"), ("j", "INTEGER"), ("seed", "INTEGER"), ("params", "TEXT"),
                ("held", "INTEGER"), ("failure_kind", "TEXT"), ("failure_agent", "TEXT"),
                ("failure_time", "REAL"), ("failure_signal", "TEXT"), ("message", "TEXT"),
                *((k, "REAL") for k in RATIOS), ("worst_agent", "TEXT"), *((a, "TEXT") for a in AGENTS),
                ("peak_u", "REAL"), ("peak_u_command", "REAL"), ("u_saturated_fraction", "REAL"),
                ("peak_chi", "REAL"), ("wall_time", "REAL"), ("trajectory", "BLOB"),
                ("packet_fraction", "REAL"), ("min_interval", "REAL")),
}
_COLUMNS = [c for c, _ in _TABLES["samples"]]
_READ = [c for c in _COLUMNS if c != "trajectory"]      # a row's columns as read (the blob on its own)
_ROW_COLUMNS = ", ".join(_READ)

_SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE designs (point INTEGER PRIMARY KEY, params TEXT NOT NULL, spec TEXT NOT NULL, error TEXT);
CREATE TABLE samples (
    point INTEGER NOT NULL, j INTEGER NOT NULL, seed INTEGER NOT NULL, params TEXT NOT NULL,
    held INTEGER NOT NULL, failure_kind TEXT, failure_agent TEXT, failure_time REAL, failure_signal TEXT,
    message TEXT,
    zbar_over_rho REAL, delta_over_beta1 REAL, eps_over_beta2 REAL, e_over_beta REAL,
    worst_agent TEXT, zbar_over_rho_agent TEXT, delta_over_beta1_agent TEXT, eps_over_beta2_agent TEXT,
    e_over_beta_agent TEXT, peak_u REAL, peak_u_command REAL, u_saturated_fraction REAL, peak_chi REAL,
    wall_time REAL NOT NULL, trajectory BLOB, packet_fraction REAL, min_interval REAL,
    PRIMARY KEY (point, j));
"""


def _connect(path: Path) -> sqlite3.Connection:
    # mode=rw: SQLite never creates the file (create_empty made a new one, with O_EXCL).
    uri = "file:" + urllib.parse.quote(str(path.absolute())) + "?mode=rw"
    return sqlite3.connect(uri, uri=True, isolation_level=None)


class Store:
    """The SQLite file of one campaign folder.

    ``Store(folder)`` opens an existing store and checks it; :meth:`create` makes a new one.
    """

    def __init__(self, folder: Path, *, _new: tuple[dict[str, str], list[tuple[int, dict[str, Any], str]]] | None
                 = None) -> None:
        folder = Path(folder)
        self.path = member(folder, DB_NAME)
        for side in ("-wal", "-shm", "-journal"):
            member(folder, DB_NAME + side)          # SQLite would follow a link there too
        if _new is None and not os.path.lexists(self.path):
            raise OutputError(f"{folder} holds no campaign ({DB_NAME} is missing)")
        if _new is not None:
            create_empty(self.path)
        before = os.lstat(self.path)
        try:
            self.db = _connect(self.path)
        except sqlite3.Error as exc:
            raise OutputError(f"cannot open the campaign store {self.path}: {exc}") from None
        try:
            if _new is not None:
                self._initialize(*_new)
            else:
                self._check_schema()
            self.db.execute("PRAGMA synchronous=NORMAL")
            after = os.lstat(self.path)
            if (after.st_dev, after.st_ino) != (before.st_dev, before.st_ino):
                raise OutputError(f"{self.path} was replaced while it was opened; open it again")
        except sqlite3.Error as exc:
            self.db.close()
            raise self._bad(f"it is not a campaign store ({exc})") from None
        except BaseException:
            self.db.close()
            raise

    @classmethod
    def create(cls, folder: Path, meta: dict[str, str], designs: list[tuple[int, dict[str, Any], str]]) -> Store:
        """A new store in ``folder`` (which must not hold one) with its meta and design points."""
        return cls(folder, _new=(meta, designs))

    def _initialize(self, meta: dict[str, str], designs: list[tuple[int, dict[str, Any], str]]) -> None:
        # One transaction: a store with tables has its format, meta and designs (a kill leaves
        # an empty file at most, never a store half set up).
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("BEGIN")
        for stmt in _SCHEMA.split(";"):
            if stmt.strip():
                self.db.execute(stmt)
        self.db.executemany("INSERT INTO meta VALUES (?, ?)", sorted({**meta, "format": FORMAT}.items()))
        self.db.executemany("INSERT INTO designs VALUES (?, ?, ?, NULL)",
                            [(p, json.dumps(params, sort_keys=True), spec) for p, params, spec in designs])
        self.db.execute("COMMIT")

    def _bad(self, message: str, fld: str | None = None) -> SpecError:
        if fld and message.startswith(f"{fld} "):      # the field is named once, in the prefix
            message = message[len(fld) + 1:]
        return SpecError(f"{message}; this is not a campaign store synth can read (run the campaign again "
                         "into another --out)", path=str(self.path), field=fld)

    def _check_schema(self) -> None:
        tables = {n for (n,) in self.db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if tables != set(_TABLES):
            raise self._bad(f"its tables are {', '.join(sorted(tables)) or 'none'}, not "
                            f"{', '.join(sorted(_TABLES))}")
        # A trigger runs on every row a resume inserts (it could rewrite `held` of the others); a
        # view or an index of its own is no part of the format either. SQLite's automatic
        # indexes of the primary keys are.
        extra = [f"{k} {n}" for k, n in self.db.execute("SELECT type, name FROM sqlite_master WHERE type != 'table'")
                 if not (k == "index" and n.startswith("sqlite_autoindex_"))]
        if extra:
            raise self._bad(f"it holds {', '.join(sorted(extra))}, which synth never writes")
        for t, cols in _TABLES.items():
            got = tuple((r[1], r[2].upper()) for r in self.db.execute(f"PRAGMA table_info({t})"))
            if got != cols:
                names = {c for c, _ in got}
                old = t == "samples" and "worst_agent" in names and AGENTS[0] not in names
                v2 = t == "samples" and AGENTS[0] in names and "peak_u_command" not in names
                v3 = t == "samples" and "peak_u_command" in names and "packet_fraction" not in names
                raise self._bad("it was written by an older synth (one agent per sample, not per signal)" if old
                                else "it was written by an older synth (without the actuator columns "
                                "peak_u_command and u_saturated_fraction)" if v2
                                else "it was written by an older synth (format 3, without the packet columns "
                                "packet_fraction and min_interval)" if v3
                                else f"its table {t} has other columns", t)
        fmt = self.db.execute("SELECT value FROM meta WHERE key = 'format'").fetchone()
        if fmt is None or fmt[0] != FORMAT:
            raise self._bad(f"its format is {fmt[0] if fmt else 'not given'!r}, not {FORMAT!r}", "meta.format")

    def close(self) -> None:
        self.db.close()

    def _query(self, sql: str, args: tuple = ()) -> list[tuple]:
        try:
            return self.db.execute(sql, args).fetchall()
        except sqlite3.Error as exc:
            raise self._bad(f"it cannot be read ({exc})") from None

    def meta(self) -> dict[str, str]:
        """The meta table as text, checked (:func:`synth.campaign.stored.meta`)."""
        return stored.meta(self._query("SELECT key, value FROM meta"), self._bad)

    def designs(self) -> dict[int, tuple[dict[str, Any], str, str | None]]:
        """point -> (parameters, spec text, error), each checked for its type."""
        stored.check_lengths(self._query, "designs", ("params", "spec", "error"), self._bad)
        return stored.designs(self._query("SELECT point, params, spec, error FROM designs ORDER BY point"),
                              self._bad)

    def count(self) -> int:
        return int(self._query("SELECT COUNT(*) FROM samples")[0][0])

    def done(self) -> set[tuple[int, int]]:
        return {stored.sample_id(p, j, self._bad) for p, j in self._query("SELECT point, j FROM samples")}

    def add(self, row: SampleRow) -> bool:
        """Store one row; False (and nothing written) when that sample is already stored."""
        values = (row.point, row.j, row.seed, json.dumps(row.params, sort_keys=True), int(row.held),
                  row.failure_kind, row.failure_agent, row.failure_time, row.failure_signal, row.message,
                  *(row.ratios[k] for k in RATIOS), row.worst_agent, *(row.agent_of(k) for k in RATIOS),
                  row.peak_u, row.peak_u_command, row.u_saturated_fraction, row.peak_chi, row.wall_time,
                  row.trajectory, row.packet_fraction, row.min_interval)
        cur = self.db.execute(f"INSERT OR IGNORE INTO samples ({', '.join(_COLUMNS)}) "
                              f"VALUES ({', '.join('?' * len(_COLUMNS))})", values)
        return cur.rowcount == 1

    def rows(self, limit: int | None = None) -> Iterator[SampleRow]:
        """Every stored row, checked (:func:`synth.campaign.stored.row`), by sample id; at most
        ``limit`` of them (more is refused: a store holds what its study asked for)."""
        if limit is not None and self.count() > limit:
            raise self._bad(f"it holds more than the {limit} samples its study has", "samples")
        stored.check_lengths(self._query, "samples", ("params", "failure_kind", "failure_agent", "failure_signal",
                                                      "message", "worst_agent", *AGENTS), self._bad)
        try:
            cur = self.db.execute(f"SELECT rowid, {_ROW_COLUMNS} FROM samples ORDER BY point, j")
            for r in cur:
                yield stored.row(dict(zip(["rowid", *_READ], r, strict=True)), self._bad)
        except sqlite3.Error as exc:
            raise self._bad(f"it cannot be read ({exc})") from None

    def trajectory(self, point: int, j: int, cap: int) -> bytes | None:
        """The stored trajectory blob of one sample (None: none kept); refused past ``cap`` bytes."""
        r = self._query("SELECT typeof(trajectory), length(trajectory) FROM samples WHERE point = ? AND j = ?",
                        (point, j))
        if not r or r[0][0] == "null":
            return None
        if r[0][0] != "blob" or r[0][1] > cap:
            raise self._bad(f"the trajectory of sample {j} of point {point} is {r[0][0]} of {r[0][1]} bytes, "
                            f"not a blob of at most {cap}", "samples.trajectory")
        return bytes(self._query("SELECT trajectory FROM samples WHERE point = ? AND j = ?", (point, j))[0][0])
