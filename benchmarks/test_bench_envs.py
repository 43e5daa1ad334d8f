"""pytest-benchmark suite for env throughput: ``pytest benchmarks/test_bench_envs.py --benchmark-enable``."""

import gymnasium as gym
import numpy as np
import pytest

import es_bench  # noqa: F401


@pytest.fixture(scope="module")
def scalar_env():
    env = gym.make("FlappyBird-v0")
    env.reset(seed=0)
    return env


def _scalar_steps(env, actions):
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()


def test_scalar_1000_steps(benchmark, scalar_env):
    actions = (np.random.default_rng(0).random(1000) < 0.1).astype(int).tolist()
    benchmark(_scalar_steps, scalar_env, actions)


@pytest.mark.parametrize("num_envs", [16, 1024])
def test_vector_100_steps(benchmark, num_envs):
    venv = gym.make_vec("FlappyBird-v0", num_envs=num_envs)
    venv.reset(seed=0)
    actions = (np.random.default_rng(0).random((100, num_envs)) < 0.1).astype(np.int64)

    def run():
        for a in actions:
            venv.step(a)

    benchmark(run)
