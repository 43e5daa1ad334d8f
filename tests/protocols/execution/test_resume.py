"""Resume after ``kill -9``: finished runs are kept, interrupted ones redone, nothing duplicated."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from support.cli_process import child_pids
from support.protocol_helpers import write

from es_bench.cli import main
from es_bench.protocols.store import Store

PROTOCOL = """\
name: resume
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
    """(finished runs, eval rows of unfinished runs), read as another process would."""
    if not db.exists():
        return 0, 0
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            finished = con.execute("SELECT COUNT(*) FROM runs WHERE status='finished'").fetchone()[0]
            partial = con.execute(
                "SELECT COUNT(*) FROM curve JOIN runs USING (run_id) WHERE status='running'"
            ).fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:  # tables not created yet
        return 0, 0
    return finished, partial


def _wait_for_progress(
    proc: subprocess.Popen, db: Path, ready: Callable[[int, int], bool], timeout_s: float
) -> None:
    """Poll the store until ``ready(finished, partial)`` holds; fail if the process dies first."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if ready(*_progress(db)):
            return
        assert proc.poll() is None, proc.stderr.read().decode()
        time.sleep(0.05)
    pytest.fail("the run never got half-way")


def _assert_exited(pids: list[int]) -> None:
    """Each pid is gone or a zombie (its parent has not reaped it yet)."""
    time.sleep(0.5)
    for pid in pids:
        stat = Path(f"/proc/{pid}/stat")
        assert not stat.exists() or stat.read_text().split(") ")[1][0] == "Z", f"worker {pid} left running"


@pytest.mark.parametrize("jobs", [1, 2])
def test_kill_9_then_resume(tmp_path, jobs):
    path = write(tmp_path, PROTOCOL)
    out = tmp_path / "run"
    db = out / "store.sqlite"
    cmd = [
        sys.executable,
        "-m",
        "es_bench.cli",
        "run",
        str(path),
        "--out",
        str(out),
        "--jobs",
        str(jobs),
        "--quiet",
        "--no-report",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    workers: list[int] = []
    try:
        # kill once a run has finished and another is half-way through its curve
        _wait_for_progress(proc, db, lambda finished, partial: finished >= 1 and partial >= 2, 120)
        workers = child_pids(proc.pid) if jobs > 1 else []
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    # workers die with their parent (PR_SET_PDEATHSIG): nobody keeps writing
    _assert_exited(workers)

    with Store(out) as store:
        before = {r.run_id: r for r in store.runs()}
        done_before = {k for k, r in before.items() if r.status == "finished"}
        interrupted = {k for k, r in before.items() if r.status == "running"}
        kept_curves = {k: store.curve(k) for k in done_before}
    assert done_before and interrupted

    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-report"]) == 0

    with Store(out) as store:
        runs = {r.run_id: r for r in store.runs()}
        assert set(runs) == set(before) and len(runs) == 3
        assert all(r.status == "finished" for r in runs.values())
        for k in done_before:  # never redone, never lost
            assert runs[k].attempts == 1 and runs[k].session_id == 1
            assert store.curve(k) == kept_curves[k]
        for k in interrupted:  # redone from scratch in the second session
            assert runs[k].attempts == 2 and runs[k].session_id == 2
        for k in runs:
            curve = store.curve(k)
            assert [p.eval_index for p in curve] == list(range(len(curve)))
            assert [p.timesteps for p in curve] == list(range(0, 2001, 250))
        assert set(store.final_metrics()) == set(runs)
        assert all(len(v) == 1 for v in store.thresholds().values())
        con = store._conn
        assert con.execute("SELECT COUNT(*) FROM final").fetchone()[0] == 3
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"


def test_sigterm_stops_with_one_line_and_resumes(tmp_path):
    """`kill PID` (SIGTERM) stops a run like Ctrl-C: one line, exit 143, its workers gone, resumable."""
    path = write(tmp_path, PROTOCOL)
    out = tmp_path / "run"
    db = out / "store.sqlite"
    cmd = [sys.executable, "-m", "es_bench.cli", "run", str(path), "--out", str(out), "--jobs", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        # a run part-way through its curve
        _wait_for_progress(proc, db, lambda _finished, partial: partial >= 2, 300)
        workers = child_pids(proc.pid)
        os.kill(proc.pid, signal.SIGTERM)
        code = proc.wait(timeout=30)
        err = proc.stderr.read().decode()
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.stderr.close()
    assert code == 143
    assert "es-bench: stopped by SIGTERM; rerun the same command to resume" in err
    assert "Traceback" not in err
    _assert_exited(workers)
    with Store(out) as store:
        assert "running" in {r.status for r in store.runs()}
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-report"]) == 0
    with Store(out) as store:
        assert {r.status for r in store.runs()} == {"finished"}


def test_fresh_starts_over(tmp_path):
    path = write(tmp_path, PROTOCOL.replace("seeds: [0, 1, 2]", "seeds: [0]").replace("2000}", "500}"))
    out = tmp_path / "run"
    args = ["run", str(path), "--out", str(out), "--quiet", "--no-report"]
    assert main(args) == 0
    assert main([*args, "--fresh"]) == 0
    with Store(out) as store:
        assert len(store.sessions()) == 1
        assert [r.attempts for r in store.runs()] == [1]


def test_second_invocation_is_locked_out(tmp_path, capsys):
    from es_bench.protocols.execution.runner import run_dir_lock

    path = write(tmp_path, PROTOCOL)
    out = tmp_path / "run"
    with run_dir_lock(out):
        # flock locks belong to the open file description: a second open conflicts, even here
        code = main(["run", str(path), "--out", str(out), "--quiet", "--no-report"])
    assert code == 2
    assert "another es-bench run" in capsys.readouterr().err


def test_only_fills_a_store_in_stages(tmp_path, capsys):
    """`--only ENTRY` runs that entry; the others stay pending until a later call runs them."""
    from support.protocol_helpers import BASE

    path = write(tmp_path, BASE.replace("seeds: [0, 1]", "seeds: [0]"))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-report", "--only", "dqn"]) == 0
    with Store(out) as store:
        status = {(r.entry, r.status) for r in store.runs()}
    assert status == {("dqn", "finished"), ("ppo", "pending")}
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-report"]) == 0
    with Store(out) as store:
        runs = store.runs()
    assert {r.status for r in runs} == {"finished"} and len(runs) == 3
    assert {r.entry: r.attempts for r in runs if r.entry == "dqn"} == {"dqn": 1}  # not redone


def test_a_finished_selection_records_no_session(tmp_path, capsys):
    """Running a selection whose runs are all finished runs nothing and records no session."""
    path = write(tmp_path, PROTOCOL.replace("seeds: [0, 1, 2]", "seeds: [0]").replace("2000}", "500}"))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-report"]) == 0
    capsys.readouterr()
    assert main(["run", str(path), "--out", str(out), "--no-report", "--only", "dqn"]) == 0
    assert "all 1 selected runs are finished; nothing to run" in capsys.readouterr().err
    with Store(out) as store:
        assert len(store.sessions()) == 1
        assert [r.attempts for r in store.runs()] == [1]


def test_only_with_an_unknown_entry_is_one_line(tmp_path, capsys):
    from support.protocol_helpers import BASE

    path = write(tmp_path, BASE)
    assert main(["run", str(path), "--out", str(tmp_path / "run"), "--quiet", "--only", "dqn,sac"]) == 2
    err = capsys.readouterr().err
    assert "--only names no algorithm entry of this protocol: got sac; its entries are dqn, ppo" in err
    assert "Traceback" not in err
