"""The SQLite database of one run directory: :class:`Store`, its schema and its transactions.

The schema, the crash-safety rules and the read API are documented in
:mod:`es_bench.protocols.store`. The module is a little over 500 lines because :class:`Store` is
one class: every write is a transaction guarded by the run's attempt number, and keeping them
side by side is what makes the crash-safety rules checkable by reading.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from es_bench.errors import ConfigError
from es_bench.protocols.store.records import (
    CurvePoint,
    FinalMetrics,
    RunRecord,
    SessionRecord,
    StaleAttemptError,
    ThresholdRecord,
)

SCHEMA_VERSION = 2
STORE_FILENAME = "store.sqlite"

#: Columns each schema version added, as ``(table, column, SQL type)``; a store of an older
#: version gets them (``ALTER TABLE ... ADD COLUMN``, NULL in existing rows) when it is first
#: written to, and reads as None for them until then.
_ADDED_COLUMNS: dict[int, tuple[tuple[str, str, str], ...]] = {
    2: (
        ("final", "cpu_wall_ratio", "REAL"),
        ("final", "load_average", "REAL"),
        ("thresholds", "prev_steps", "INTEGER"),
        ("thresholds", "trivial_return", "REAL"),
    ),
}

_FINAL_COLUMNS = (
    "run_id",
    "final_return_mean",
    "final_return_std",
    "timesteps",
    "seconds",
    "cpu_seconds",
    "wall_seconds",
    "pretrain_timesteps",
    "pretrain_seconds",
    "auc_steps",
    "auc_seconds",
    "n_evals",
    "stop_reason",
    "cpu_wall_ratio",
    "load_average",
)
_THRESHOLD_COLUMNS = (
    "run_id",
    "fraction",
    "threshold",
    "reached",
    "seconds",
    "steps",
    "cpu_seconds",
    "eval_index",
    "prev_steps",
    "trivial_return",
)

_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS sessions (
    session_id INTEGER PRIMARY KEY AUTOINCREMENT,
    started_at REAL NOT NULL,
    finished_at REAL,
    command TEXT NOT NULL,
    provenance TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS runs (
    run_id TEXT PRIMARY KEY,
    label TEXT NOT NULL,
    entry TEXT NOT NULL,
    algo TEXT NOT NULL,
    seed INTEGER NOT NULL,
    grid_index INTEGER NOT NULL,
    grid_point TEXT NOT NULL,
    pretrain_from TEXT,
    config TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('pending', 'running', 'finished', 'failed')),
    attempts INTEGER NOT NULL DEFAULT 0,
    session_id INTEGER,
    started_at REAL,
    finished_at REAL,
    error TEXT
);
CREATE TABLE IF NOT EXISTS curve (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    eval_index INTEGER NOT NULL,
    phase TEXT NOT NULL CHECK (phase IN ('pretrain', 'train')),
    timesteps INTEGER NOT NULL,
    seconds REAL NOT NULL,
    cpu_seconds REAL NOT NULL,
    wall_seconds REAL NOT NULL,
    return_mean REAL NOT NULL,
    return_std REAL NOT NULL,
    n_episodes INTEGER NOT NULL,
    length_mean REAL NOT NULL,
    returns TEXT NOT NULL,
    PRIMARY KEY (run_id, eval_index)
);
CREATE TABLE IF NOT EXISTS final (
    run_id TEXT PRIMARY KEY REFERENCES runs(run_id),
    final_return_mean REAL NOT NULL,
    final_return_std REAL NOT NULL,
    timesteps INTEGER NOT NULL,
    seconds REAL NOT NULL,
    cpu_seconds REAL NOT NULL,
    wall_seconds REAL NOT NULL,
    pretrain_timesteps INTEGER NOT NULL,
    pretrain_seconds REAL NOT NULL,
    auc_steps REAL NOT NULL,
    auc_seconds REAL NOT NULL,
    n_evals INTEGER NOT NULL,
    stop_reason TEXT NOT NULL,
    cpu_wall_ratio REAL,
    load_average REAL
);
CREATE TABLE IF NOT EXISTS thresholds (
    run_id TEXT NOT NULL REFERENCES runs(run_id),
    fraction REAL NOT NULL,
    threshold REAL NOT NULL,
    reached INTEGER NOT NULL,
    seconds REAL NOT NULL,
    steps INTEGER NOT NULL,
    cpu_seconds REAL NOT NULL,
    eval_index INTEGER,
    prev_steps INTEGER,
    trivial_return REAL,
    PRIMARY KEY (run_id, fraction)
);
"""


