"""Protocols build es_bench's Flappy Bird even where another package holds ``FlappyBird-v0``.

flappy-bird-gymnasium registers the bare ``FlappyBird-v0`` too. A protocol that writes
``env: {id: FlappyBird-v0}`` must still train, evaluate and validate on es_bench's env (its
reference scores are es_bench's), while the written id stays what the run ids, the protocol
hash and the stored configurations hold. The clash is made in-process here (the registry as
after ``import flappy_bird_gymnasium``, restored afterwards) with a stand-in env that refuses to
be made, so that any env built under the bare id fails the test; ``jobs: 1`` runs in this
process. The real package is tried in a subprocess where it is installed.
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from support.protocol_helpers import write

import es_bench  # noqa: F401  (registers the envs)
from es_bench.envs import FLAPPY_ID, FLAPPY_NAMESPACED_ID, EnvIdClashWarning, registration, threshold_return
from es_bench.envs.flappy.env import FlappyBirdEnv
from es_bench.envs.flappy.vector import FlappyBirdVectorEnv
from es_bench.protocols.execution.runner import plan_protocol, run_protocol
from es_bench.protocols.store import Store
from es_bench.protocols.study.envs import make_id
from es_bench.protocols.study.loader import load_protocol
from es_bench.protocols.study.plan import protocol_hash

FLAPPY = """\
name: clash
env: {id: FlappyBird-v0}
seeds: [0]
budget: {timesteps: 300}
eval: {every_steps: 300, episodes: 2, max_episode_steps: 50}
threshold: {fraction: 0.25}
executor: {jobs: 1}
algorithms:
  dqn:
    algo: DQN
    hyperparams: {learning_starts: 50, buffer_size: 500}
    policy_kwargs: {net_arch: [8]}
  es:
    algo: ESAlgo
    budget: {timesteps: 600}
    hyperparams: {population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}
    policy_kwargs: {net_arch: [8]}
  es_kwargs:
    algo: ESAlgo
    env_kwargs: {frame_skip: 2}
    budget: {timesteps: 300}
    hyperparams: {population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}
    policy_kwargs: {net_arch: [8]}
  es_dqn:
    algo: DQN
    budget: {timesteps: 600}
    pretrain: {from: es, timesteps: 300}
    hyperparams: {buffer_size: 500}
"""


class ForeignFlappy(gym.Env):
    """Another package's ``FlappyBird-v0``: a protocol must never make it."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (12,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, **kwargs) -> None:
        raise AssertionError(f"another package's FlappyBird-v0 was made (kwargs {kwargs})")


def _take_the_bare_id(monkeypatch) -> None:
    """The registry as after ``import flappy_bird_gymnasium`` (monkeypatch restores it)."""
    spec = gym.envs.registration.EnvSpec(FLAPPY_ID, entry_point=ForeignFlappy)
    monkeypatch.setitem(gym.registry, FLAPPY_ID, spec)
    monkeypatch.setattr(registration, "_warned_about", set())
    assert not registration.is_es_bench_env(FLAPPY_ID)


@pytest.fixture
def made(monkeypatch):
    """Count the es_bench Flappy envs made (scalar and native vector)."""
    counts = {"scalar": 0, "vector": 0}
    for key, cls in (("scalar", FlappyBirdEnv), ("vector", FlappyBirdVectorEnv)):
        init = cls.__init__

        def counting(self, *args, _init=init, _key=key, **kwargs):
            counts[_key] += 1
            _init(self, *args, **kwargs)

        monkeypatch.setattr(cls, "__init__", counting)
    return counts


def _plan(path: Path) -> tuple[list[str], str, tuple]:
    loaded = load_protocol(path, build=False)
    runs, thresholds = plan_protocol(loaded)
    return [r.run_id for r in runs], protocol_hash(loaded.protocol, thresholds), thresholds


