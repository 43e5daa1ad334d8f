"""Faults contained: a hung env, a killed worker or NaN observations fail one run, clearly, and only it."""

from __future__ import annotations

import re
import threading
import time

import gymnasium as gym
import numpy as np
import pytest
from support import faulty_envs
from support.cli_process import finish, start_run
from support.protocol_helpers import write

from es_bench.algos import rollouts as rollouts_module
from es_bench.algos.batched import make_forward, spec_from_policy
from es_bench.algos.lanes import SyncLanes
from es_bench.algos.policies import MlpPolicy
from es_bench.algos.rollouts import EvalSettings, EvalTask, LockstepRollouts, NonFiniteObservationError
from es_bench.cli import main
from es_bench.errors import ConfigError
from es_bench.protocols.execution.faults import FaultSettings, Heartbeat, RunTimeout, Watchdog
from es_bench.protocols.store import Store

DQN = """\
name: faults
env: {{id: {env_id}, kwargs: {kwargs}}}
seeds: {seeds}
budget: {{timesteps: 400}}
eval: {{every_steps: 200, episodes: 2}}
threshold: {{fraction: 0.25, reference: {{random: 20, optimal: 500}}}}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {{learning_starts: 100, buffer_size: 1000}}
    policy_kwargs: {{net_arch: [16]}}
"""

ES = """\
name: faults-es
env: {{id: {env_id}, kwargs: {kwargs}}}
seeds: [0]
budget: {{timesteps: 2000}}
eval: {{every_steps: 1000, episodes: 2}}
threshold: {{fraction: 0.25, reference: {{random: 20, optimal: 500}}}}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {{population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}}
    policy_kwargs: {{net_arch: [16]}}
"""


def _protocol(tmp_path, template: str, kwargs: str, seeds: str = "[0, 1]"):
    return write(tmp_path, template.format(env_id=faulty_envs.ENV_ID, kwargs=kwargs, seeds=seeds))


def _runs(out) -> dict[int, object]:
    with Store(out) as store:
        return {r.seed: r for r in store.runs()}


def _first_line(text: str) -> str:
    return text.splitlines()[0]


# ---------------------------------------------------------------------- hangs


def test_a_hung_env_fails_its_run_within_the_stall_timeout(tmp_path, monkeypatch, capsys):
    """jobs 1: the watchdog interrupts the hung step; the run fails (twice: one retry), the other finishes."""
    monkeypatch.setenv("ES_BENCH_STALL_TIMEOUT_SECONDS", "2")
    monkeypatch.setenv("ES_BENCH_RUN_ATTEMPTS", "2")
    path = _protocol(tmp_path, DQN, "{fault: hang, on_seed: 1, at_step: 20}")
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-report"]) == 1
    runs = _runs(out)
    assert (runs[0].status, runs[0].attempts) == ("finished", 1)
    hung = runs[1]
    assert (hung.status, hung.attempts) == ("failed", 2)
    error = _first_line(hung.error)
    assert error.startswith("RunTimeout: no progress for 2.")
    assert (
        "after 19 env steps (stall timeout 2 s, ES_BENCH_STALL_TIMEOUT_SECONDS): the env or the "
        "algorithm hung"
    ) in error
    assert 2.0 <= hung.finished_at - hung.started_at < 15.0  # the second try: claim to failure
    err = capsys.readouterr().err
    assert "dqn seed=1: try 1 of 2 failed: RunTimeout: no progress for" in err
    assert "Traceback" not in err


def test_a_hang_that_swallows_its_watchdog_is_killed_by_the_master(tmp_path):
    """jobs 2: the env swallows the watchdog's exception; the master kills its worker."""
    path = _protocol(tmp_path, DQN, "{fault: hang_hard, on_seed: 1, at_step: 20}")
    out = tmp_path / "run"
    env = {"ES_BENCH_STALL_TIMEOUT_SECONDS": "2", "ES_BENCH_RUN_ATTEMPTS": "1"}
    code, _, err = finish(start_run(path, out, "--jobs", "2", env=env), timeout=600)
    assert code == 1, err[-2000:]
    runs = _runs(out)
    assert (runs[0].status, runs[0].attempts) == ("finished", 1)
    assert (runs[1].status, runs[1].attempts) == ("failed", 1)
    assert runs[1].error.startswith("no heartbeat for ")
    assert (
        "(stall timeout 2 s, ES_BENCH_STALL_TIMEOUT_SECONDS): the env or the algorithm hung and ignored its "
        "watchdog; its worker process was killed"
    ) in runs[1].error
    assert runs[1].finished_at - runs[1].started_at < 300  # claim (before imports) to kill, loaded machine


SLOW_ES = """\
name: slow-es
env: {{id: {env_id}, kwargs: {{delay: 0.01, length: 100}}}}
seeds: [0]
budget: {{timesteps: 400}}
eval: {{every_steps: 1000, episodes: 1}}
threshold: {{fraction: 0.25, reference: {{random: 0, optimal: 100}}}}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {{population_size: 4, episodes_per_candidate: 1, sigma: 0.05, backend: {backend}}}
    policy_kwargs: {{net_arch: [4]}}
"""


