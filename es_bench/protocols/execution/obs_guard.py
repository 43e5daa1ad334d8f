"""The training VecEnv of a DQN/PPO run, guarded: a NaN or infinite observation stops the run.

SB3 would feed such an observation to the network, the replay buffer and VecNormalize's running
statistics without a word; :class:`FiniteObservations` refuses it with a message naming the env
(the lane), its episode step and the training step. It imports Stable-Baselines3, so it is
imported only where a run builds its env.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from es_bench.algos.rollouts import NonFiniteObservationError


class FiniteObservations(VecEnvWrapper):
    """Pass a VecEnv through unchanged, refusing observations that are NaN or infinite.

    Only floating-point observations are checked (integer ones, e.g. images, cannot be NaN);
    the check is one ``np.isfinite`` per step.

    Args:
        venv: The VecEnv to guard.
    """

    def __init__(self, venv: VecEnv) -> None:
        super().__init__(venv)
        self._episode_steps = np.zeros(self.num_envs, dtype=np.int64)
        self._steps = 0

    def reset(self) -> Any:
        """Reset every env and check the first observations."""
        obs = self.venv.reset()
        self._episode_steps[:] = 0
        self._check(obs)
        return obs

    def step_wait(self) -> Any:
        """Step every env and check the observations (of new episodes where one ended)."""
        obs, rewards, dones, infos = self.venv.step_wait()
        self._steps += 1
        self._episode_steps += 1
        self._episode_steps[np.asarray(dones, dtype=bool)] = 0
        self._check(obs)
        return obs, rewards, dones, infos

    def _check(self, obs: Any) -> None:
        arrays = obs.values() if isinstance(obs, dict) else (obs,)
        for array in arrays:
            a = np.asarray(array)
            if np.issubdtype(a.dtype, np.floating) and not np.isfinite(a).all():
                raise self._error(a)

    def _error(self, obs: np.ndarray) -> NonFiniteObservationError:
        flat = obs.reshape(self.num_envs, -1)
        lane, element = (int(i) for i in np.argwhere(~np.isfinite(flat))[0])
        return NonFiniteObservationError(
            f"observation of env {lane} at step {int(self._episode_steps[lane])} of its episode "
            f"(after {self._steps * self.num_envs:,} training env steps) is {flat[lane, element]} "
            f"(element {element}); es_bench "
            "refuses NaN/inf observations: check the environment's observations"
        )


__all__ = ["FiniteObservations"]
