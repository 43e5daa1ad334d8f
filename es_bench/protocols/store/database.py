"""The SQLite database of one run directory: :class:`Store`, its schema and its transactions.

The schema, the crash-safety rules and the read API are documented in
:mod:`es_bench.protocols.store`. The module is long because :class:`Store` is one class: every
write is a transaction guarded by the run's attempt number, and keeping them side by side is
what makes the crash-safety rules checkable by reading. How a store is opened (checked before
anything is written, read-only for reports) and how a study may grow are here too; the WAL
check, the backup copy and atomic file writes are in :mod:`.backup`.
"""

from __future__ import annotations

import errno
import json
import sqlite3
import time
from collections.abc import Collection, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from es_bench.protocols.store.backup import copy_database, wal_damage, wal_path, wal_size
from es_bench.protocols.store.records import (
    CurvePoint,
    DamagedStoreError,
    FinalMetrics,
    RunRecord,
    SessionRecord,
    StaleAttemptError,
    StoreError,
    ThresholdRecord,
)

SCHEMA_VERSION = 2
STORE_FILENAME = "store.sqlite"
#: Files SQLite keeps beside the store.
STORE_COMPANIONS = ("-wal", "-shm", "-journal")
#: The first 16 bytes of every SQLite database file.
#: Keys of the resolved protocol that must not change for a study to grow (new seeds, grid
#: values or entries): they shape the existing runs' recorded results without being (all) in
#: their ids. Keys the stored protocol lacks (an older es_bench wrote it) are not compared.
GROWTH_FIXED_KEYS = ("env", "threshold", "resolved_thresholds")
#: Keys of the resolved protocol that growing a study may change (or that shape no result).
_GROWTH_FREE_KEYS = ("seeds", "executor", "description", "resolved_defaults", "grid", "save_models")
_BUSY_MS = 60000
_FIX_WRITER = "rerun with --fresh to start over (this discards it) or pick another --out"
_FIX_READER = "give the --out directory of an `es-bench run`"
_FIX_DAMAGED = (
    "restore the run directory from a copy made with `es-bench backup`, or rerun `es-bench run` "
    "with --fresh to start over"
)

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
    for suffix in ("", *STORE_COMPANIONS):
        Path(str(p) + suffix).unlink(missing_ok=True)


def store_path(path: str | Path) -> Path:
    """Return the SQLite file of a run directory (or ``path`` itself if it is the file).

    An existing directory is a run directory whatever its name (``--out results.db`` too); an
    existing file, or a missing path ending in ``.sqlite`` or ``.db``, is the store itself.
    """
    p = Path(path)
    if p.is_dir():
        return p / STORE_FILENAME
    if p.is_file() or p.suffix in {".sqlite", ".db"}:
        return p
    return p / STORE_FILENAME


def describe_sqlite_error(exc: sqlite3.Error, path: str | Path) -> str | None:
    """A one-line message for an SQLite error caused by the machine or the file, else None.

    Args:
        exc: The error SQLite raised.
        path: The store it was raised on.

    Returns:
        What happened and what to do (free disk space, fix permissions, restore a backup), or
        None for an error that is a bug in es_bench (e.g. a constraint violation).
    """
    text = str(exc).lower()
    where = Path(path)
    if "database or disk is full" in text:
        return (
            f"{where}: the disk is full (SQLite: database or disk is full); free some space, then "
            "rerun the same command: finished runs are kept"
        )
    if "disk i/o error" in text:
        return (
            f"{where}: disk I/O error (SQLite); check the disk (full, removed or failing), then rerun "
            "the same command: finished runs are kept"
        )
    if "database is locked" in text or "database table is locked" in text:
        return (
            f"{where}: another process kept the results store locked for {_BUSY_MS // 1000} s; wait "
            "for it to finish, then rerun the same command"
        )
    if "readonly" in text or "read-only" in text:
        return (
            f"{where}: the results store is read-only; make the run directory writable or pick "
            "another --out"
        )
    if "unable to open database file" in text:
        return (
            f"{where}: SQLite cannot open the results store or create its -wal/-shm files beside it; "
            "check the directory's permissions"
        )
    if "file is not a database" in text:
        return f"{where}: not an SQLite database, so not an es_bench results store; {_FIX_READER}"
    if "malformed" in text or "corrupt" in text:
        return f"{where}: the results store is damaged (SQLite: {exc}); {_FIX_DAMAGED}"
    return None


