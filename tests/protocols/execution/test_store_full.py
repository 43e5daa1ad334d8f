"""A store that cannot be written mid-run (a full disk) stops ``es-bench run``: exit 2, one line."""

from __future__ import annotations

import pytest
from support import full_disk
from support.cli_process import finish, start_run
from support.protocol_helpers import write

from es_bench.cli import main
from es_bench.protocols.store import Store

PROTOCOL = """\
name: full-disk
env: {id: CartPole-v1}
seeds: [0, 1, 2]
budget: {timesteps: 400}
eval: {every_steps: 200, episodes: 2}
threshold: {fraction: 0.25, reference: {random: 20, optimal: 500}}
executor: {checkpoint_every_seconds: null}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 100, buffer_size: 1000}
    policy_kwargs: {net_arch: [16]}
"""


def _check_stopped(out, err: str, max_running: int) -> None:
    """One line on stderr; finished runs kept, none failed or retried, the held ones left running."""
    assert err.strip().splitlines() == [f"es-bench: error: {full_disk.MESSAGE}"]
    with Store(out, readonly=True) as store:
        runs = store.runs()
        statuses = sorted(r.status for r in runs)
        assert "failed" not in statuses  # not taken for a run failure, not retried
        assert all(r.attempts <= 1 for r in runs)
        finished = [r.run_id for r in runs if r.status == "finished"]
        assert len(finished) >= 1 and set(store.final_metrics()) == set(finished)  # kept
        assert 1 <= statuses.count("running") <= max_running


def test_jobs_1_stops_with_exit_2_and_keeps_the_finished_run(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(Store, "add_eval", full_disk._add_eval_on_a_full_disk)
    path = write(tmp_path, PROTOCOL)
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-report", "--quiet"]) == 2
    _check_stopped(out, capsys.readouterr().err, max_running=1)
    with Store(out, readonly=True) as store:
        assert sorted(r.status for r in store.runs()) == ["finished", "pending", "running"]


@pytest.mark.slow
def test_jobs_2_a_workers_store_error_stops_the_session(tmp_path):
    path = write(tmp_path, PROTOCOL)
    out = tmp_path / "run"
    proc = start_run(path, out, "--jobs", "2", env={full_disk.ENV: "1"})
    code, _, err = finish(proc, timeout=600)
    assert code == 2, err[-2000:]
    _check_stopped(out, err, max_running=2)
