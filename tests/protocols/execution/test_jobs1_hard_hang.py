"""``--jobs 1``: a hang that swallows its watchdog ends ``es-bench run`` instead of blocking it for good."""

from __future__ import annotations

import time

from support import faulty_envs
from support.cli_process import finish, start_run
from support.protocol_helpers import write

from es_bench.protocols.store import Store

PROTOCOL = """\
name: hard-hang
env: {{id: {env_id}, kwargs: {{fault: hang_hard, on_seed: 1, at_step: 20}}}}
seeds: [0, 1, 2]
budget: {{timesteps: 400}}
eval: {{every_steps: 200, episodes: 2}}
threshold: {{fraction: 0.25, reference: {{random: 20, optimal: 500}}}}
executor: {{stall_timeout_seconds: 2, attempts: 2, checkpoint_every_seconds: null}}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {{learning_starts: 100, buffer_size: 1000}}
    policy_kwargs: {{net_arch: [16]}}
"""


def test_a_hard_hang_at_jobs_1_fails_its_run_and_stops_the_session(tmp_path):
    path = write(tmp_path, PROTOCOL.format(env_id=faulty_envs.ENV_ID))
    out = tmp_path / "run"
    started = time.monotonic()
    code, _, err = finish(start_run(path, out, "--jobs", "1"), timeout=600)
    took = time.monotonic() - started
    assert code == 1, err[-2000:]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    assert lines[0].startswith("es-bench: error: dqn seed=1: no progress for 2.")
    assert "(stall timeout 2 s, ES_BENCH_STALL_TIMEOUT_SECONDS)" in lines[0]
    assert "the run ignored its watchdog for 5 s; it is marked failed and this es-bench run stops" in lines[0]
    with Store(out, readonly=True) as store:
        runs = {r.seed: r for r in store.runs()}
    assert (runs[0].status, runs[0].attempts) == ("finished", 1)  # kept
    assert (runs[1].status, runs[1].attempts) == ("failed", 1)
    assert runs[1].error.startswith("dqn seed=1: no progress for 2.")
    assert runs[2].status == "pending"
    assert took < 300  # bounded: stall timeout + grace, not an hour of sleep
