"""How a store is opened: checked before anything is written, read-only for readers."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path

import pytest

from es_bench.protocols.store import (
    RunRecord,
    Store,
    StoreError,
    describe_sqlite_error,
    is_es_bench_store,
    store_path,
)

REPO = Path(__file__).resolve().parents[3]
SHIPPED = REPO / "leaderboards" / "stores" / "lb-mujoco-hopper"


def _foreign(path: Path) -> bytes:
    path.parent.mkdir(parents=True, exist_ok=True)
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE accounts (id INTEGER)")
    con.commit()
    con.close()
    return path.read_bytes()


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file()}


@pytest.mark.skipif(not SHIPPED.is_dir(), reason="no shipped store")
def test_readonly_creates_nothing_beside_a_clean_store(tmp_path):
    run_dir = tmp_path / "shipped"
    shutil.copytree(SHIPPED, run_dir)
    before = _listing(run_dir)
    assert (run_dir / "store.sqlite").read_bytes()[18] == 2  # a WAL-mode store
    with Store(run_dir, readonly=True) as reader:
        assert reader.runs() and reader.schema_version == 1
    assert _listing(run_dir) == before  # no -wal, no -shm, not migrated


def test_readonly_sees_what_a_live_writer_committed(tmp_path):
    with Store(tmp_path, create=True) as writer:
        writer.register_runs([RunRecord("a", "A", "e", "DQN", 0, 0, {}, None, {})])
        with Store(tmp_path, readonly=True) as reader:
            assert [r.run_id for r in reader.runs()] == ["a"]
            with pytest.raises(StoreError, match="opened read-only"):
                reader.register_runs([])


@pytest.mark.parametrize("mode", ["create", "default"])
def test_a_foreign_database_is_refused_before_any_write(tmp_path, mode):
    path = tmp_path / "store.sqlite"
    before = _foreign(path)
    with pytest.raises(StoreError, match="not an es_bench results store"):
        Store(tmp_path, create=mode == "create")
    assert path.read_bytes() == before  # not switched to WAL, no tables added
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store.sqlite"]


@pytest.mark.parametrize("kind", ["empty file", "blank database"])
def test_create_takes_an_empty_or_blank_file(tmp_path, kind):
    path = tmp_path / "store.sqlite"
    if kind == "empty file":
        path.write_bytes(b"")
    else:
        sqlite3.connect(path).close()
        con = sqlite3.connect(path)
        con.execute("PRAGMA user_version = 1")  # a header, no table: what a crash at creation leaves
        con.commit()
        con.close()
    with Store(tmp_path, create=True) as store:
        assert store.runs() == []
    assert is_es_bench_store(tmp_path)


def test_readonly_refuses_an_empty_file(tmp_path):
    (tmp_path / "store.sqlite").write_bytes(b"")
    with pytest.raises(StoreError, match="not an es_bench results store"):
        Store(tmp_path, readonly=True)
    assert not is_es_bench_store(tmp_path)


def test_create_and_readonly_exclude_each_other(tmp_path):
    with pytest.raises(ValueError, match="exclude each other"):
        Store(tmp_path, create=True, readonly=True)


def test_store_path_of_directories_and_files(tmp_path):
    odd = tmp_path / "results.sqlite"
    odd.mkdir()
    assert store_path(odd) == odd / "store.sqlite"  # an existing folder is a run directory
    backup = tmp_path / "backup.bak"
    backup.write_bytes(b"")
    assert store_path(backup) == backup  # an existing file is the store itself
    assert store_path(tmp_path / "new.sqlite") == tmp_path / "new.sqlite"
    assert store_path(tmp_path / "new") == tmp_path / "new" / "store.sqlite"


@pytest.mark.parametrize(
    ("message", "expected"),
    [
        ("database or disk is full", "the disk is full"),
        ("disk I/O error", "disk I/O error"),
        ("database is locked", "kept the results store locked"),
        ("attempt to write a readonly database", "is read-only"),
        ("unable to open database file", "cannot open the results store"),
        ("file is not a database", "not an SQLite database"),
        ("database disk image is malformed", "damaged"),
    ],
)
def test_machine_errors_have_one_line_messages(message, expected):
    text = describe_sqlite_error(sqlite3.OperationalError(message), "run/store.sqlite")
    assert text is not None and expected in text and "\n" not in text
    assert text.startswith("run/store.sqlite: ")


def test_a_bug_is_not_called_the_machines_state():
    bug = sqlite3.IntegrityError("UNIQUE constraint failed: curve.run_id")
    assert describe_sqlite_error(bug, "x") is None


def test_opening_a_second_store_never_opens_the_database_file_itself(tmp_path, monkeypatch):
    """Closing a plain descriptor of the database would drop this process's SQLite locks.

    (SQLite's "How To Corrupt An SQLite Database File", 2.2: another process could then
    delete the WAL under the first connection.) The header check must go through SQLite.
    """
    import builtins
    import io
    import os

    db = (tmp_path / "store.sqlite").resolve()
    with Store(tmp_path, create=True) as held:
        held.begin_session("es-bench run x.yaml", {})
        real_open, real_io_open = builtins.open, io.open

        def guarded(file, *args, **kwargs):
            if isinstance(file, (str, os.PathLike)) and Path(file).resolve() == db:
                raise AssertionError(f"{db} opened with open(): it would drop SQLite's locks")
            return real_open(file, *args, **kwargs)

        monkeypatch.setattr(builtins, "open", guarded)
        monkeypatch.setattr(io, "open", guarded)
        with Store(tmp_path) as second:  # a runner's store and an in-process run's store
            assert second.schema_version == held.schema_version
        monkeypatch.setattr(builtins, "open", real_open)
        monkeypatch.setattr(io, "open", real_io_open)
