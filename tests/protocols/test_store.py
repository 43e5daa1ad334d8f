"""The SQLite store: write protocol, attempts, atomic finish, read API."""

from __future__ import annotations

import shutil
import sqlite3
from dataclasses import replace
from pathlib import Path

import pytest

from es_bench.errors import ConfigError
from es_bench.protocols.store import (
    SCHEMA_VERSION,
    CurvePoint,
    FinalMetrics,
    RunRecord,
    StaleAttemptError,
    Store,
    ThresholdRecord,
    remove_store,
)


def _point(run_id, i, ret=1.0):
    return CurvePoint(
        run_id, i, "train", 100 * i, 1.0 * i, 2.0 * i, 3.0 * i, ret, 0.5, 2, 7.0, (ret - 0.5, ret + 0.5)
    )


def _final(run_id):
    return FinalMetrics(run_id, 1.0, 0.5, 200, 2.0, 4.0, 6.0, 0, 0.0, 1.0, 1.0, 3, "timesteps")


def _thr(run_id):
    return [ThresholdRecord(run_id, 0.25, 1.0, True, 0.0, 0, 0.0, 0)]


@pytest.fixture
def store(tmp_path):
    s = Store(tmp_path, create=True)
    s.init_protocol(
        name="p", protocol_hash="h1", yaml_text="name: p\n", resolved={"name": "p"}, source_path="p.yaml"
    )
    s.register_runs(
        [
            RunRecord("a", "A", "e", "DQN", 0, 0, {}, None, {"k": 1}),
            RunRecord("b", "B", "e", "DQN", 1, 0, {}, None, {"k": 2}),
        ]
    )
    yield s
    s.close()


def test_missing_store_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no results store"):
        Store(tmp_path / "nothing")


def test_wal_mode(store):
    assert store._conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"


def test_roundtrip(store, tmp_path):
    sid = store.begin_session("es-bench run p.yaml", {"git": {"commit": "abc"}})
    attempt = store.claim_run("a", sid)
    for i in range(3):
        store.add_eval("a", attempt, _point("a", i))
    store.finish_run("a", attempt, _final("a"), _thr("a"))
    store.end_session(sid)
    with Store(tmp_path) as reader:  # another connection sees everything
        runs = {r.run_id: r for r in reader.runs()}
        assert runs["a"].status == "finished" and runs["b"].status == "pending"
        assert runs["a"].config == {"k": 1} and runs["a"].attempts == 1
        assert [p.eval_index for p in reader.curve("a")] == [0, 1, 2]
        assert reader.curve("a")[1].returns == (0.5, 1.5)
        assert reader.final_metrics()["a"] == _final("a")
        assert reader.thresholds()["a"] == _thr("a")
        assert reader.protocol_config() == {"name": "p"} and reader.protocol_name() == "p"
        assert reader.provenance() == {"git": {"commit": "abc"}}
        assert reader.sessions()[0].finished_at is not None
        assert list(reader.curves()) == ["a"]
        assert [r.run_id for r in reader.runs(status="pending")] == ["b"]


def test_reclaim_wipes_partial_rows_and_fences_the_old_attempt(store):
    first = store.claim_run("a", None)
    store.add_eval("a", first, _point("a", 0))
    store.add_eval("a", first, _point("a", 1))
    second = store.claim_run("a", None)  # the interrupted attempt is redone
    assert second == first + 1
    assert store.curve("a") == []
    with pytest.raises(StaleAttemptError):
        store.add_eval("a", first, _point("a", 0))
    with pytest.raises(StaleAttemptError):
        store.finish_run("a", first, _final("a"), _thr("a"))
    store.add_eval("a", second, _point("a", 0))
    store.finish_run("a", second, _final("a"), _thr("a"))
    with pytest.raises(StaleAttemptError):
        store.claim_run("a", None)  # a finished run is never redone


def test_duplicate_eval_index_is_rejected(store):
    attempt = store.claim_run("a", None)
    store.add_eval("a", attempt, _point("a", 0))
    with pytest.raises(sqlite3.IntegrityError):
        store.add_eval("a", attempt, _point("a", 0))


def test_finish_is_atomic(store):
    attempt = store.claim_run("a", None)
    store.add_eval("a", attempt, _point("a", 0))
    bad = [ThresholdRecord("a", 0.25, 1.0, True, 0.0, 0, 0.0, 0)] * 2  # duplicate key
    with pytest.raises(sqlite3.IntegrityError):
        store.finish_run("a", attempt, _final("a"), bad)
    assert store.final_metrics() == {}
    assert store.run("a").status == "running"


def test_register_is_idempotent(store):
    attempt = store.claim_run("a", None)
    store.finish_run("a", attempt, _final("a"), _thr("a"))
    store.register_runs([RunRecord("a", "A", "e", "DQN", 0, 0, {}, None, {"k": 1})])
    assert store.run("a").status == "finished"
    assert len(store.runs()) == 2


def test_fail_run(store):
    attempt = store.claim_run("b", None)
    store.fail_run("b", attempt, "ValueError: boom\ntrace")
    run = store.run("b")
    assert run.status == "failed" and run.error.startswith("ValueError: boom")
    assert store.claim_run("b", None) == attempt + 1  # retried


