"""The ask/tell seam: a strategy other than OpenAIES drives the same lanes and backends."""

from __future__ import annotations

import zlib
from typing import Any

import gymnasium as gym
import numpy as np

from es_bench.algos import AskTellStrategy, OpenAIES, PopulationAlgorithm
from es_bench.algos.backends import ProcessBackend, SerialBackend, WorkerSetup
from es_bench.algos.batched import spec_from_policy
from es_bench.algos.es_core import noise_from_seed
from es_bench.algos.lanes import recipe_for
from es_bench.algos.policies import MlpPolicy
from es_bench.algos.rollouts import EvalSettings, EvalTask
from es_bench.algos.strategy import Ask, SharedNoiseStrategy, TellStats


class RandomSearch:
    """A toy (1, lambda) random search: the mean moves towards the best candidate."""

    def __init__(self, theta: np.ndarray, *, sigma: float = 0.1, population_size: int = 6,
                 learning_rate: float = 1.0, seed: int = 0) -> None:
        self.theta = np.array(theta, dtype=np.float32)
        self.sigma, self.population_size = sigma, population_size
        self.learning_rate, self.seed = learning_rate, seed
        self.generation = 0
        self._rng = np.random.default_rng(seed)

    @property
    def num_params(self) -> int:
        return self.theta.size

    def ask(self) -> Ask:
        seeds = self._rng.integers(0, 2**62, size=self.population_size)
        return Ask(self.generation, seeds, False, self.population_size)

    def candidates(self, ask: Ask, indices: np.ndarray | None = None) -> np.ndarray:
        idx = np.arange(ask.population_size) if indices is None else np.asarray(indices)
        eps = np.stack([noise_from_seed(int(ask.seeds[i]), self.num_params) for i in idx])
        return self.theta + np.float32(self.sigma) * eps

    def tell(self, ask: Ask, fitness: np.ndarray) -> TellStats:
        f = np.asarray(fitness, dtype=np.float64)
        step = np.float32(self.learning_rate) * (self.candidates(ask, [int(np.argmax(f))])[0] - self.theta)
        self.theta = self.theta + step
        self.generation = ask.generation + 1
        norm = float(np.linalg.norm(self.theta))
        return TellStats(f.mean(), f.std(), f.max(), f.min(), 0.0, float(np.linalg.norm(step)), norm,
                         self.learning_rate, self.sigma)

    def set_theta(self, theta: np.ndarray) -> None:
        self.theta = np.array(theta, dtype=np.float32)

    def fingerprint(self) -> int:
        return zlib.crc32(self.theta.tobytes() + str(self.generation).encode())

    def config(self) -> dict[str, Any]:
        return {"sigma": self.sigma, "population_size": self.population_size,
                "learning_rate": self.learning_rate, "seed": self.seed}

    def state_dict(self) -> dict[str, Any]:
        return {"config": self.config(), "theta": self.theta.copy(), "generation": self.generation,
                "rng": self._rng.bit_generator.state}

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> RandomSearch:
        strategy = cls(state["theta"], **state["config"])
        strategy.generation = state["generation"]
        strategy._rng.bit_generator.state = state["rng"]
        return strategy


class RandomSearchAlgo(PopulationAlgorithm):
    """The SB3 side is PopulationAlgorithm's; only the strategy differs from ESAlgo."""

    def __init__(self, policy, env, **kwargs) -> None:
        super().__init__(policy, env, learning_rate=1.0, **kwargs)
        self._setup_model()

    def _make_strategy(self, theta0, learning_rate, seed) -> RandomSearch:
        return RandomSearch(theta0, population_size=self.population_size, learning_rate=learning_rate,
                            seed=seed)


def _setup(env_id: str, population: int) -> tuple[WorkerSetup, np.ndarray]:
    env = gym.make(env_id)
    policy = MlpPolicy(env.observation_space, env.action_space, net_arch=[8])
    settings = EvalSettings(episodes_per_candidate=2)
    setup = WorkerSetup(recipe_for(env_id), spec_from_policy(policy), "numpy", "cpu", settings, population)
    return setup, policy.get_flat_params()


def test_the_toy_satisfies_the_protocol_but_does_not_share_noise():
    toy = RandomSearch(np.zeros(3))
    assert isinstance(toy, AskTellStrategy) and not isinstance(toy, SharedNoiseStrategy)
    es = OpenAIES(np.zeros(3), sigma=0.1, learning_rate=0.1, population_size=4)
    assert isinstance(es, AskTellStrategy) and isinstance(es, SharedNoiseStrategy)


def test_a_toy_strategy_drives_the_serial_and_processes_backends_identically():
    setup, theta0 = _setup("CartPole-v1", 6)
    runs = []
    for make in (lambda s: SerialBackend(s, setup), lambda s: ProcessBackend(s, setup, 2)):
        strategy = RandomSearch(theta0, seed=3)
        backend = make(strategy)
        try:
            rng = np.random.default_rng(0)
            best = []
            for _ in range(4):
                gen = backend.generation(EvalTask(rng.integers(0, 2**31 - 1, size=2)), 1.0)
                assert gen.result.returns.shape == (6, 2) and gen.stats.sigma == 0.1
                best.append(gen.stats.fitness_max)
            runs.append((strategy.theta.copy(), best))
        finally:
            backend.close()
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]


def test_a_toy_strategy_learns_through_population_algorithm():
    model = RandomSearchAlgo("MlpPolicy", "CartPole-v1", population_size=6, seed=0, backend="serial")
    before = model.get_flat_params().copy()
    model.learn(3000)
    assert model._n_updates >= 2 and model.num_timesteps >= 3000
    np.testing.assert_array_equal(model.get_flat_params(), model.es.theta)
    assert not np.array_equal(before, model.get_flat_params())
