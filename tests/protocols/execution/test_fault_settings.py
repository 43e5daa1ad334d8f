"""The fault guards as protocol keys (``executor:``): validated, overridden by the environment, in no hash."""

from __future__ import annotations

import pytest
from support import faulty_envs
from support.protocol_helpers import BASE, write

from es_bench.cli import main
from es_bench.protocols.execution.faults import ENV_VARS, FaultSettings
from es_bench.protocols.execution.runner import plan_protocol
from es_bench.protocols.store import Store
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import protocol_hash

GUARDS = "stall_timeout_seconds: 30, run_timeout_seconds: 600, attempts: 3, checkpoint_every_seconds: 0"


@pytest.fixture(autouse=True)
def _no_fault_env(monkeypatch):
    for name in ENV_VARS:
        monkeypatch.delenv(name, raising=False)


def _executor(tmp_path, keys: str):
    text = BASE.replace("executor: {jobs: 1}", f"executor: {{jobs: 1, {keys}}}")
    return load_protocol(write(tmp_path, text)).protocol.executor


def test_protocol_keys_then_environment_precedence(tmp_path):
    executor = _executor(tmp_path, GUARDS)
    assert FaultSettings.from_protocol(executor, {}) == FaultSettings(30.0, 600.0, 3, 0.0)
    env = {"ES_BENCH_STALL_TIMEOUT_SECONDS": "off", "ES_BENCH_RUN_ATTEMPTS": "1"}
    assert FaultSettings.from_protocol(executor, env) == FaultSettings(None, 600.0, 1, 0.0)
    off = _executor(tmp_path, "stall_timeout_seconds: null, checkpoint_every_seconds: null")
    assert FaultSettings.from_protocol(off, {}) == FaultSettings(None, None, 2, None)
    # unset keys: the defaults, as before the keys existed
    assert FaultSettings.from_protocol(_executor(tmp_path, "kind: local"), {}) == FaultSettings()


def test_the_keys_change_no_run_id_and_no_protocol_hash(tmp_path):
    def ids_and_hash(text: str):
        loaded = load_protocol(write(tmp_path, text))
        specs, thresholds = plan_protocol(loaded)
        return [s.run_id for s in specs], protocol_hash(loaded.protocol, thresholds)

    plain = ids_and_hash(BASE)
    guarded = ids_and_hash(BASE.replace("executor: {jobs: 1}", f"executor: {{jobs: 1, {GUARDS}}}"))
    assert guarded == plain


@pytest.mark.parametrize(
    ("keys", "message"),
    [
        ("stall_timeout_seconds: 0", "executor.stall_timeout_seconds: must be > 0.0, got 0"),
        ("run_timeout_seconds: .inf", "executor.run_timeout_seconds: expected a finite number, got inf"),
        ("attempts: 0", "executor.attempts: must be > 0, got 0"),
        ("attempts: 1.5", "executor.attempts: expected an integer, got 1.5"),
        ("checkpoint_every_seconds: -1", "executor.checkpoint_every_seconds: must be >= 0.0, got -1"),
    ],
)
def test_bad_values_are_one_line_exit_2(tmp_path, capsys, keys, message):
    text = BASE.replace("executor: {jobs: 1}", f"executor: {{jobs: 1, {keys}}}")
    assert main(["validate", str(write(tmp_path, text))]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


HUNG = """\
name: guarded
env: {{id: {env_id}, kwargs: {{fault: hang, at_total_step: 20}}}}
seeds: [0]
budget: {{timesteps: 400}}
eval: {{every_steps: 200, episodes: 2}}
threshold: {{fraction: 0.25, reference: {{random: 20, optimal: 500}}}}
executor: {{stall_timeout_seconds: 2, attempts: 1, checkpoint_every_seconds: null}}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {{learning_starts: 100, buffer_size: 1000}}
    policy_kwargs: {{net_arch: [16]}}
"""


def test_es_bench_run_uses_the_protocols_guards(tmp_path):
    """A 2 s stall timeout and a single attempt, from the protocol alone."""
    path = write(tmp_path, HUNG.format(env_id=faulty_envs.ENV_ID))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-report", "--quiet"]) == 1
    with Store(out, readonly=True) as store:
        (run,) = store.runs()
    assert (run.status, run.attempts) == ("failed", 1)
    assert run.error.startswith("RunTimeout: no progress for 2.")
    assert not (out / "checkpoints").exists()