def is_es_bench_store(path: str | Path) -> bool:
    """Whether ``path`` (a run directory or a file) holds a readable es_bench results store.

    Nothing is written: the file is opened read-only. A foreign file is not one.

    Raises:
        DamagedStoreError: If it is a damaged SQLite file (whose it is cannot be told).
    """
    try:
        Store(path, readonly=True).close()
    except DamagedStoreError:
        raise
    except StoreError:
        return False
    return True


def _check_file(path: Path, fix: str) -> None:
    """Refuse a store path that is a directory or a file that is not SQLite (empty is fine).

    Raises:
        StoreError: With ``fix`` as the way out.
    """
    if path.is_dir():
        raise StoreError(f"{path}: is a directory, not an es_bench results store; {fix}")
    # Read through SQLite, never with open(): closing a plain file descriptor of a database
    # drops every POSIX lock this process holds on it (SQLite's "How To Corrupt", 2.2), so a
    # second Store in a process that holds one would let other processes delete its WAL.
    # ``immutable=1`` takes no locks and opens no -wal/-shm; the header page is all it reads.
    try:
        conn = sqlite3.connect(_readonly_uri(path, True), uri=True)
        try:
            conn.execute("PRAGMA schema_version").fetchone()
        finally:
            conn.close()
    except sqlite3.DatabaseError as exc:
        if "not a database" in str(exc):
            raise StoreError(
                f"{path}: not an SQLite database, so not an es_bench results store; {fix}"
            ) from None
        raise StoreError(f"{path}: cannot read the results store ({exc}); {fix}") from None


def _readonly_uri(path: Path, immutable: bool) -> str:
    """The ``file:`` URI that opens ``path`` read-only (``immutable``: no -wal/-shm at all)."""
    return path.absolute().as_uri() + ("?mode=ro&immutable=1" if immutable else "?mode=ro")


def _connect_readonly(path: Path) -> sqlite3.Connection:
    """Open a store read-only: it is never switched to WAL, migrated or given new files.

    Without a WAL file beside it (a store closed cleanly: no writer is connected), it is opened
    ``immutable``, so SQLite creates no -wal/-shm files, even in a writable directory. With a
    WAL (a live study, or a crash), ``mode=ro`` reads it; a read-only directory where SQLite
    cannot create the -shm file it needs then gets a one-line error, not a silent partial view.

    Raises:
        StoreError: If the store cannot be read this way.
    """
    has_wal = wal_path(path).exists()
    conn = sqlite3.connect(_readonly_uri(path, not has_wal), uri=True, timeout=_BUSY_MS / 1000)
    try:
        conn.execute("SELECT count(*) FROM sqlite_master").fetchone()
    except sqlite3.OperationalError:
        conn.close()
        if has_wal and wal_size(path) > 0:
            raise StoreError(
                f"{path}: its write-ahead log ({wal_path(path).name}) holds results not yet in the "
                "store, and SQLite cannot read it in this read-only directory; copy the run "
                "directory somewhere writable and run the command there"
            ) from None
        conn = sqlite3.connect(_readonly_uri(path, True), uri=True)
    except sqlite3.DatabaseError as exc:
        conn.close()
        raise _database_error(exc, path, _FIX_READER) from None
    return conn


def _database_error(exc: sqlite3.DatabaseError, path: Path, fix: str) -> StoreError:
    """The StoreError for SQLite refusing a file (DamagedStoreError when it is malformed)."""
    message = (describe_sqlite_error(exc, path) or f"{path}: {exc}").replace(_FIX_READER, fix)
    damaged = "malformed" in str(exc).lower() or "corrupt" in str(exc).lower()
    return DamagedStoreError(message) if damaged else StoreError(message)