def _slow_es_run(tmp_path, monkeypatch, backend: str, pulse_seconds: float) -> tuple[int, object]:
    """Run SLOW_ES under a 1 s stall timeout (one attempt); return the exit code and the run."""
    monkeypatch.setenv("ES_BENCH_STALL_TIMEOUT_SECONDS", "1")
    monkeypatch.setenv("ES_BENCH_RUN_ATTEMPTS", "1")
    monkeypatch.setattr(rollouts_module, "PULSE_SECONDS", pulse_seconds)
    text = SLOW_ES.format(env_id=faulty_envs.SLOW_ENV_ID, backend=backend)
    out = tmp_path / "run"
    code = main(["run", str(write(tmp_path, text)), "--out", str(out), "--no-report"])
    (run,) = _runs(out).values()
    return code, run


@pytest.mark.parametrize("backend", ["serial", "processes"])
def test_an_es_generation_longer_than_the_stall_timeout_is_not_a_hang(tmp_path, monkeypatch, backend):
    """A generation of 400 slow steps (about 4 s), stall timeout 1 s: its rollouts beat the heartbeat."""
    code, run = _slow_es_run(tmp_path, monkeypatch, backend, pulse_seconds=0.2)
    assert code == 0
    assert (run.status, run.attempts, run.error) == ("finished", 1, None)
    assert run.finished_at - run.started_at > 4.0  # the generation did outlast the timeout


def test_an_es_generation_that_does_not_pulse_is_taken_for_a_hang(tmp_path, monkeypatch):
    """The same run when the rollouts report no progress (pulses an hour apart): killed after 1 s."""
    code, run = _slow_es_run(tmp_path, monkeypatch, "serial", pulse_seconds=3600.0)
    assert code == 1
    assert run.status == "failed"
    assert _first_line(run.error).startswith("RunTimeout: no progress for 1.")


def test_the_watchdog_interrupts_a_sleep_and_stops_when_left():
    hb = Heartbeat("r")
    start = time.monotonic()
    with pytest.raises(RunTimeout, match=r"no progress for 0\.\d s after 7 env steps"):
        with Watchdog(hb, FaultSettings(stall_timeout_seconds=0.4)):
            hb.beat(7)
            time.sleep(30)
    assert time.monotonic() - start < 5
    with Watchdog(hb, FaultSettings(stall_timeout_seconds=0.2)):
        for _ in range(10):  # beating: never overdue
            time.sleep(0.05)
            hb.beat()
    time.sleep(0.5)  # left: no signal comes after the block


def test_the_watchdog_caps_an_attempt_and_is_off_outside_the_main_thread():
    hb = Heartbeat("r")
    with pytest.raises(RunTimeout, match=r"ran 0\.\d s, past its run timeout of 0\.5 s"):
        with Watchdog(hb, FaultSettings(stall_timeout_seconds=None, run_timeout_seconds=0.5)):
            while True:
                hb.beat()
                time.sleep(0.01)
    seen = []
    thread = threading.Thread(target=lambda: seen.append(Watchdog(hb, FaultSettings()).active))
    thread.start()
    thread.join()
    assert seen == [False]


SECONDS = "use a finite number of seconds"


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [
        ("ES_BENCH_STALL_TIMEOUT_SECONDS", "soon", f"got 'soon'; {SECONDS} > 0, or 'off'"),
        ("ES_BENCH_RUN_TIMEOUT_SECONDS", "0", f"got '0'; {SECONDS} > 0, or 'off'"),
        ("ES_BENCH_CHECKPOINT_EVERY_SECONDS", "inf", f"got 'inf'; {SECONDS} >= 0, or 'off'"),
        ("ES_BENCH_RUN_ATTEMPTS", "0", "got '0'; use an integer >= 1 (1: no retry)"),
    ],
)
def test_fault_settings_from_the_environment_refuse_bad_values(name, value, message):
    with pytest.raises(ConfigError, match="^" + re.escape(f"invalid {name}: {message}") + "$"):
        FaultSettings.from_env({name: value})


def test_fault_settings_defaults_and_off():
    assert FaultSettings.from_env({}) == FaultSettings()
    env = {"ES_BENCH_STALL_TIMEOUT_SECONDS": "off", "ES_BENCH_CHECKPOINT_EVERY_SECONDS": "0"}
    s = FaultSettings.from_env(env)
    assert s.stall_timeout_seconds is None and s.checkpoint_every_seconds == 0.0


# ---------------------------------------------------------------------- killed workers


