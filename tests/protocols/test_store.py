"""The SQLite store: write protocol, attempts, atomic finish, read API."""

from __future__ import annotations

import sqlite3

import pytest

from es_bench.errors import ConfigError
from es_bench.protocols.store import (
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
