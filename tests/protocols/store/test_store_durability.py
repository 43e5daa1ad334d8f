"""Durable results: store.sqlite alone holds every finished run, backups, damaged WALs reported."""

from __future__ import annotations

import os
import shutil
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from support.protocol_helpers import write

from es_bench.cli import main
from es_bench.protocols.results.report import atomic_figure
from es_bench.protocols.store import (
    CurvePoint,
    FinalMetrics,
    RunRecord,
    Store,
    StoreError,
    ThresholdRecord,
    write_atomic,
)
from es_bench.protocols.store.backup import wal_damage

RUN_IDS = ("a", "b", "c")


def _point(run_id: str, i: int) -> CurvePoint:
    return CurvePoint(run_id, i, "train", 100 * i, 1.0 * i, 2.0 * i, 3.0 * i, 1.0, 0.5, 2, 7.0, (0.5, 1.5))


def _finish(store: Store, run_id: str, evals: int = 3) -> None:
    attempt = store.claim_run(run_id, None)
    for i in range(evals):
        store.add_eval(run_id, attempt, _point(run_id, i))
    final = FinalMetrics(run_id, 1.0, 0.5, 200, 2.0, 4.0, 6.0, 0, 0.0, 1.0, 1.0, evals, "timesteps")
    store.finish_run(run_id, attempt, final, [ThresholdRecord(run_id, 0.25, 1.0, True, 0.0, 0, 0.0, 0)])


def _new_store(folder: Path) -> Store:
    store = Store(folder, create=True)
    store.init_protocol(name="p", protocol_hash="h", yaml_text="name: p\n", resolved={}, source_path="p.yaml")
    store.register_runs(
        RunRecord(r, r.upper(), "e", "DQN", i, 0, {}, None, {"k": i}) for i, r in enumerate(RUN_IDS)
    )
    return store


def _finished(folder: Path) -> set[str]:
    with Store(folder, readonly=True) as store:
        return {r.run_id for r in store.runs(status="finished")}


def _copy_store_only(live: Path, dest: Path) -> Path:
    """What survives of a run directory when only store.sqlite is copied (or committed)."""
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy(live / "store.sqlite", dest / "store.sqlite")
    return dest


# ------------------------------------------------------------------------- checkpoint per run


def test_store_sqlite_alone_holds_a_finished_run_while_the_writer_is_open(tmp_path):
    live = tmp_path / "live"
    with _new_store(live) as store:
        _finish(store, "a")
        assert (live / "store.sqlite-wal").stat().st_size > 0  # still open: a WAL exists
        copy = _copy_store_only(live, tmp_path / "copy")  # as a kill -9 now would leave it
        _finish(store, "b")
        copy_b = _copy_store_only(live, tmp_path / "copy_b")
    assert _finished(copy) == {"a"}
    assert _finished(copy_b) == {"a", "b"}
    with Store(copy, readonly=True) as reader:
        assert len(reader.curve("a")) == 3 and set(reader.final_metrics()) == {"a"}


def test_without_the_checkpoint_the_copy_would_lose_the_run(tmp_path, monkeypatch):
    """The control: the test above fails if finish_run does not checkpoint."""
    monkeypatch.setattr(Store, "checkpoint", lambda self, truncate=False: False)
    live = tmp_path / "live"
    with _new_store(live) as store:
        _finish(store, "a")
        copy = _copy_store_only(live, tmp_path / "copy")
    try:
        lost = "a" not in _finished(copy)
    except StoreError:  # not even the tables made it into store.sqlite
        lost = True
    assert lost


PROTOCOL = """\
name: durable
env: {id: CartPole-v1}
seeds: [0, 1, 2]
budget: {timesteps: 2000}
eval: {every_steps: 250, episodes: 2}
threshold: {fraction: 0.25, reference: {random: 20, optimal: 500}}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 2000, train_freq: 2}
    policy_kwargs: {net_arch: [16]}
"""


def _progress(db: Path) -> tuple[int, int]:
    """(finished runs, eval rows of running runs), read as another process would."""
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            finished = con.execute("SELECT COUNT(*) FROM runs WHERE status='finished'").fetchone()[0]
            partial = con.execute(
                "SELECT COUNT(*) FROM curve JOIN runs USING (run_id) WHERE status='running'"
            ).fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0, 0
    return finished, partial


def test_kill_9_leaves_every_finished_run_in_store_sqlite_alone(tmp_path):
    path = write(tmp_path, PROTOCOL)
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "es_bench.cli", "run", str(path), "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline:  # a run finished, the next is half-way through
            finished, partial = _progress(out / "store.sqlite")
            if finished >= 1 and partial >= 2:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.05)
        else:
            pytest.fail("the run never got half-way")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    copy = _copy_store_only(out, tmp_path / "copy")
    with_wal = _finished(out)
    assert with_wal and _finished(copy) == with_wal


def test_a_session_ends_with_an_empty_wal(tmp_path):
    path = write(tmp_path, PROTOCOL.replace("seeds: [0, 1, 2]", "seeds: [0]").replace("2000}", "500}"))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-report"]) == 0
    wal = out / "store.sqlite-wal"
    assert not wal.exists() or wal.stat().st_size == 0
    assert len(_finished(_copy_store_only(out, tmp_path / "copy"))) == 1


# ------------------------------------------------------------------------------------ backup


