"""pytest-benchmark suite for ESAlgo's hot paths.

Run with::

    pytest benchmarks/test_bench_es.py --benchmark-enable -p no:cacheprovider

The peer comparison (ARS, EvoTorch, bare env.step) lives in ``benchmarks/es_peers.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np
import pytest

import es_bench  # noqa: F401
from es_bench.algos import ESAlgo, OpenAIES
from es_bench.algos.batched import make_forward, spec_from_policy
from es_bench.algos.callbacks import per_generation
from es_bench.algos.rollouts import EvalTask


@pytest.fixture(scope="module")
def flappy_model() -> ESAlgo:
    return ESAlgo("MlpPolicy", "FlappyBird-v0", population_size=16, sigma=0.05,
                  learning_rate=0.005, seed=0, backend="serial")


def test_core_ask_tell_flappy_net(benchmark):
    es = OpenAIES(np.zeros(4930, np.float32), sigma=0.05, learning_rate=0.005,
                  population_size=16, seed=0)
    fitness = np.arange(16.0)

    def generation():
        ask = es.ask()
        es.candidates(ask)
        es.tell(ask, fitness)

    benchmark(generation)


def test_batched_forward_step_population16(benchmark, flappy_model):
    fwd = make_forward(spec_from_policy(flappy_model.policy))
    es = flappy_model.es
    fwd.prepare(es.candidates(es.ask()))
    obs = np.random.default_rng(0).uniform(-1, 1, (16, 1, 8)).astype(np.float32)
    benchmark(fwd, obs)


def test_batched_forward_step_population256(benchmark, flappy_model):
    fwd = make_forward(spec_from_policy(flappy_model.policy))
    theta = flappy_model.get_flat_params()
    fwd.prepare(np.repeat(theta[None], 256, axis=0))
    obs = np.random.default_rng(0).uniform(-1, 1, (256, 1, 8)).astype(np.float32)
    benchmark(fwd, obs)


def test_flappy_population_evaluation(benchmark, flappy_model):
    backend = flappy_model._make_backend()
    es = flappy_model.es
    params = es.candidates(es.ask())
    task = EvalTask(np.array([3]), np.zeros(8), np.ones(8))
    result = benchmark(backend.rollouts.evaluate, params, task)
    benchmark.extra_info["env_steps"] = result.env_steps
    backend.close()


def test_flappy_learn_50_generations(benchmark):
    def run():
        model = ESAlgo("MlpPolicy", "FlappyBird-v0", population_size=16, sigma=0.05,
                       learning_rate=0.005, seed=0, backend="serial")
        model.learn(10**9, callback=per_generation(lambda _l, _g: model._n_updates < 50), log_interval=None)
        return model.num_timesteps

    steps = benchmark.pedantic(run, rounds=3, iterations=1)
    benchmark.extra_info["env_steps"] = steps


def test_halfcheetah_generation_population16(benchmark):
    model = ESAlgo("MlpPolicy", "HalfCheetah-v5", population_size=16, seed=0, backend="serial",
                   policy_kwargs={"net_arch": [32] * 4})
    model.learn(16_000)

    def generation():
        stop = model._n_updates + 1
        model.learn(10**9, callback=per_generation(lambda _l, _g: model._n_updates < stop),
                    reset_num_timesteps=False, log_interval=None)

    benchmark.pedantic(generation, rounds=3, iterations=1)
    model.close()
