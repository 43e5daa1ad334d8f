"""The results store of one protocol run: a SQLite database in the run directory.

A run directory (``es-bench run PROTOCOL --out RUN_DIR``) holds ``RUN_DIR/store.sqlite``. Every
table, plot and leaderboard is made from it. The database is opened in WAL mode, so readers (a
report made while runs are still going) never block the writers (one process per parallel run),
and every write is a transaction: a ``kill -9`` at any moment leaves it consistent.

Schema (``SCHEMA_VERSION = 2``)::

    meta(key TEXT PRIMARY KEY, value TEXT)
        schema_version, protocol_name, protocol_hash (sha256 of the resolved protocol without
        its executor section), protocol_yaml (the file's text), protocol_resolved (JSON of the
        validated protocol), protocol_path, created_at (unix seconds).

    sessions(session_id INTEGER PRIMARY KEY, started_at REAL, finished_at REAL NULL,
             command TEXT, provenance TEXT)
        One row per ``es-bench run`` invocation. ``provenance`` is JSON: es_bench version,
        package versions, git commit (and whether the tree was dirty), python, hostname,
        platform, CPU model, logical cores, usable cores, memory, torch threads.

    runs(run_id TEXT PRIMARY KEY, label TEXT, entry TEXT, algo TEXT, seed INTEGER,
         grid_index INTEGER, grid_point TEXT, pretrain_from TEXT NULL, config TEXT,
         status TEXT, attempts INTEGER, session_id INTEGER NULL, started_at REAL NULL,
         finished_at REAL NULL, error TEXT NULL)
        One row per (entry, grid point, seed). ``run_id`` is a hash of ``config`` (the fully
        resolved run configuration, JSON), so it is stable across invocations. ``status`` is
        ``pending`` | ``running`` | ``finished`` | ``failed``. ``grid_point`` is JSON
        (``{}`` without a grid).

    curve(run_id TEXT, eval_index INTEGER, phase TEXT, timesteps INTEGER, seconds REAL,
          cpu_seconds REAL, wall_seconds REAL, return_mean REAL, return_std REAL,
          n_episodes INTEGER, length_mean REAL, returns TEXT,
          PRIMARY KEY (run_id, eval_index))
        One row per evaluation. ``timesteps`` are env steps of training so far, ``seconds`` is
        training wall-clock time so far with evaluation time excluded, ``cpu_seconds`` is
        process CPU time (all threads, plus worker processes) with evaluation excluded,
        ``wall_seconds`` is plain elapsed time since the run started (evaluation included).
        For a pretrained run, the ES phase is part of the curve (``phase = 'pretrain'``) and
        the fine-tuning phase (``phase = 'train'``) continues its clocks: the ES cost is
        charged. ``returns`` is the JSON list of the evaluation's episode returns.

    final(run_id TEXT PRIMARY KEY, final_return_mean REAL, final_return_std REAL,
          timesteps INTEGER, seconds REAL, cpu_seconds REAL, wall_seconds REAL,
          pretrain_timesteps INTEGER, pretrain_seconds REAL, auc_steps REAL,
          auc_seconds REAL, n_evals INTEGER, stop_reason TEXT,
          cpu_wall_ratio REAL NULL, load_average REAL NULL)
        Written with ``thresholds`` and the ``finished`` status in ONE transaction when a run
        ends. ``final_return_*`` is the last evaluation; ``auc_*`` is the mean evaluation
        return over training (trapezoidal area under the curve divided by its length, in
        steps or seconds); ``stop_reason`` is ``timesteps`` or ``seconds``.
        ``cpu_wall_ratio`` is training CPU seconds / training wall seconds (the cores the run
        got); ``load_average`` the largest 1-minute load average read at the run's start, at
        its evaluations and at its end (schema 2).

    thresholds(run_id TEXT, fraction REAL, threshold REAL, reached INTEGER, seconds REAL,
               steps INTEGER, cpu_seconds REAL, eval_index INTEGER NULL,
               prev_steps INTEGER NULL, trivial_return REAL NULL,
               PRIMARY KEY (run_id, fraction))
        Time-to-threshold as survival data: when ``reached`` is 1, ``seconds``/``steps``/
        ``cpu_seconds`` are those of the first evaluation whose mean return is >= ``threshold``;
        when 0 the run is censored and they are the totals the run trained for.
        ``prev_steps`` (schema 2) is the env steps of the evaluation before the crossing (NULL
        if censored or reached at the first evaluation): the crossing lies in
        (prev_steps, steps]. ``trivial_return`` (schema 2) is the env's trivial-policy return
        when the run was made (NULL if unknown).

Schema versions: a store of schema 1 (no ``cpu_wall_ratio``, ``load_average``,
``prev_steps``, ``trivial_return``) is read as it is, the missing fields None, and is not
modified by reading; the first write (``Store(path, create=True)``, as ``es-bench run`` opens
it, or any write method) adds the columns (``ALTER TABLE ... ADD COLUMN``, NULL in the old rows)
and sets ``schema_version`` to 2.

Crash safety: a run is *claimed* (status ``running``, ``attempts + 1``, its old curve rows
deleted) in one transaction; evaluation rows are then committed one by one, each guarded by the
attempt number, so a stale writer can never mix into a newer attempt; the ``final`` row, the
thresholds and the ``finished`` status land in one transaction. A rerun redoes every run that is
not ``finished``; a finished run is never touched again (unless ``--fresh``).

Durability: after each finished run the WAL is checkpointed (``PRAGMA wal_checkpoint(PASSIVE)``,
which waits for no one), and at the end of an ``es-bench run`` session it is truncated, so
``store.sqlite`` on its own (copied, committed to git, or left by a ``kill -9``) holds every
finished run. ``Store.backup(FILE)`` (``es-bench backup RUN_DIR FILE``) writes a consistent copy
with SQLite's backup API into one self-contained file.

Opening: an existing file is checked before anything is written (SQLite header, es_bench
``meta`` table, schema version), so a foreign or corrupt ``store.sqlite`` is refused with the
way out and never switched to WAL. A non-empty WAL beside it is checked too (:mod:`.backup`
says what SQLite can and cannot detect), and so is the database (``PRAGMA quick_check``): a
damaged WAL that SQLite would silently roll back is reported instead. ``Store(path,
readonly=True)`` (reports, leaderboards, backups) opens it with ``mode=ro`` (``immutable`` when
no WAL file exists, so nothing is created beside it) and never migrates it. Machine errors
(full disk, locked, read-only, damaged) raise :class:`StoreError` with a one-line message.

Growing a study: ``Store.init_protocol(..., run_ids=...)`` accepts a changed protocol when every
run already in the store is still in ``run_ids`` and the env and thresholds are unchanged (new
seeds, grid values or entries); anything else is refused with what changed.

Read API (stable; the reports use only this): ``Store(path)`` (or ``Store(path,
readonly=True)``) with ``path`` the run directory or the ``.sqlite`` file, then
:meth:`Store.runs`, :meth:`Store.run`, :meth:`Store.curve`, :meth:`Store.curves`,
:meth:`Store.final_metrics`, :meth:`Store.thresholds`, :meth:`Store.protocol_config`,
:meth:`Store.protocol_yaml`, :meth:`Store.protocol_name`, :meth:`Store.provenance`,
:meth:`Store.sessions`. They return the frozen dataclasses below and plain dicts.
:meth:`Store.to_dataframe` (:mod:`.tables`) flattens them into a pandas DataFrame, one row per
evaluation or per run (pandas is imported only then; it is not a dependency).
"""