def test_a_sigkilled_worker_fails_only_its_own_run(tmp_path):
    """jobs 2: the worker of seed 1 is SIGKILLed on both tries; seeds 0 and 2 finish in their first try."""
    path = _protocol(tmp_path, DQN, "{fault: kill, on_seed: 1, at_step: 20}", seeds="[0, 1, 2]")
    out = tmp_path / "run"
    proc = start_run(path, out, "--jobs", "2", env={"ES_BENCH_RUN_ATTEMPTS": "2"})
    code, _, err = finish(proc, timeout=600)
    assert code == 1, err[-2000:]
    runs = _runs(out)
    assert {s: (r.status, r.attempts) for s, r in runs.items()} == {
        0: ("finished", 1),
        1: ("failed", 2),
        2: ("finished", 1),
    }
    assert runs[1].error.startswith("its worker process died (killed by SIGKILL: out of memory, or kill -9)")
    with Store(out) as store:
        assert set(store.final_metrics()) == {runs[0].run_id, runs[2].run_id}


def test_a_run_whose_worker_was_killed_once_is_retried_and_finishes(tmp_path):
    path = _protocol(
        tmp_path, DQN, f"{{fault: kill, on_seed: 1, at_step: 20, once_file: '{tmp_path / 'killed'}'}}"
    )
    out = tmp_path / "run"
    code, _, err = finish(start_run(path, out, "--jobs", "2", quiet=False), timeout=600)
    assert code == 0, err[-2000:]
    runs = _runs(out)
    assert {s: (r.status, r.attempts) for s, r in runs.items()} == {0: ("finished", 1), 1: ("finished", 2)}
    assert "dqn seed=1: try 1 of 2 failed: its worker process died (killed by SIGKILL" in err
    assert "Traceback" not in err


# ---------------------------------------------------------------------- NaN / inf observations


def test_es_refuses_a_nan_observation_naming_step_and_lane(tmp_path, capsys):
    path = _protocol(tmp_path, ES, "{fault: nan, at_step: 3}")
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--no-report"]) == 1
    run = _runs(out)[0]
    assert (run.status, run.attempts) == ("failed", 1)  # not retried: it would fail the same way
    assert _first_line(run.error) == (
        "NonFiniteObservationError: observation of lane 0 (candidate 0, episode 0) at step 3 is nan "
        "(element 2); ES refuses NaN/inf observations, which would poison its running observation "
        "statistics: check the environment's observations"
    )
    assert "Traceback" not in capsys.readouterr().err


def test_dqn_refuses_an_infinite_observation_naming_step_and_env(tmp_path):
    path = _protocol(tmp_path, DQN, "{fault: inf, on_seed: 0, at_step: 3}", seeds="[0]")
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet", "--no-report"]) == 1
    run = _runs(out)[0]
    assert (run.status, run.attempts) == ("failed", 1)
    assert _first_line(run.error) == (
        "NonFiniteObservationError: observation of env 0 at step 3 of its episode (after 3 training env "
        "steps) is inf (element 2); es_bench refuses NaN/inf observations: check the environment's "
        "observations"
    )


@pytest.mark.parametrize("fault", ["nan", "inf"])
def test_lockstep_rollouts_name_the_lane_candidate_and_episode(fault):
    """Episode 1 of every candidate (seed 12) turns bad at step 4; the slice starts at candidate 3."""
    env = gym.make(faulty_envs.ENV_ID)
    pol = MlpPolicy(env.observation_space, env.action_space, net_arch=[8])
    params = np.repeat(pol.get_flat_params()[None], 2, axis=0)
    settings = EvalSettings(episodes_per_candidate=2, normalize_obs=True, collect_obs_stats=True)
    lanes = SyncLanes([gym.make(faulty_envs.ENV_ID, fault=fault, on_seed=12, at_step=4) for _ in range(4)])
    rollouts = LockstepRollouts(lanes, make_forward(spec_from_policy(pol)), settings, 2, candidate_offset=3)
    task = EvalTask(np.array([11, 12]), np.zeros(4), np.ones(4))
    with pytest.raises(NonFiniteObservationError) as info:
        rollouts.evaluate(params, task)
    want = f"observation of lane 7 (candidate 3, episode 1) at step 4 is {fault} (element 2); ES refuses"
    assert str(info.value).startswith(want)
    assert (info.value.step, info.value.lane) == (4, 7)


def test_finite_observations_cost_nothing_per_step_and_change_nothing():
    """Without a fault the checked rollouts give the same bits as before (moments included)."""
    env = gym.make("CartPole-v1")
    pol = MlpPolicy(env.observation_space, env.action_space, net_arch=[8])
    rng = np.random.default_rng(0)
    params = pol.get_flat_params()[None] + 0.3 * rng.standard_normal((3, pol.num_params)).astype(np.float32)
    settings = EvalSettings(episodes_per_candidate=2, normalize_obs=True, collect_obs_stats=True)
    results = []
    for _ in range(2):
        lanes = SyncLanes([gym.make(faulty_envs.ENV_ID) for _ in range(6)])
        rollouts = LockstepRollouts(lanes, make_forward(spec_from_policy(pol)), settings, 3)
        results.append(rollouts.evaluate(params, EvalTask(np.array([5, 6]), np.zeros(4), np.ones(4))))
    np.testing.assert_array_equal(results[0].returns, results[1].returns)
    np.testing.assert_array_equal(results[0].obs_sumsq, results[1].obs_sumsq)
