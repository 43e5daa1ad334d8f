"""Kill stress: ``kill -9`` an ``es-bench run`` at ten random moments, resume, and lose nothing.

After every kill each run finished so far stays finished exactly as it was (same attempt, same
finishing time, same rows); once resumed to the end, every run is finished exactly once and the
store's results equal those of one uninterrupted run. Checkpoints are off (the protocol's
``executor.checkpoint_every_seconds: null``), so an interrupted DQN run starts from zero and is
the same bits as an uninterrupted one.
"""

from __future__ import annotations

import random
import shutil
import time

import pytest
from support.cli_process import finish, kill_9, start_run
from support.protocol_helpers import write

from es_bench.cli import main
from es_bench.protocols.store import Store

PROTOCOL = """\
name: kill-stress
env: {id: CartPole-v1}
seeds: [0, 1, 2, 3, 4, 5]
budget: {timesteps: 600}
eval: {every_steps: 200, episodes: 2}
threshold: {fraction: 0.25, reference: {random: 20, optimal: 500}}
executor: {checkpoint_every_seconds: null}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 1000, train_freq: 2}
    policy_kwargs: {net_arch: [16]}
"""
KILLS = 10


def _results(out) -> dict[str, tuple]:
    """Per run: its curve (steps, returns) and final return, steps and thresholds: no clock values."""
    with Store(out, readonly=True) as store:
        finals = store.final_metrics()
        thresholds = store.thresholds()
        return {
            r.run_id: (
                tuple(
                    (p.eval_index, p.timesteps, p.return_mean, tuple(p.returns))
                    for p in store.curve(r.run_id)
                ),
                finals[r.run_id].final_return_mean,
                finals[r.run_id].timesteps,
                tuple((t.fraction, t.reached, t.steps) for t in thresholds.get(r.run_id, [])),
            )
            for r in store.runs()
            if r.run_id in finals
        }


def _sessions(out) -> int:
    """Sessions begun in the store so far (0 before it exists)."""
    if not (out / "store.sqlite").exists():
        return 0
    try:
        with Store(out, readonly=True) as store:
            return len(store.sessions())
    except Exception:  # killed before the store got its tables
        return 0


def _finished(out) -> dict[str, tuple]:
    """Finished runs: (attempts, session, finished_at), read as another process would."""
    if not (out / "store.sqlite").exists():
        return {}
    try:
        with Store(out, readonly=True) as store:
            return {
                r.run_id: (r.attempts, r.session_id, r.finished_at)
                for r in store.runs(status="finished")
            }
    except Exception:  # killed before the store got its tables
        return {}


def _finished_in_a_copy(out, dest) -> set[str]:
    """Finished runs in a copy of ``store.sqlite`` alone (no ``-wal``/``-shm``), taken now."""
    source = out / "store.sqlite"
    if not source.exists():
        return set()
    dest.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(source, dest / "store.sqlite")
    return set(_finished(dest))


@pytest.mark.slow
@pytest.mark.parametrize("jobs", [1, 2])
def test_ten_kills_then_resume_lose_nothing_and_change_nothing(tmp_path, jobs, capsys):
    path = write(tmp_path, PROTOCOL)
    reference = tmp_path / "reference"
    assert main(["run", str(path), "--out", str(reference), "--quiet", "--no-report"]) == 0
    expected = _results(reference)
    assert len(expected) == 6

    rng = random.Random(1234 + jobs)
    out = tmp_path / "killed"
    seen: dict[str, tuple] = {}
    moments = []
    for i in range(KILLS):
        delay = rng.uniform(0.0, 8.0)
        proc = start_run(path, out, "--jobs", str(jobs))
        # a random moment of the session: from its start (store open, runs registered) on
        deadline = time.monotonic() + 300
        while _sessions(out) <= i and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(delay)
        if proc.poll() is None:
            kill_9(proc)
        else:
            finish(proc)
        moments.append(round(delay, 1))  # seconds after the session began
        copied = _finished_in_a_copy(out, tmp_path / f"copy-{i}")  # what `cp store.sqlite` keeps
        now = _finished(out)
        assert set(now) <= copied, f"a copy of store.sqlite alone lost finished runs {set(now) - copied}"
        for run_id, state in seen.items():  # a finished run is never touched again
            assert now.get(run_id) == state, f"finished run {run_id} changed after a kill"
        seen = now
    before_resume = len(seen)
    code, _, err = finish(start_run(path, out, "--jobs", str(jobs)), timeout=600)
    assert code == 0, err[-2000:]

    final = _finished(out)
    assert len(final) == 6 and all(final[k] == v for k, v in seen.items())
    with Store(out, readonly=True) as store:
        con = store._conn
        assert con.execute("SELECT COUNT(*) FROM final").fetchone()[0] == 6  # finished once each
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        attempts = sorted(r.attempts for r in store.runs())
        sessions = len(store.sessions())
    assert _results(out) == expected  # the same results as the uninterrupted run
    with capsys.disabled():
        print(
            f"\nkill stress --jobs {jobs}: {KILLS} kills at {moments} s into a session, "
            f"{before_resume}/6 runs finished before the resume, {sessions} sessions, "
            f"attempts per run {attempts}"
        )