from __future__ import annotations

from es_bench.protocols.store.backup import write_atomic
from es_bench.protocols.store.database import (
    SCHEMA_VERSION,
    STORE_COMPANIONS,
    STORE_FILENAME,
    Store,
    describe_sqlite_error,
    is_es_bench_store,
    remove_store,
    store_path,
)
from es_bench.protocols.store.liveness import INTERRUPTED, LOCK_FILENAME, interrupted, live_session, lock_held
from es_bench.protocols.store.records import (
    CONTENDED_RATIO,
    CurvePoint,
    DamagedStoreError,
    FinalMetrics,
    RunRecord,
    SessionRecord,
    StaleAttemptError,
    StoreError,
    ThresholdRecord,
)

__all__ = [
    "CONTENDED_RATIO",
    "INTERRUPTED",
    "LOCK_FILENAME",
    "SCHEMA_VERSION",
    "STORE_COMPANIONS",
    "STORE_FILENAME",
    "CurvePoint",
    "DamagedStoreError",
    "FinalMetrics",
    "RunRecord",
    "SessionRecord",
    "StaleAttemptError",
    "Store",
    "StoreError",
    "ThresholdRecord",
    "describe_sqlite_error",
    "interrupted",
    "is_es_bench_store",
    "live_session",
    "lock_held",
    "remove_store",
    "store_path",
    "write_atomic",
]