class Store:
    """Read and write access to a run directory's SQLite store.

    Each process (and thread) should open its own ``Store``; SQLite serialises the writers.

    An existing file is checked before anything is written to it: it must be SQLite and hold
    es_bench's ``meta`` table, so a foreign file is never switched to WAL or given tables. When
    it has a non-empty WAL beside it (a crash, or a study still running), the WAL is checked
    (:func:`~es_bench.protocols.store.backup.wal_damage`) and so is the database
    (``PRAGMA quick_check``): damage SQLite would silently roll back is reported instead.

    Args:
        path: The run directory or its ``store.sqlite`` file.
        create: Create the database (and directory) if missing, as ``es-bench run`` opens it;
            otherwise a missing store raises StoreError.
        readonly: Open it read-only (``es-bench report``, ``leaderboard``, ``backup``):
            nothing on disk changes, not even in a writable directory.

    Raises:
        StoreError: If the store is missing, foreign, damaged or of a newer schema.
    """

    def __init__(self, path: str | Path, *, create: bool = False, readonly: bool = False) -> None:
        if create and readonly:
            raise ValueError("Store: create and readonly exclude each other")
        self.path = store_path(path)
        self.readonly = readonly
        fix = _FIX_WRITER if create else _FIX_READER
        is_new = self._check_exists(create, fix)
        if not is_new and (create or readonly) and wal_size(self.path) > 0:
            self._check_wal()
        self._conn = self._connect(readonly)
        try:
            self.schema_version = self._open(is_new, create, fix)
        except BaseException:
            self._conn.close()
            raise

    def _check_exists(self, create: bool, fix: str) -> bool:
        """Check the file (or that it may be created); True when the store is new (absent or empty).

        Raises:
            StoreError: If it is missing (and not to be created), a directory or not SQLite.
        """
        if not self.path.exists():
            if not create:
                raise StoreError(
                    f"{self.path.parent}: no results store ({STORE_FILENAME}) in this directory; "
                    "give the --out directory of an `es-bench run`"
                )
            self.path.parent.mkdir(parents=True, exist_ok=True)
            return True
        _check_file(self.path, fix)
        return self.path.stat().st_size == 0 and create

    def _check_wal(self) -> None:
        """Refuse a store whose WAL SQLite would silently drop (see :mod:`.backup`).

        Raises:
            StoreError: Naming the damage and the way out.
        """
        reason = wal_damage(self.path)
        if reason is not None:
            wal = wal_path(self.path)
            raise DamagedStoreError(
                f"{wal}: the write-ahead log is damaged ({reason}), so SQLite would silently drop the "
                f"finished runs it holds; keep a copy of the run directory, then move {wal.name} "
                "aside to go on without them, or restore a copy made with `es-bench backup`"
            )

    def _connect(self, readonly: bool) -> sqlite3.Connection:
        """A connection: read-only as :func:`_connect_readonly` says, or read-write."""
        if readonly:
            return _connect_readonly(self.path)
        try:
            return sqlite3.connect(self.path, timeout=_BUSY_MS / 1000, isolation_level=None)
        except sqlite3.Error as exc:
            raise StoreError(describe_sqlite_error(exc, self.path) or f"{self.path}: {exc}") from None

    def _open(self, is_new: bool, create: bool, fix: str) -> int:
        """Check what the file holds, then set it up; return the schema version read.

        A read-write connection switches the store to WAL only once it is known to be an
        es_bench store (or a new file).

        Raises:
            StoreError: If the file is not an es_bench store, is damaged or of a newer schema.
        """
        self.schema_version = SCHEMA_VERSION  # until read from the file, below
        had_wal = not is_new and wal_size(self.path) > 0
        version = None if is_new else self._stored_version(fix, blank_ok=create)
        if not self.readonly:
            self._set_pragmas()
        if version is None:  # a new store, or a blank database a crash left before its tables
            self._create_schema()
            version = str(SCHEMA_VERSION)
        if not version.isdigit() or not 1 <= int(version) <= SCHEMA_VERSION:
            raise StoreError(
                f"{self.path}: results store schema {version}, this es_bench reads 1 to "
                f"{SCHEMA_VERSION}; rerun with --fresh or use the matching es_bench version"
            )
        self.schema_version = int(version)
        if create or had_wal:
            self._quick_check()
        if create:
            self._upgrade()
        return self.schema_version

    def _stored_version(self, fix: str, *, blank_ok: bool) -> str | None:
        """``meta.schema_version`` of an existing file, read before anything is written.

        Args:
            fix: The way out named in an error.
            blank_ok: Return None for a database without any table (``es-bench run`` then
                creates the store in it) instead of refusing it.

        Raises:
            StoreError: If the file is not SQLite, is damaged or has no es_bench ``meta``.
        """
        try:
            row = self._conn.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
        except sqlite3.OperationalError as exc:
            if "no such table" not in str(exc):
                raise StoreError(describe_sqlite_error(exc, self.path) or f"{self.path}: {exc}") from None
            if blank_ok and self._conn.execute("SELECT count(*) FROM sqlite_master").fetchone()[0] == 0:
                return None
            row = None
        except sqlite3.DatabaseError as exc:
            raise _database_error(exc, self.path, fix) from None
        if row is None:
            raise StoreError(f"{self.path}: not an es_bench results store (no schema_version); {fix}")
        return str(row[0])

    def _set_pragmas(self) -> None:
        """WAL, full sync, foreign keys: how every read-write connection works."""
        try:
            self._conn.execute(f"PRAGMA busy_timeout = {_BUSY_MS}")
            self._conn.execute("PRAGMA journal_mode = WAL")
            self._conn.execute("PRAGMA synchronous = FULL")
            self._conn.execute("PRAGMA foreign_keys = ON")
        except sqlite3.Error as exc:
            raise StoreError(describe_sqlite_error(exc, self.path) or f"{self.path}: {exc}") from None

    def _create_schema(self) -> None:
        """Create the tables of a new store and record its schema version."""
        with self._tx():
            for statement in _SCHEMA.split(";"):
                if statement.strip():
                    self._conn.execute(statement)
            self._conn.execute(
                "INSERT OR IGNORE INTO meta(key, value) VALUES ('schema_version', ?)",
                (str(SCHEMA_VERSION),),
            )

    def _quick_check(self) -> None:
        """``PRAGMA quick_check`` of the database (with its WAL).

        Raises:
            StoreError: If SQLite finds the database damaged.
        """
        try:
            verdict = self._conn.execute("PRAGMA quick_check(1)").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            verdict = str(exc)
        if verdict != "ok":
            raise DamagedStoreError(
                f"{self.path}: the results store is damaged (quick_check: {verdict}); {_FIX_DAMAGED}"
            )

    def _upgrade(self) -> None:
        """Bring a store of an older schema to :data:`SCHEMA_VERSION` (added columns are NULL).

        Done on the first write, never by a reader: a store only read stays as it is on disk.
        """
        if self.schema_version >= SCHEMA_VERSION:
            return
        with self._raw_tx() as c:
            # read again inside the transaction: another writer may have upgraded it meanwhile
            current = int(self._meta("schema_version") or SCHEMA_VERSION)
            for version in range(current + 1, SCHEMA_VERSION + 1):
                for table, column, kind in _ADDED_COLUMNS.get(version, ()):
                    if column not in self._columns(table):
                        c.execute(f"ALTER TABLE {table} ADD COLUMN {column} {kind}")
            c.execute("UPDATE meta SET value = ? WHERE key = 'schema_version'", (str(SCHEMA_VERSION),))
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

    def checkpoint(self, *, truncate: bool = False) -> bool:
        """Copy the committed pages of the WAL into ``store.sqlite`` itself.

        Then ``store.sqlite`` on its own (copied, committed, or left by a ``kill -9``) holds
        every transaction committed so far. ``PASSIVE`` (the default) waits for no one: pages a
        reader still needs stay in the WAL until a later checkpoint. ``truncate`` waits up to
        2 s for readers and writers, then empties the WAL file (for the end of a session).

        Returns:
            True if the whole WAL made it into the database file.
        """
        if self.readonly:
            return False
        mode = "TRUNCATE" if truncate else "PASSIVE"
        try:
            if truncate:
                self._conn.execute("PRAGMA busy_timeout = 2000")
            busy, log, done = self._conn.execute(f"PRAGMA wal_checkpoint({mode})").fetchone()
        except sqlite3.OperationalError as exc:
            raise self._machine_error(exc) from None
        finally:
            if truncate:
                self._conn.execute(f"PRAGMA busy_timeout = {_BUSY_MS}")
        return busy == 0 and log == done

    def _checkpoint_soon(self, tries: int = 3) -> None:
        """:meth:`checkpoint` (PASSIVE), retried briefly while a reader holds pages back."""
        for _ in range(tries):
            if self.checkpoint():
                return
            time.sleep(0.02)

    def backup(self, dest: str | Path) -> Path:
        """Write a consistent copy of the store to a new file with SQLite's backup API.

        Args:
            dest: The file to create (refused if it exists): one self-contained SQLite file,
                readable as ``Store(dest)`` and by ``es-bench report DEST``.

        Returns:
            The path written.

        Raises:
            StoreError: If ``dest`` exists, its folder is missing, or the copy cannot be written.
        """
        dest = Path(dest)
        if dest.exists() or dest.is_symlink():
            raise StoreError(f"{dest}: already exists; give a new file name (a backup never overwrites)")
        if not dest.parent.is_dir():
            raise StoreError(
                f"{dest.parent}: no such directory; create it or give another file for the backup"
            )
        try:
            copy_database(self._conn, dest)
        except (sqlite3.Error, OSError) as exc:
            full = "full" in str(exc) or getattr(exc, "errno", None) == errno.ENOSPC
            reason = "the disk is full" if full else getattr(exc, "strerror", None) or f"SQLite: {exc}"
            raise StoreError(
                f"{dest}: cannot write the backup ({reason}); pick a writable folder with free space"
            ) from None
        return dest

    @contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        """A write transaction (BEGIN IMMEDIATE ... COMMIT, ROLLBACK on error).

        A store of an older schema is upgraded first (see :meth:`_upgrade`).

        Raises:
            StoreError: If the disk is full, the store is locked too long or read-only.
        """
        if self.readonly:
            raise StoreError(f"{self.path}: opened read-only, cannot be written")
        if self.schema_version < SCHEMA_VERSION:
            self._upgrade()
        with self._raw_tx() as c:
            yield c

    @contextmanager
    def _raw_tx(self) -> Iterator[sqlite3.Connection]:
        """BEGIN IMMEDIATE ... COMMIT; machine errors (full disk, ...) become StoreError."""
        try:
            self._conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            raise self._machine_error(exc) from None
        try:
            yield self._conn
            self._conn.execute("COMMIT")
        except sqlite3.OperationalError as exc:
            self._rollback()
            raise self._machine_error(exc) from None
        except BaseException:
            self._rollback()
            raise

    def _rollback(self) -> None:
        """ROLLBACK, if SQLite has not already rolled the transaction back (as on a full disk)."""
        try:
            self._conn.execute("ROLLBACK")
        except sqlite3.Error:
            pass

    def _machine_error(self, exc: sqlite3.Error) -> Exception:
        """The one-line StoreError for a machine-state SQLite error, else the error itself."""
        message = describe_sqlite_error(exc, self.path)
        return exc if message is None else StoreError(message)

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
        run_ids: Collection[str] | None = None,
    ) -> bool:
        """Record the protocol of this run directory, or check it is the same one or a grown one.

        A protocol whose hash differs is accepted as the same study grown (new seeds, grid
        values or entries) when ``run_ids`` holds every run id already in the store and the
        keys of :data:`GROWTH_FIXED_KEYS` (env, threshold, resolved thresholds) are unchanged:
        then no existing run's recorded results depend on what changed. The new protocol then
        replaces the stored one.

        Args:
            name: The protocol's name.
            protocol_hash: Hash of everything that shapes the results.
            yaml_text: The protocol file's text.
            resolved: The validated protocol (a plain dict, stored as JSON).
            source_path: The protocol file's path.
            run_ids: The new protocol's run ids (None: any change of hash is refused).

        Returns:
            True when the store held an earlier version of the protocol that this one grows.

        Raises:
            StoreError: If the directory holds results that this protocol would change, naming
                what changed.
        """
        with self._tx() as c:
            stored = c.execute("SELECT value FROM meta WHERE key='protocol_hash'").fetchone()
            grows = stored is not None and stored[0] != protocol_hash
            if grows:
                self._check_growth(c, resolved, run_ids)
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
        return grows

    def _check_growth(
        self, c: sqlite3.Connection, resolved: Mapping[str, Any], run_ids: Collection[str] | None
    ) -> None:
        """Accept a changed protocol only as a grown study (see :meth:`init_protocol`).

        Raises:
            StoreError: Naming what changed that the existing runs depend on.
        """
        old = json.loads(self._meta("protocol_resolved") or "{}")
        new = json.loads(json.dumps(resolved, sort_keys=True))
        fixed = _differences(
            {k: old[k] for k in GROWTH_FIXED_KEYS if k in old},
            {k: new.get(k) for k in GROWTH_FIXED_KEYS},
            "",
            missing_ok=True,
        )
        rows = c.execute("SELECT run_id, label FROM runs ORDER BY rowid").fetchall()
        missing = [] if run_ids is None else [label for run_id, label in rows if run_id not in run_ids]
        if run_ids is not None and not fixed and not missing:
            return
        if fixed:
            what = "; ".join(fixed[:3])
        elif missing:
            others = _differences(old, new, "", ignore=_GROWTH_FREE_KEYS)
            dropped = ", ".join(missing[:3]) + (f" and {len(missing) - 3} more" if len(missing) > 3 else "")
            what = "; ".join(others[:3]) or f"its runs {dropped} are not in this protocol"
        else:
            what = f"{self._meta('protocol_path') or 'another protocol'}, or this file before an edit"
        raise StoreError(
            f"{self.path.parent}: holds results of a different protocol ({what}); only new seeds, "
            "grid values or entries extend a study: rerun with --fresh to discard them or pick another --out"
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
        """Insert runs not yet in the store; existing rows keep their status and results.

        An existing run takes the ``label`` and ``grid_index`` given (neither is part of its
        identity): when a grown study's grid lists its values in another order, every run of one
        grid point keeps one index, old seeds and new alike.
        """
        with self._tx() as c:
            c.executemany(
                "INSERT INTO runs(run_id, label, entry, algo, seed, grid_index, "
                "grid_point, pretrain_from, config, status, attempts) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, 'pending', 0) "
                "ON CONFLICT(run_id) DO UPDATE SET label = excluded.label, grid_index = excluded.grid_index",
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

    def reset_runs(self, run_ids: Iterable[str]) -> int:
        """Put finished runs back to pending (``es-bench run --rerun``), deleting their results.

        Their attempt counts are kept, so the rerun's attempt number shows that it is one. Runs
        that are not finished are left as they are.

        Returns:
            How many runs were reset.
        """
        ids = list(run_ids)
        with self._tx() as c:
            finished = [
                rid for rid in ids
                if (row := c.execute("SELECT status FROM runs WHERE run_id = ?", (rid,)).fetchone())
                and row[0] == "finished"
            ]
            for rid in finished:
                for table in ("curve", "thresholds", "final"):
                    c.execute(f"DELETE FROM {table} WHERE run_id = ?", (rid,))
                c.execute(
                    "UPDATE runs SET status='pending', session_id=NULL, started_at=NULL, "
                    "finished_at=NULL, error=NULL WHERE run_id=?",
                    (rid,),
                )
        self._checkpoint_soon()
        return len(finished)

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

        The WAL is then checkpointed (:meth:`checkpoint`), so that ``store.sqlite`` on its
        own holds the finished run.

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
        self._checkpoint_soon()  # store.sqlite alone now holds the finished run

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

    def to_dataframe(self, per: str = "eval") -> Any:
        """The results as a pandas DataFrame (pandas is imported here; it is not a dependency).

        Args:
            per: ``"eval"``: one row per evaluation (learning-curve point) of every run;
                ``"run"``: one row per run, with its final metrics and threshold crossings.
                The columns are described in :mod:`es_bench.protocols.store.tables`.

        Returns:
            A ``pandas.DataFrame``, its rows in protocol order.

        Raises:
            MissingDependencyError: If pandas is not installed (``pip install pandas``).
            ConfigError: If ``per`` is neither ``"eval"`` nor ``"run"``.
        """
        from es_bench.protocols.store.tables import to_dataframe

        return to_dataframe(self, per)


def _short_value(value: Any, limit: int = 40) -> str:
    """Compact JSON of a value for a message (cut at ``limit`` characters)."""
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _differences(
    old: Any, new: Any, path: str, ignore: Collection[str] = (), *, missing_ok: bool = False
) -> list[str]:
    """``"path: old -> new"`` for each leaf that differs between two JSON values.

    Args:
        old: The stored value.
        new: The new value.
        path: The dotted path of these values (``""`` at the top).
        ignore: Keys skipped at any depth.
        missing_ok: Skip keys the stored value does not have at all (a protocol stored by an
            es_bench from before those keys existed).

    Returns:
        The differences, in key order.
    """
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for key in sorted(set(old) | set(new)):
            if key in ignore or (missing_ok and key not in old):
                continue
            where = f"{path}.{key}" if path else key
            out += _differences(old.get(key), new.get(key), where, ignore, missing_ok=missing_ok)
        return out
    if old == new:
        return []
    return [f"{path or 'protocol'}: {_short_value(old)} -> {_short_value(new)}"]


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
