"""Small real environments used by the ES tests, registered on import (by ``conftest.py``).

They live in this uniquely named module, not in ``conftest.py``: worker processes started with
forkserver or spawn (the CNN tests) unpickle the env spec, whose entry point is a class
pickled by module name. In a full ``pytest`` run the name ``conftest`` resolves to
``tests/conftest.py`` in those processes, which has no such class, so the workers died
("Can't get attribute 'TinyImageEnv' on <module 'conftest' ...>") while the same test passed
when run alone.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

import es_bench  # noqa: F401  (registers FlappyBird-v0)


class StepCounter:
    """Process-wide count of env.step calls of the counting test env."""

    steps = 0


class CountingCartPole(gym.Wrapper):
    """CartPole whose steps are counted in ``StepCounter.steps``."""

    def __init__(self) -> None:
        super().__init__(gym.make("CartPole-v1").unwrapped)

    def step(self, action):
        StepCounter.steps += 1
        return self.env.step(action)


class NaNRewardEnv(gym.Env):
    """One-dimensional env whose reward turns NaN when the action is 1 at step 3."""

    observation_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.uniform(-1, 1, 2).astype(np.float32), {}

    def step(self, action):
        self.t += 1
        reward = float("nan") if (self.t == 3 and action == 1) else 1.0
        obs = self.np_random.uniform(-1, 1, 2).astype(np.float32)
        return obs, reward, self.t >= 5, False, {}


class TinyImageEnv(gym.Env):
    """Channel-last 36x36x1 uint8 images; reward for matching the image's brightness bit."""

    observation_space = spaces.Box(0, 255, (36, 36, 1), np.uint8)
    action_space = spaces.Discrete(2)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        self.bit = int(self.np_random.integers(2))
        base = self.np_random.integers(0, 100, (36, 36, 1))
        return (base + 150 * self.bit).astype(np.uint8)

    def step(self, action):
        self.t += 1
        reward = 1.0 if action == self.bit else 0.0
        return self._obs(), reward, False, self.t >= 8, {}


class TinyImageBoxEnv(TinyImageEnv):
    """TinyImage with a continuous action: the reward is a smooth function of the network output.

    With ``fitness_shaping="none"`` a last-bit difference in any candidate's output reaches the
    parameters, so backends that round the forward differently cannot agree by luck.
    """

    action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)

    def step(self, action):
        self.t += 1
        reward = 1.0 - abs(float(action[0]) - (2 * self.bit - 1))
        return self._obs(), reward, False, self.t >= 8, {}


def _register(env_id: str, entry_point, **kw) -> None:
    if env_id not in gym.registry:
        gym.register(env_id, entry_point=entry_point, **kw)


_register("es_bench_test/CountingCartPole-v0", CountingCartPole, max_episode_steps=200)
_register("es_bench_test/NaNReward-v0", NaNRewardEnv)
_register("es_bench_test/TinyImage-v0", TinyImageEnv)
_register("es_bench_test/TinyImageBox-v0", TinyImageBoxEnv)
