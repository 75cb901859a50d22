"""The campaign's results: one SQLite row per sample, written as each sample finishes.

SQLite in WAL mode commits each row atomically, so a campaign killed at any moment (SIGKILL
included) leaves every finished sample stored and no half-written row; ``--resume`` runs the
missing ones. The primary key is the sample id (point, j), so a sample is never recorded twice.
A ``meta`` table holds the campaign file and the spec digest: a resume with another study is
refused rather than mixed into the table.
"""

from __future__ import annotations

import json
import sqlite3
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from synth.errors import OutputError

DB_NAME = "campaign.sqlite"
RATIOS = ("zbar_over_rho", "delta_over_beta1", "eps_over_beta2", "e_over_beta")

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS designs (point INTEGER PRIMARY KEY, params TEXT NOT NULL, spec TEXT NOT NULL,
                                    error TEXT);
CREATE TABLE IF NOT EXISTS samples (
    point INTEGER NOT NULL, j INTEGER NOT NULL, seed INTEGER NOT NULL, params TEXT NOT NULL,
    held INTEGER NOT NULL, failure_kind TEXT, failure_agent TEXT, failure_time REAL, failure_signal TEXT,
    message TEXT,
    zbar_over_rho REAL, delta_over_beta1 REAL, eps_over_beta2 REAL, e_over_beta REAL,
    worst_agent TEXT, peak_u REAL, peak_chi REAL, wall_time REAL NOT NULL, trajectory BLOB,
    PRIMARY KEY (point, j));
"""


@dataclass(frozen=True)
class SampleRow:
    """One sample's outcome, as stored."""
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

    def outcome(self) -> tuple:
        """Everything but the wall time: what must not depend on where the sample ran."""
        return (self.point, self.j, self.seed, json.dumps(self.params, sort_keys=True), self.held,
                self.failure_kind, self.failure_agent, self.failure_time, self.failure_signal,
                tuple(self.ratios[k] for k in RATIOS), self.worst_agent, self.peak_u, self.peak_chi)


class Store:
    """The SQLite file of one campaign folder."""

    def __init__(self, folder: Path) -> None:
        self.path = Path(folder) / DB_NAME
        try:
            self.db = sqlite3.connect(self.path, isolation_level=None)
            self.db.execute("PRAGMA journal_mode=WAL")
            self.db.execute("PRAGMA synchronous=NORMAL")
            self.db.executescript(_SCHEMA)
        except sqlite3.Error as exc:
            raise OutputError(f"cannot open the campaign store {self.path}: {exc}") from None

    def close(self) -> None:
        self.db.close()

    def meta(self) -> dict[str, str]:
        return dict(self.db.execute("SELECT key, value FROM meta"))

    def set_meta(self, values: dict[str, str]) -> None:
        with self.db:
            self.db.execute("BEGIN")
            self.db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?)", sorted(values.items()))

    def add_design(self, point: int, params: dict[str, Any], spec: str, error: str | None) -> None:
        self.db.execute("INSERT OR REPLACE INTO designs VALUES (?, ?, ?, ?)",
                        (point, json.dumps(params, sort_keys=True), spec, error))

    def designs(self) -> dict[int, tuple[dict[str, Any], str, str | None]]:
        return {p: (json.loads(par), spec, err)
                for p, par, spec, err in self.db.execute("SELECT * FROM designs ORDER BY point")}

    def done(self) -> set[tuple[int, int]]:
        return {(p, j) for p, j in self.db.execute("SELECT point, j FROM samples")}

    def add(self, row: SampleRow) -> bool:
        """Store one row; False (and nothing written) when that sample is already stored."""
        cur = self.db.execute(
            "INSERT OR IGNORE INTO samples VALUES (?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?,?)",
            (row.point, row.j, row.seed, json.dumps(row.params, sort_keys=True), int(row.held),
             row.failure_kind, row.failure_agent, row.failure_time, row.failure_signal, row.message,
             *(row.ratios[k] for k in RATIOS), row.worst_agent, row.peak_u, row.peak_chi, row.wall_time,
             row.trajectory))
        return cur.rowcount == 1

    def rows(self, trajectories: bool = False) -> Iterator[SampleRow]:
        for r in self.db.execute("SELECT * FROM samples ORDER BY point, j"):
            yield SampleRow(point=r[0], j=r[1], seed=r[2], params=json.loads(r[3]), held=bool(r[4]),
                            failure_kind=r[5], failure_agent=r[6], failure_time=r[7], failure_signal=r[8],
                            message=r[9], ratios=dict(zip(RATIOS, r[10:14])), worst_agent=r[14],
                            peak_u=r[15], peak_chi=r[16], wall_time=r[17],
                            trajectory=r[18] if trajectories else None)

    def trajectory(self, point: int, j: int) -> bytes | None:
        r = self.db.execute("SELECT trajectory FROM samples WHERE point = ? AND j = ?", (point, j)).fetchone()
        return r[0] if r else None
