"""CartPole that misbehaves on purpose: the envs of the fault tests (hang, die, NaN observations).

Registered on import as ``es_bench_test/FaultyCartPole-v0``. Protocols name it with its module,
``support.faulty_envs:es_bench_test/FaultyCartPole-v0``, so that Gymnasium imports this module
(and registers the env) in every process that makes it: spawned pool workers included, as long
as ``tests/`` is on their ``sys.path``.

The fault strikes in an episode started with ``reset(seed=on_seed)`` (any episode when
``on_seed`` is None), at step ``at_step`` of it; or, with ``at_total_step``, at that many steps
of this env instance, whatever its episodes:

* ``hang``: sleep for an hour (a signal interrupts the sleep);
* ``hang_hard``: sleep for an hour, swallowing every exception (only a kill ends it);
* ``kill``: SIGKILL its own process (when ``once_file`` is given: only if that file does not
  exist yet, which it then creates, so a retry succeeds);
* ``nan``: return an observation whose element 2 is NaN (``inf``: +inf).

``es_bench_test/Slow-v0`` (:class:`SlowEnv`) is not faulty, only slow: every step sleeps
``delay`` seconds, and every episode lasts ``length`` steps, so that one ES generation takes
as long as a test needs (longer than a stall timeout, say) while making progress all along.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleEnv

ENV_ID = "es_bench_test/FaultyCartPole-v0"
#: The id a protocol gives: Gymnasium imports this module first.
PROTOCOL_ID = f"support.faulty_envs:{ENV_ID}"


class FaultyCartPole(CartPoleEnv):
    """CartPole-v1 with one fault (see the module docstring)."""

    def __init__(
        self,
        fault: str = "none",
        on_seed: int | None = None,
        at_step: int = 5,
        at_total_step: int | None = None,
        once_file: str | None = None,
        render_mode: str | None = None,
    ) -> None:
        super().__init__(render_mode=render_mode)
        self.fault = fault
        self.on_seed = on_seed
        self.at_step = at_step
        self.at_total_step = at_total_step
        self.once_file = once_file
        self._armed = False
        self._t = 0
        self._total = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None or self.on_seed is None:
            self._armed = self.on_seed is None or seed == self.on_seed
        self._t = 0
        return super().reset(seed=seed, options=options)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        self._t += 1
        self._total += 1
        if self.at_total_step is not None:
            if self._total == self.at_total_step:
                obs = self._strike(obs)
        elif self._armed and self._t == self.at_step:
            obs = self._strike(obs)
        return obs, reward, terminated, truncated, info

    def _strike(self, obs: np.ndarray) -> np.ndarray:
        if self.fault == "hang":
            time.sleep(3600)
        elif self.fault == "hang_hard":
            _hang_hard()
        elif self.fault == "kill":
            if self.once_file is None or _first_time(Path(self.once_file)):
                os.kill(os.getpid(), signal.SIGKILL)
        elif self.fault in ("nan", "inf"):
            obs = np.array(obs, dtype=np.float32)
            obs[2] = np.nan if self.fault == "nan" else np.inf
        return obs


def _hang_hard() -> None:
    deadline = time.monotonic() + 3600
    while time.monotonic() < deadline:
        try:
            time.sleep(3600)
        except BaseException:  # the point: a hang that ignores its watchdog
            pass


def _first_time(marker: Path) -> bool:
    try:
        marker.touch(exist_ok=False)
    except FileExistsError:
        return False
    return True


SLOW_ENV_ID = "es_bench_test/Slow-v0"


class SlowEnv(gym.Env):
    """Episodes of exactly ``length`` steps, each step sleeping ``delay`` seconds; reward 1 per step."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, delay: float = 0.01, length: int = 100, render_mode: str | None = None) -> None:
        self.delay = delay
        self.length = length
        self.render_mode = render_mode
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._t = 0
        return self._obs(), {}

    def step(self, action):
        time.sleep(self.delay)
        self._t += 1
        return self._obs(), 1.0, self._t >= self.length, False, {}

    def _obs(self) -> np.ndarray:
        return np.array([self._t / self.length, 0.0], dtype=np.float32)


if ENV_ID not in gym.registry:
    gym.register(ENV_ID, entry_point=FaultyCartPole, max_episode_steps=500)
if SLOW_ENV_ID not in gym.registry:
    gym.register(SLOW_ENV_ID, entry_point=SlowEnv)
