"""Evaluation of a model on a separate env, and the schedule that decides when to evaluate.

The evaluation env is built once per run (``gym.make_vec`` with one sub-env per episode, so a
whole evaluation is one batched ``predict`` per step) and reset with a seed derived from the run
seed; each evaluation of a run plays the same episode seeds, so points of one curve differ by
the policy only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from es_bench.protocols.study.schema import GEOMETRIC_RATIO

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
        env_id: Gymnasium id as the protocol writes it (made as
            :func:`~es_bench.protocols.study.envs.make_id` of it).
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

        from es_bench.protocols.study.envs import make_id

        self.episodes = episodes
        self.deterministic = deterministic
        self.max_episode_steps = max_episode_steps
        self.seed = seed
        self.envs = gym.make_vec(make_id(env_id), num_envs=episodes, **env_kwargs)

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
    """Decides when an evaluation is due: every N env steps or T seconds, or geometrically.

    The geometric schedule's due points are ``first_steps``, then each the previous one times
    ``ratio`` rounded to whole steps (at least one step more), with the gap capped at
    ``max_gap_steps``: ``next = max(p + 1, min(round(p * ratio), p + max_gap_steps))``.

    Missed points are not made up: after a long generation (ES) that jumps past several
    points, one evaluation is done and the next point is the first one after it. An evaluation
    therefore happens at the first callback at or after a due point, and the gap between two
    evaluations is at most the schedule's gap plus one callback interval (one generation for
    ESAlgo, one vector step for SB3 algorithms).

    Args:
        every_steps: Evaluate every this many env steps.
        every_seconds: Evaluate every this many training seconds.
        first_steps: The geometric schedule's first due point (env steps).
        ratio: The geometric schedule's ratio (> 1; default 1.25).
        max_gap_steps: The geometric schedule's largest gap (None: uncapped).

    Raises:
        ValueError: Unless exactly one of ``every_steps``, ``every_seconds``, ``first_steps``
            is given, or if ``ratio`` is not > 1.
    """

    def __init__(
        self,
        every_steps: int | None = None,
        every_seconds: float | None = None,
        *,
        first_steps: int | None = None,
        ratio: float | None = None,
        max_gap_steps: int | None = None,
    ) -> None:
        if sum(x is not None for x in (every_steps, every_seconds, first_steps)) != 1:
            raise ValueError("give exactly one of every_steps, every_seconds and first_steps")
        if first_steps is None and (ratio is not None or max_gap_steps is not None):
            raise ValueError("ratio and max_gap_steps belong to the geometric schedule (first_steps)")
        ratio = GEOMETRIC_RATIO if ratio is None else float(ratio)
        if first_steps is not None and not (ratio > 1.0 and math.isfinite(ratio)):
            raise ValueError(f"ratio must be a finite number > 1, got {ratio}")
        self.every_steps = every_steps
        self.every_seconds = every_seconds
        self.first_steps = first_steps
        self.ratio = ratio
        self.max_gap_steps = max_gap_steps
        if first_steps is not None:
            self._next = float(first_steps)
        else:
            self._next = float(every_steps or every_seconds)  # type: ignore[arg-type]

    @classmethod
    def from_schedule(cls, schedule: Mapping[str, Any]) -> EvalTimer:
        """The timer of a protocol's ``eval`` mapping (a run's resolved ``eval`` config)."""
        return cls(
            schedule.get("every_steps"),
            schedule.get("every_seconds"),
            first_steps=schedule.get("first_steps"),
            ratio=schedule.get("ratio"),
            max_gap_steps=schedule.get("max_gap_steps"),
        )

    @property
    def next_due(self) -> float:
        """The next due point (env steps, or training seconds for ``every_seconds``)."""
        return self._next

    def due(self, steps: int, seconds: float) -> bool:
        """Whether an evaluation is due at this point of training."""
        return self._value(steps, seconds) >= self._next

    def mark(self, steps: int, seconds: float) -> None:
        """Record that an evaluation happened here; the next is the first due point after it."""
        value = self._value(steps, seconds)
        if self.first_steps is not None:
            self._next = float(self.geometric_after(int(value)))
            return
        every = float(self.every_steps or self.every_seconds)  # type: ignore[arg-type]
        self._next = (math.floor(value / every) + 1) * every

    def geometric_after(self, steps: int) -> int:
        """The first due point of the geometric schedule strictly after ``steps``."""
        p = int(self.first_steps)  # type: ignore[arg-type]
        gap_cap = self.max_gap_steps
        while p <= steps:
            nxt = max(p + 1, round(p * self.ratio))
            if gap_cap is not None and nxt - p >= gap_cap:  # the linear tail: jump straight there
                return p + (math.floor((steps - p) / gap_cap) + 1) * gap_cap
            p = nxt
        return p

    def due_points(self, limit: int) -> list[int]:
        """The geometric schedule's due points up to ``limit`` env steps (for docs and tests)."""
        points: list[int] = []
        p = self.geometric_after(-1)
        while p <= limit:
            points.append(p)
            p = self.geometric_after(p)
        return points

    def _value(self, steps: int, seconds: float) -> float:
        return float(steps) if self.every_seconds is None else seconds
