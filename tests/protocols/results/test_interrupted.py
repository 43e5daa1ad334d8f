"""A run left ``running`` by a dead ``es-bench run`` reads as interrupted; a live one as running."""

from __future__ import annotations

from support import faulty_envs
from support.cli_process import finish, kill_9, start_run, wait_until
from support.protocol_helpers import write

from es_bench.protocols.execution.runner import run_dir_lock
from es_bench.protocols.results.loading import load_results
from es_bench.protocols.results.report import write_report
from es_bench.protocols.results.terminal import summary_table
from es_bench.protocols.store import RunRecord, Store, lock_held


def _store_with_two_running_runs(run_dir) -> None:
    """Session 1 claimed run a and died; session 2 claimed run b (it may be alive or not)."""
    with Store(run_dir, create=True) as store:
        store.register_runs(
            [
                RunRecord("a", "es seed=0", "es", "ESAlgo", 0, 0, {}, None, {}),
                RunRecord("b", "es seed=1", "es", "ESAlgo", 1, 0, {}, None, {}),
            ]
        )
        first = store.begin_session("es-bench run p.yaml", {})
        store.claim_run("a", first)
        second = store.begin_session("es-bench run p.yaml", {})
        store.claim_run("b", second)


def _statuses(run_dir) -> dict[str, str]:
    return {r.label: r.status for g in load_results(run_dir).groups for r in g.unfinished}


def test_running_runs_without_a_lock_holder_are_interrupted(tmp_path):
    _store_with_two_running_runs(tmp_path)
    assert lock_held(tmp_path) is False
    assert _statuses(tmp_path) == {"es seed=0": "interrupted", "es seed=1": "interrupted"}
    text = write_report(tmp_path).read_text(encoding="utf-8")
    assert "| es seed=0 | interrupted (rerun to resume) | 1 |  |" in text
    assert "| es seed=1 | interrupted (rerun to resume) | 1 |  |" in text
    summary = summary_table(tmp_path)
    head = "interrupted (rerun to resume), their es-bench run was stopped or killed:"
    listed = head + "\n  es seed=0\n  es seed=1"
    assert listed in summary


def test_while_the_lock_is_held_the_newest_sessions_run_is_running(tmp_path):
    _store_with_two_running_runs(tmp_path)
    with run_dir_lock(tmp_path):
        assert lock_held(tmp_path) is True
        # a: claimed by session 1, which is not the one holding the lock (the newest, 2)
        assert _statuses(tmp_path) == {"es seed=0": "interrupted", "es seed=1": "running"}
        text = write_report(tmp_path).read_text(encoding="utf-8")
        assert "| es seed=1 | running | 1 |  |" in text
    assert lock_held(tmp_path) is False
    assert _statuses(tmp_path)["es seed=1"] == "interrupted"


HANG = """\
name: interrupted
env: {{id: {env_id}, kwargs: {{fault: hang, at_total_step: 50}}}}
seeds: [0]
budget: {{timesteps: 400}}
eval: {{every_steps: 200, episodes: 2}}
threshold: {{fraction: 0.25, reference: {{random: 20, optimal: 500}}}}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {{learning_starts: 100, buffer_size: 1000}}
    policy_kwargs: {{net_arch: [16]}}
"""


def test_a_kill_9_of_es_bench_run_leaves_an_interrupted_run(tmp_path):
    """A real ``es-bench run`` hung in its env: running while alive, interrupted once killed."""
    path = write(tmp_path, HANG.format(env_id=faulty_envs.ENV_ID))
    out = tmp_path / "run"
    proc = start_run(path, out, env={"ES_BENCH_STALL_TIMEOUT_SECONDS": "600"})

    def claimed() -> bool:
        try:
            with Store(out, readonly=True) as store:
                return [r.status for r in store.runs()] == ["running"]
        except Exception:  # not created yet
            return False

    try:
        wait_until(proc, claimed)
        assert _statuses(out) == {"dqn seed=0": "running"}
    finally:
        if proc.poll() is None:
            kill_9(proc)
        else:
            finish(proc)
    with Store(out, readonly=True) as store:
        assert [r.status for r in store.runs()] == ["running"]  # the store itself is unchanged
    assert _statuses(out) == {"dqn seed=0": "interrupted"}
    report = write_report(out).read_text(encoding="utf-8")
    assert "| dqn seed=0 | interrupted (rerun to resume) | 1 |  |" in report