def test_other_protocol_is_refused(store):
    with pytest.raises(ConfigError, match="different protocol"):
        store.init_protocol(name="p", protocol_hash="h2", yaml_text="", resolved={}, source_path="q.yaml")


def test_remove_store(tmp_path, store):
    store.close()
    remove_store(tmp_path)
    assert not (tmp_path / "store.sqlite").exists()


# ---------------------------------------------------------------------- schema 2 and schema 1

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "leaderboards" / "stores"


def test_new_fields_round_trip(store, tmp_path):
    attempt = store.claim_run("a", None)
    store.add_eval("a", attempt, _point("a", 0))
    final = replace(_final("a"), cpu_wall_ratio=0.97, load_average=1.25)
    thresholds = [
        ThresholdRecord("a", 0.25, 1.0, True, 2.0, 1200, 4.0, 3, 1000, 1.5),
        ThresholdRecord("a", 0.5, 9.0, False, 2.0, 200, 4.0, None, None, 1.5),
    ]
    store.finish_run("a", attempt, final, thresholds)
    with Store(tmp_path) as reader:
        assert reader.schema_version == SCHEMA_VERSION == 2
        assert reader.final_metrics()["a"] == final
        got = reader.thresholds()["a"]
        assert got == thresholds
        assert got[0].resolution == pytest.approx(200 / 1200) and got[0].trivial is True
        assert got[1].resolution is None and got[1].trivial is False


def _v1_copy(tmp_path: Path, name: str = "lb-mujoco-hopper") -> Path:
    dst = tmp_path / name
    shutil.copytree(SHIPPED / name, dst)
    return dst


def test_a_v1_store_reads_without_being_modified(tmp_path):
    run_dir = _v1_copy(tmp_path)
    path = run_dir / "store.sqlite"
    before = path.read_bytes()
    with Store(run_dir) as reader:
        assert reader.schema_version == 1
        finals = reader.final_metrics()
        thresholds = reader.thresholds()
    assert path.read_bytes() == before  # reading never migrates
    assert finals and all(f.cpu_wall_ratio is None and f.load_average is None for f in finals.values())
    records = [t for ts in thresholds.values() for t in ts]
    assert records and all(t.prev_steps is None and t.trivial_return is None for t in records)
    assert all(t.resolution is None and t.trivial is None for t in records)


def test_a_v1_store_is_migrated_on_the_first_write(tmp_path):
    run_dir = _v1_copy(tmp_path)
    with Store(run_dir) as reader:
        old_finals, old_thresholds = reader.final_metrics(), reader.thresholds()
        run = next(r for r in reader.runs() if r.status == "finished")
    with Store(run_dir, create=True) as writer:  # how es-bench run opens a run directory
        assert writer.schema_version == 2
        assert writer._meta("schema_version") == "2"
        assert {"cpu_wall_ratio", "load_average"} <= writer._columns("final")
        assert {"prev_steps", "trivial_return"} <= writer._columns("thresholds")
        assert writer.final_metrics() == old_finals  # old rows: NULL in the new columns
        assert writer.thresholds() == old_thresholds
        # a new run of the migrated store records the new fields
        writer.register_runs([RunRecord("new", "N", "e", "DQN", 9, 0, {}, None, {"k": 9})])
        attempt = writer.claim_run("new", None)
        writer.add_eval("new", attempt, _point("new", 0))
        final = replace(_final("new"), cpu_wall_ratio=0.5, load_average=3.0)
        record = ThresholdRecord("new", 0.25, 1.0, True, 0, 0, 0, 0, None, 2.0)
        writer.finish_run("new", attempt, final, [record])
    with Store(run_dir) as reader:
        assert reader.final_metrics()["new"].cpu_wall_ratio == 0.5
        assert reader.thresholds()["new"][0].trivial_return == 2.0
        assert reader.final_metrics()[run.run_id] == old_finals[run.run_id]


def test_any_write_migrates_a_v1_store(tmp_path):
    run_dir = _v1_copy(tmp_path)
    with Store(run_dir) as store:  # opened to read, then written to (as a worker's store is)
        store.begin_session("es-bench run x.yaml", {})
        assert store.schema_version == 2 and "prev_steps" in store._columns("thresholds")


def test_a_newer_schema_is_refused(tmp_path):
    with Store(tmp_path, create=True) as s:
        s._conn.execute("UPDATE meta SET value = '3' WHERE key = 'schema_version'")
    with pytest.raises(ConfigError, match="results store schema 3, this es_bench reads 1 to 2"):
        Store(tmp_path)


@pytest.mark.parametrize("name", sorted(p.name for p in SHIPPED.iterdir()) if SHIPPED.is_dir() else [])
def test_shipped_v1_stores_keep_their_run_ids_and_protocol_hash(name):
    """Keys added since (geometric schedule, threshold definition, trivial) change no old id."""
    from es_bench.protocols.study.loader import load_protocol
    from es_bench.protocols.study.plan import expand, protocol_hash, resolve_thresholds

    loaded = load_protocol(SHIPPED / name / "protocol.yaml")
    thresholds = resolve_thresholds(loaded.protocol)
    with Store(SHIPPED / name) as reader:
        assert {r.run_id for r in reader.runs()} == {r.run_id for r in expand(loaded.protocol, thresholds)}
        assert reader._meta("protocol_hash") == protocol_hash(loaded.protocol, thresholds)