def remove_store(path: str | Path) -> None:
    """Delete a run directory's store (``--fresh``), with its WAL and shared-memory files."""
    p = store_path(path)
    for suffix in ("", "-wal", "-shm", "-journal"):
        Path(str(p) + suffix).unlink(missing_ok=True)


def store_path(path: str | Path) -> Path:
    """Return the SQLite file of a run directory (or ``path`` itself if it is the file)."""
    p = Path(path)
    if p.suffix in {".sqlite", ".db"}:
        return p
    return p / STORE_FILENAME


class Store:
    """Read and write access to a run directory's SQLite store.

    Each process (and thread) should open its own ``Store``; SQLite serialises the writers.

    Args:
        path: The run directory or its ``store.sqlite`` file.
        create: Create the database (and directory) if missing; otherwise a missing store
            raises ConfigError.
    """

    def __init__(self, path: str | Path, *, create: bool = False) -> None:
        self.path = store_path(path)
        if not self.path.exists():
            if not create:
                raise ConfigError(
                    f"{self.path.parent}: no results store ({STORE_FILENAME}) in this directory; "
                    "give the --out directory of an `es-bench run`"
                )
            self.path.parent.mkdir(parents=True, exist_ok=True)
        self._conn = sqlite3.connect(self.path, timeout=60.0, isolation_level=None)
        self._conn.execute("PRAGMA busy_timeout = 60000")
        self._conn.execute("PRAGMA journal_mode = WAL")
        self._conn.execute("PRAGMA synchronous = FULL")
        self._conn.execute("PRAGMA foreign_keys = ON")
        self.schema_version = SCHEMA_VERSION  # the schema as read from the file, set below
        if create:
            with self._tx():
                for statement in _SCHEMA.split(";"):
                    if statement.strip():
                        self._conn.execute(statement)
                self._conn.execute(
                    "INSERT OR IGNORE INTO meta(key, value) VALUES ('schema_version', ?)",
                    (str(SCHEMA_VERSION),),
                )
        version = self._meta("schema_version")
        if version is None:
            raise ConfigError(f"{self.path}: not an es_bench results store (no schema_version)")
        if not version.isdigit() or not 1 <= int(version) <= SCHEMA_VERSION:
            raise ConfigError(
                f"{self.path}: results store schema {version}, this es_bench reads 1 to "
                f"{SCHEMA_VERSION}; rerun with --fresh or use the matching es_bench version"
            )
        self.schema_version = int(version)
        if create:
            self._upgrade()

    def _upgrade(self) -> None:
        """Bring a store of an older schema to :data:`SCHEMA_VERSION` (added columns are NULL).

        Done on the first write, never by a reader: a store only read stays as it is on disk.
        """
        if self.schema_version >= SCHEMA_VERSION:
            return
        self._conn.execute("BEGIN IMMEDIATE")
        try:
            # read again inside the transaction: another writer may have upgraded it meanwhile
            current = int(self._meta("schema_version") or SCHEMA_VERSION)
            for version in range(current + 1, SCHEMA_VERSION + 1):
                for table, column, kind in _ADDED_COLUMNS.get(version, ()):
                    if column not in self._columns(table):
                        self._conn.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
            self._conn.execute(
                "UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),)
            )
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise
        self._conn.execute("COMMIT")
        self.schema_version = SCHEMA_VERSION

    def _columns(self, table: str) -> set[str]:
        """The column names of a table."""
        return {row[1] for row in self._conn.execute(f"PRAGMA table_info({table})").fetchall()}

    def _select(self, table: str, columns: Sequence[str]) -> str:
        """``SELECT`` of ``columns`` from ``table``, NULL for those an older schema lacks."""
        have = self._columns(table)
        return "SELECT " + ", ".join(c if c in have else f"NULL AS {c}" for c in columns) + f" FROM {table}"

    # ------------------------------------------------------------------ plumbing

    def close(self) -> None:
        """Close the connection."""
        self._conn.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """A write transaction (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on error).

        A store of an older schema is upgraded first (see :meth:`_upgrade`).
        """
        if self.schema_version < SCHEMA_VERSION:
            self._upgrade()
        self._conn.execute("BEGIN IMMEDIATE")
        try:
            yield self._conn
        except BaseException:
            self._conn.execute("ROLLBACK")
            raise
        self._conn.execute("COMMIT")

    def _meta(self, key: str) -> str | None:
        try:
            row = self._conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
        except sqlite3.OperationalError:
            return None
        return None if row is None else row[0]

    # ------------------------------------------------------------------ protocol / sessions

    def init_protocol(
        self,
        *,
        name: str,
        protocol_hash: str,
        yaml_text: str,
        resolved: dict[str, Any],
        source_path: str,
    ) -> None:
        """Record the protocol of this run directory, or check it is the same one.

        Raises:
            ConfigError: If the directory holds results of a different protocol.
        """
        with self._tx() as c:
            stored = c.execute("SELECT value FROM meta WHERE key='protocol_hash'").fetchone()
            if stored is not None and stored[0] != protocol_hash:
                old = self._meta("protocol_path") or "another protocol"
                raise ConfigError(
                    f"{self.path.parent}: holds results of a different protocol ({old}, or this "
                    "file before an edit); rerun with --fresh to discard them or pick another --out"
                )
            rows = {
                "protocol_name": name,
                "protocol_hash": protocol_hash,
                "protocol_yaml": yaml_text,
                "protocol_resolved": json.dumps(resolved, sort_keys=True),
                "protocol_path": source_path,
            }
            for key, value in rows.items():
                c.execute("INSERT OR REPLACE INTO meta(key, value) VALUES (?, ?)", (key, value))
            c.execute(
                "INSERT OR IGNORE INTO meta(key, value) VALUES ('created_at', ?)",
                (repr(time.time()),),
            )

    def begin_session(self, command: str, provenance: dict[str, Any]) -> int:
        """Record the start of an ``es-bench run`` invocation and return its id."""
        with self._tx() as c:
            cur = c.execute(
                "INSERT INTO sessions(started_at, command, provenance) VALUES (?, ?, ?)",
                (time.time(), command, json.dumps(provenance, sort_keys=True)),
            )
            return int(cur.lastrowid)

    def end_session(self, session_id: int) -> None:
        """Mark a session as ended normally."""
        with self._tx() as c:
            c.execute(
                "UPDATE sessions SET finished_at = ? WHERE session_id = ?",
                (time.time(), session_id),
            )

    # ------------------------------------------------------------------ runs (write side)

    def register_runs(self, runs: Iterable[RunRecord]) -> None:
        """Insert runs not yet in the store (existing rows, whatever their status, are kept)."""
        with self._tx() as c:
            c.executemany(
                "INSERT OR IGNORE INTO runs(run_id, label, entry, algo, seed, grid_index, "
                "grid_point, pretrain_from, config, status, attempts) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'pending', 0)",
                [
                    (
                        r.run_id,
                        r.label,
                        r.entry,
                        r.algo,
                        r.seed,
                        r.grid_index,
                        json.dumps(r.grid_point, sort_keys=True),
                        r.pretrain_from,
                        json.dumps(r.config, sort_keys=True),
                    )
                    for r in runs
                ],
            )

    def claim_run(self, run_id: str, session_id: int | None) -> int:
        """Start (or restart) a run: wipe its partial results and return the new attempt number.

        Raises:
            StaleAttemptError: If the run is already finished.
        """
        with self._tx() as c:
            row = c.execute("SELECT status, attempts FROM runs WHERE run_id = ?", (run_id,)).fetchone()
            if row is None:
                raise KeyError(f"unknown run {run_id!r}")
            if row[0] == "finished":
                raise StaleAttemptError(f"run {run_id} is already finished")
            attempt = int(row[1]) + 1
            for table in ("curve", "thresholds", "final"):
                c.execute(f"DELETE FROM {table} WHERE run_id = ?", (run_id,))
            c.execute(
                "UPDATE runs SET status='running', attempts=?, session_id=?, started_at=?, "
                "finished_at=NULL, error=NULL WHERE run_id=?",
                (attempt, session_id, time.time(), run_id),
            )
            return attempt

    def _check_attempt(self, c: sqlite3.Connection, run_id: str, attempt: int) -> None:
        row = c.execute("SELECT status, attempts FROM runs WHERE run_id = ?", (run_id,)).fetchone()
        if row is None or row[0] != "running" or int(row[1]) != attempt:
            raise StaleAttemptError(
                f"run {run_id} attempt {attempt} is no longer current (status {row and row[0]})"
            )

    def add_eval(self, run_id: str, attempt: int, point: CurvePoint) -> None:
        """Commit one evaluation of the current attempt of a run.

        Raises:
            StaleAttemptError: If ``attempt`` is not the run's current attempt.
        """
        with self._tx() as c:
            self._check_attempt(c, run_id, attempt)
            c.execute(
                "INSERT INTO curve(run_id, eval_index, phase, timesteps, seconds, cpu_seconds, "
                "wall_seconds, return_mean, return_std, n_episodes, length_mean, returns) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (
                    run_id,
                    point.eval_index,
                    point.phase,
                    int(point.timesteps),
                    float(point.seconds),
                    float(point.cpu_seconds),
                    float(point.wall_seconds),
                    float(point.return_mean),
                    float(point.return_std),
                    int(point.n_episodes),
                    float(point.length_mean),
                    json.dumps([float(x) for x in point.returns]),
                ),
            )

    def finish_run(
        self,
        run_id: str,
        attempt: int,
        final: FinalMetrics,
        thresholds: Sequence[ThresholdRecord],
    ) -> None:
        """Record a run's final metrics and thresholds and mark it finished, atomically.

        Raises:
            StaleAttemptError: If ``attempt`` is not the run's current attempt.
        """
        with self._tx() as c:
            self._check_attempt(c, run_id, attempt)
            c.execute(
                f"INSERT INTO final({', '.join(_FINAL_COLUMNS)}) "
                f"VALUES ({', '.join('?' for _ in _FINAL_COLUMNS)})",
                (
                    run_id,
                    final.final_return_mean,
                    final.final_return_std,
                    final.timesteps,
                    final.seconds,
                    final.cpu_seconds,
                    final.wall_seconds,
                    final.pretrain_timesteps,
                    final.pretrain_seconds,
                    final.auc_steps,
                    final.auc_seconds,
                    final.n_evals,
                    final.stop_reason,
                    _optional_float(final.cpu_wall_ratio),
                    _optional_float(final.load_average),
                ),
            )
            c.executemany(
                f"INSERT INTO thresholds({', '.join(_THRESHOLD_COLUMNS)}) "
                f"VALUES ({', '.join('?' for _ in _THRESHOLD_COLUMNS)})",
                [
                    (
                        run_id,
                        t.fraction,
                        t.threshold,
                        int(t.reached),
                        t.seconds,
                        t.steps,
                        t.cpu_seconds,
                        t.eval_index,
                        None if t.prev_steps is None else int(t.prev_steps),
                        _optional_float(t.trivial_return),
                    )
                    for t in thresholds
                ],
            )
            c.execute(
                "UPDATE runs SET status='finished', finished_at=? WHERE run_id=?",
                (time.time(), run_id),
            )

    def fail_run(self, run_id: str, attempt: int, error: str) -> None:
        """Mark the current attempt of a run as failed (it is retried by the next ``run``)."""
        with self._tx() as c:
            try:
                self._check_attempt(c, run_id, attempt)
            except StaleAttemptError:
                return
            c.execute(
                "UPDATE runs SET status='failed', finished_at=?, error=? WHERE run_id=?",
                (time.time(), error, run_id),
            )

    # ------------------------------------------------------------------ read API

    def protocol_name(self) -> str | None:
        """The protocol's ``name``."""
        return self._meta("protocol_name")

    def protocol_yaml(self) -> str | None:
        """The protocol file's text, as given to ``es-bench run``."""
        return self._meta("protocol_yaml")

    def protocol_config(self) -> dict[str, Any]:
        """The validated, resolved protocol as a plain dict (``Protocol.model_dump``)."""
        raw = self._meta("protocol_resolved")
        return {} if raw is None else json.loads(raw)

    def sessions(self) -> list[SessionRecord]:
        """Every ``es-bench run`` invocation on this directory, oldest first."""
        rows = self._conn.execute(
            "SELECT session_id, started_at, finished_at, command, provenance FROM sessions "
            "ORDER BY session_id"
        ).fetchall()
        return [SessionRecord(r[0], r[1], r[2], r[3], json.loads(r[4])) for r in rows]

    def provenance(self) -> dict[str, Any]:
        """Provenance of the latest session (versions, git commit, machine), or ``{}``."""
        sessions = self.sessions()
        return sessions[-1].provenance if sessions else {}

    def runs(self, status: str | None = None, entry: str | None = None) -> list[RunRecord]:
        """Runs in protocol order (entry, grid index, seed), optionally filtered."""
        sql = (
            "SELECT run_id, label, entry, algo, seed, grid_index, grid_point, pretrain_from, "
            "config, status, attempts, session_id, started_at, finished_at, error FROM runs"
        )
        where, args = [], []
        if status is not None:
            where.append("status = ?")
            args.append(status)
        if entry is not None:
            where.append("entry = ?")
            args.append(entry)
        if where:
            sql += " WHERE " + " AND ".join(where)
        sql += " ORDER BY rowid"
        return [_run_from_row(r) for r in self._conn.execute(sql, args).fetchall()]

    def run(self, run_id: str) -> RunRecord:
        """One run by id (KeyError if unknown)."""
        row = self._conn.execute(
            "SELECT run_id, label, entry, algo, seed, grid_index, grid_point, pretrain_from, "
            "config, status, attempts, session_id, started_at, finished_at, error FROM runs "
            "WHERE run_id = ?",
            (run_id,),
        ).fetchone()
        if row is None:
            raise KeyError(f"unknown run {run_id!r}")
        return _run_from_row(row)

    def curve(self, run_id: str) -> list[CurvePoint]:
        """The learning curve of a run (its current attempt), in evaluation order."""
        rows = self._conn.execute(
            _CURVE_SELECT + " WHERE run_id = ? ORDER BY eval_index", (run_id,)
        ).fetchall()
        return [_point_from_row(r) for r in rows]

    def curves(self) -> dict[str, list[CurvePoint]]:
        """Learning curves of every run, keyed by run id."""
        out: dict[str, list[CurvePoint]] = {}
        for r in self._conn.execute(_CURVE_SELECT + " ORDER BY run_id, eval_index").fetchall():
            out.setdefault(r[0], []).append(_point_from_row(r))
        return out

    def final_metrics(self, run_id: str | None = None) -> dict[str, FinalMetrics]:
        """Final metrics of finished runs (or of one run), keyed by run id."""
        sql = self._select("final", _FINAL_COLUMNS)
        args: tuple[Any, ...] = ()
        if run_id is not None:
            sql += " WHERE run_id = ?"
            args = (run_id,)
        rows = self._conn.execute(sql, args).fetchall()
        return {r[0]: FinalMetrics(*r) for r in rows}

    def thresholds(self, run_id: str | None = None) -> dict[str, list[ThresholdRecord]]:
        """Time-to-threshold records of finished runs, keyed by run id, by fraction."""
        sql = self._select("thresholds", _THRESHOLD_COLUMNS)
        args: tuple[Any, ...] = ()
        if run_id is not None:
            sql += " WHERE run_id = ?"
            args = (run_id,)
        out: dict[str, list[ThresholdRecord]] = {}
        for r in self._conn.execute(sql + " ORDER BY run_id, fraction", args).fetchall():
            out.setdefault(r[0], []).append(
                ThresholdRecord(r[0], r[1], r[2], bool(r[3]), r[4], r[5], r[6], r[7], r[8], r[9])
            )
        return out


_CURVE_SELECT = (
    "SELECT run_id, eval_index, phase, timesteps, seconds, cpu_seconds, wall_seconds, "
    "return_mean, return_std, n_episodes, length_mean, returns FROM curve"
)


def _run_from_row(r: Sequence[Any]) -> RunRecord:
    return RunRecord(
        run_id=r[0],
        label=r[1],
        entry=r[2],
        algo=r[3],
        seed=r[4],
        grid_index=r[5],
        grid_point=json.loads(r[6]),
        pretrain_from=r[7],
        config=json.loads(r[8]),
        status=r[9],
        attempts=r[10],
        session_id=r[11],
        started_at=r[12],
        finished_at=r[13],
        error=r[14],
    )


def _optional_float(value: float | None) -> float | None:
    """``float(value)``, None kept."""
    return None if value is None else float(value)


def _point_from_row(r: Sequence[Any]) -> CurvePoint:
    return CurvePoint(*r[:11], returns=tuple(json.loads(r[11])))
