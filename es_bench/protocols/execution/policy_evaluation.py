"""Evaluation of a model on a separate env, and the schedule that decides when to evaluate.

The evaluation env is built once per run (``gym.make_vec`` with one sub-env per episode, so a
whole evaluation is one batched ``predict`` per step) and reset with a seed derived from the run
seed; each evaluation of a run plays the same episode seeds, so points of one curve differ by
the policy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

_EVAL_SEED_TAG = 0xE5A1


def eval_seed(run_seed: int) -> int:
    """The evaluation env seed of a run: derived from, and distinct from, the training seed."""
    return int(np.random.SeedSequence([run_seed, _EVAL_SEED_TAG]).generate_state(1)[0] >> 1)


@dataclass(frozen=True)
class EvalResult:
    """Episode returns and lengths of one evaluation."""

    returns: tuple[float, ...]
    lengths: tuple[int, ...]

    @property
    def mean(self) -> float:
        """Mean return."""
        return float(np.mean(self.returns))

    @property
    def std(self) -> float:
        """Standard deviation of the returns (population, ddof=0)."""
        return float(np.std(self.returns))

    @property
    def length_mean(self) -> float:
        """Mean episode length."""
        return float(np.mean(self.lengths))


class PolicyEvaluator:
    """Plays ``episodes`` evaluation episodes in lockstep on a dedicated vector env.

    Args:
        env_id: Gymnasium id.
        env_kwargs: ``gym.make`` kwargs of the evaluation env.
        episodes: Episodes per evaluation (one sub-env each).
        deterministic: Passed to ``model.predict``.
        max_episode_steps: Cut episodes at this many steps (None: the env's own limit).
        seed: Reset seed (sub-env ``i`` gets ``seed + i``).
    """

    def __init__(
        self,
        env_id: str,
        env_kwargs: dict[str, Any],
        *,
        episodes: int,
        deterministic: bool,
        max_episode_steps: int | None,
        seed: int,
    ) -> None:
        import gymnasium as gym

        self.episodes = episodes
        self.deterministic = deterministic
        self.max_episode_steps = max_episode_steps
        self.seed = seed
        self.envs = gym.make_vec(env_id, num_envs=episodes, **env_kwargs)

    def close(self) -> None:
        """Close the evaluation env."""
        self.envs.close()

    def evaluate(
        self, model: Any, obs_transform: Callable[[np.ndarray], np.ndarray] | None = None
    ) -> EvalResult:
        """Play one episode per sub-env with ``model.predict`` and return the results.

        Args:
            model: Anything with SB3's ``predict(obs, deterministic=...)``.
            obs_transform: Applied to observations first (e.g. ``VecNormalize.normalize_obs``).
        """
        n = self.episodes
        obs, _ = self.envs.reset(seed=self.seed)
        done = np.zeros(n, dtype=bool)
        returns = np.zeros(n, dtype=np.float64)
        lengths = np.zeros(n, dtype=np.int64)
        cap = self.max_episode_steps or math.inf
        while not done.all():
            x = obs_transform(obs) if obs_transform is not None else obs
            actions, _ = model.predict(x, deterministic=self.deterministic)
            obs, reward, terminated, truncated, _ = self.envs.step(actions)
            active = ~done
            returns[active] += np.asarray(reward, dtype=np.float64)[active]
            lengths[active] += 1
            done |= (np.asarray(terminated) | np.asarray(truncated)) & active
            done |= lengths >= cap
        return EvalResult(tuple(returns.tolist()), tuple(int(x) for x in lengths))


class EvalTimer:
    """Decides when an evaluation is due: every N env steps or every T training seconds.

    Missed points are not made up: after a long generation (ES) that jumps past several
    points, one evaluation is done and the next point is the next multiple.
    """

    def __init__(self, every_steps: int | None = None, every_seconds: float | None = None) -> None:
        if (every_steps is None) == (every_seconds is None):
            raise ValueError("give exactly one of every_steps and every_seconds")
        self.every_steps = every_steps
        self.every_seconds = every_seconds
        self._next = float(every_steps or every_seconds)  # type: ignore[arg-type]

    def due(self, steps: int, seconds: float) -> bool:
        """Whether an evaluation is due at this point of training."""
        return self._value(steps, seconds) >= self._next

    def mark(self, steps: int, seconds: float) -> None:
        """Record that an evaluation happened here; the next is at the next multiple."""
        every = float(self.every_steps or self.every_seconds)  # type: ignore[arg-type]
        value = self._value(steps, seconds)
        self._next = (math.floor(value / every) + 1) * every

    def _value(self, steps: int, seconds: float) -> float:
        return float(steps) if self.every_steps is not None else seconds