def test_make_id_resolves_only_under_a_clash(monkeypatch):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert make_id(FLAPPY_ID) == FLAPPY_ID
        assert make_id(FLAPPY_NAMESPACED_ID) == FLAPPY_NAMESPACED_ID
        assert make_id("CartPole-v1") == "CartPole-v1"
    _take_the_bare_id(monkeypatch)
    with pytest.warns(EnvIdClashWarning):
        assert make_id(FLAPPY_ID) == FLAPPY_NAMESPACED_ID
    assert make_id("es_bench:FlappyBird-v0") == FLAPPY_NAMESPACED_ID
    assert make_id(FLAPPY_NAMESPACED_ID) == FLAPPY_NAMESPACED_ID


@pytest.mark.filterwarnings("ignore::es_bench.envs.EnvIdClashWarning")
def test_validate_builds_es_benchs_env_and_the_ids_stay(tmp_path, monkeypatch, made):
    path = write(tmp_path, FLAPPY)
    ids, digest, thresholds = _plan(path)
    _take_the_bare_id(monkeypatch)
    load_protocol(path)  # what `es-bench validate` checks: every entry built, the eval env made
    assert made["scalar"] > 0 and made["vector"] > 0
    assert _plan(path) == (ids, digest, thresholds)
    assert thresholds == ((0.25, threshold_return(FLAPPY_NAMESPACED_ID, 0.25)),)


@pytest.mark.filterwarnings("ignore::es_bench.envs.EnvIdClashWarning")
def test_validate_command_under_a_clash(tmp_path, monkeypatch, capsys):
    from es_bench.cli.main import main

    path = write(tmp_path, FLAPPY)
    _take_the_bare_id(monkeypatch)
    assert main(["validate", str(path)]) == 0
    first = capsys.readouterr().out.splitlines()[0]
    assert first.endswith("ok: clash, env FlappyBird-v0, 4 runs")  # the id as written


@pytest.mark.filterwarnings("ignore::es_bench.envs.EnvIdClashWarning")
def test_a_run_trains_and_evaluates_es_benchs_env_under_the_written_id(tmp_path, monkeypatch, made):
    path = write(tmp_path, FLAPPY)
    ids, digest, thresholds = _plan(path)
    _take_the_bare_id(monkeypatch)
    result = run_protocol(path, out=tmp_path / "run", progress=False)
    assert sorted(o.run_id for o in result.outcomes) == sorted(ids)
    assert [o.status for o in result.outcomes] == ["finished"] * 4, [o.error for o in result.outcomes]
    assert made["scalar"] > 0 and made["vector"] > 0
    with Store(tmp_path / "run") as store:
        runs = store.runs()
        stored = store.protocol_config()
        recorded = store.thresholds()
    assert {r.config["env_id"] for r in runs} == {FLAPPY_ID}
    assert stored["env"]["id"] == FLAPPY_ID
    assert [tuple(t) for t in stored["resolved_thresholds"]] == list(thresholds)
    returns = {t.threshold for records in recorded.values() for t in records}
    assert returns == {threshold_return(FLAPPY_NAMESPACED_ID, 0.25)}
    assert _plan(path)[:2] == (ids, digest)


VALIDATE_WITH_THE_REAL_PACKAGE = """
import json, sys, warnings
import flappy_bird_gymnasium  # noqa: F401  (takes the bare id first)
import gymnasium as gym
from es_bench.cli.main import main
from es_bench.envs.registration import is_es_bench_env
assert not is_es_bench_env("FlappyBird-v0"), gym.spec("FlappyBird-v0").entry_point
print(json.dumps({"rc": main(["validate", sys.argv[1]])}))
"""


@pytest.mark.skipif(importlib.util.find_spec("flappy_bird_gymnasium") is None,
                    reason="flappy-bird-gymnasium is not installed (the benchmark extra)")
def test_validate_with_flappy_bird_gymnasium_imported_first(tmp_path):
    path = write(tmp_path, FLAPPY)
    proc = subprocess.run(
        [sys.executable, "-c", VALIDATE_WITH_THE_REAL_PACKAGE, str(path)],
        capture_output=True, text=True, timeout=300, env=dict(os.environ),
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == {"rc": 0}
    assert "ok: clash, env FlappyBird-v0, 4 runs" in proc.stdout
    assert proc.stderr.count("EnvIdClashWarning") == 1, proc.stderr