def test_backup_is_consistent_and_self_contained(tmp_path, monkeypatch):
    monkeypatch.setattr(Store, "checkpoint", lambda self, truncate=False: False)  # all in the WAL
    live = tmp_path / "live"
    dest = tmp_path / "backup.sqlite"
    with _new_store(live) as store:
        _finish(store, "a")
        _finish(store, "b")
        with Store(live, readonly=True) as reader:
            reader.backup(dest)
    assert dest.read_bytes()[18] == 1  # rollback journal: one file holds everything
    assert not Path(f"{dest}-wal").exists()
    assert _finished(dest) == {"a", "b"}
    assert not [p for p in tmp_path.iterdir() if ".tmp-" in p.name]


def test_backup_command_and_report_of_the_copy(tmp_path, capsys):
    live = tmp_path / "live"
    with _new_store(live) as store:
        _finish(store, "a")
    dest = tmp_path / "copy.sqlite"
    assert main(["backup", str(live), str(dest)]) == 0
    out = capsys.readouterr().out
    assert f"backup: {dest} (3 runs, 1 finished)" in out
    assert _finished(dest) == {"a"}


# ---------------------------------------------------------------------------- damaged WALs


@pytest.fixture
def crashed(tmp_path, monkeypatch) -> Path:
    """A store as a kill -9 leaves it: three finished runs that live only in its WAL."""
    live = tmp_path / "live"
    with monkeypatch.context() as m:
        m.setattr(Store, "checkpoint", lambda self, truncate=False: False)
        with _new_store(live) as store:
            store._conn.execute("PRAGMA wal_autocheckpoint = 0")
            for run_id in RUN_IDS:
                _finish(store, run_id, evals=20)
            dest = tmp_path / "crashed"
            dest.mkdir()
            for name in ("store.sqlite", "store.sqlite-wal"):
                shutil.copy(live / name, dest / name)
    return dest


def _frame_size(db: Path) -> int:
    return 24 + int.from_bytes(Path(f"{db}-wal").read_bytes()[8:12], "big")


def _flip(path: Path, offset: int) -> None:
    data = bytearray(path.read_bytes())
    data[offset] ^= 0xFF
    path.write_bytes(bytes(data))


def test_an_intact_wal_is_recovered(crashed):
    assert wal_damage(crashed / "store.sqlite") is None
    assert _finished(crashed) == set(RUN_IDS)


def test_a_torn_last_frame_is_not_called_damage(crashed):
    wal = crashed / "store.sqlite-wal"
    data = wal.read_bytes()
    wal.write_bytes(data[: len(data) - _frame_size(crashed / "store.sqlite") // 2])  # a crash mid-write
    assert wal_damage(crashed / "store.sqlite") is None
    assert _finished(crashed) >= {"a", "b"}


@pytest.mark.parametrize(
    ("where", "reason"),
    [("frame", "committed transactions after it would be dropped"), ("header", "header")],
)
@pytest.mark.parametrize("mode", ["readonly", "create"])
def test_a_damaged_wal_is_reported_not_rolled_back(crashed, where, reason, mode, capsys):
    db = crashed / "store.sqlite"
    wal = crashed / "store.sqlite-wal"
    _flip(wal, 32 + 3 * _frame_size(db) + 100 if where == "frame" else 20)
    sqlite_sees = sqlite3.connect(f"file:{db}?mode=ro", uri=True)  # SQLite alone: silent loss
    try:
        silently = sqlite_sees.execute("SELECT count(*) FROM sqlite_master").fetchone()[0] == 0 or (
            sqlite_sees.execute("SELECT count(*) FROM runs WHERE status='finished'").fetchone()[0] < 3
        )
    except sqlite3.Error:
        silently = True
    finally:
        sqlite_sees.close()
    assert silently
    before = {p.name: p.read_bytes() for p in crashed.iterdir()}
    with pytest.raises(StoreError, match="write-ahead log is damaged") as info:
        Store(crashed, readonly=mode == "readonly", create=mode == "create")
    assert reason in str(info.value) and "move store.sqlite-wal aside" in str(info.value)
    assert {p.name: p.read_bytes() for p in crashed.iterdir() if p.name in before} == before  # not reset
    assert main(["report", str(crashed)]) == 2
    err = capsys.readouterr().err
    assert "write-ahead log is damaged" in err and len(err.strip().splitlines()) == 1


def test_moving_a_damaged_wal_aside_goes_on_without_it(crashed):
    db = crashed / "store.sqlite"
    _flip(crashed / "store.sqlite-wal", 32 + 3 * _frame_size(db) + 100)
    (crashed / "store.sqlite-wal").rename(crashed.parent / "damaged-wal")
    with pytest.raises(StoreError, match="not an es_bench results store"):  # all lived in the WAL
        Store(crashed, readonly=True)


# ----------------------------------------------------------------------------- atomic writes


def test_write_atomic_replaces_whole_files(tmp_path):
    path = tmp_path / "report.md"
    path.write_text("old\n")
    write_atomic(path, "new\n")
    assert path.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]
    with pytest.raises(OSError):
        write_atomic(tmp_path / "missing" / "x.md", "x")


def test_a_figure_that_fails_to_draw_leaves_the_old_one(tmp_path):
    path = tmp_path / "curves_steps.png"
    path.write_bytes(b"old png")

    def draw(tmp: Path) -> None:
        tmp.write_bytes(b"half a png")
        raise RuntimeError("matplotlib fell over")

    with pytest.raises(RuntimeError):
        atomic_figure(path, draw)
    assert path.read_bytes() == b"old png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["curves_steps.png"]
