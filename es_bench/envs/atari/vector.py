"""The vector Breakout env: ALE's native C++ ``AtariVectorEnv`` with es_bench's scalar settings.

``make_breakout_vector`` is the registered ``vector_entry_point`` of ``es_bench/Breakout-v0``
(``gym.make_vec("es_bench/Breakout-v0", num_envs=n)``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import SyncVectorEnv, VectorEnv, VectorWrapper
from gymnasium.wrappers import TimeLimit

from es_bench.envs.atari.scalar import make_breakout
from es_bench.envs.atari.settings import (
    BREAKOUT_ID,
    FRAME_SKIP,
    GAME,
    MAX_EPISODE_STEPS,
    NOOP_MAX,
    REPEAT_ACTION_PROBABILITY,
    SCREEN_SIZE,
    STACK_SIZE,
    check_bool,
    check_common,
    check_int,
    import_ale_py,
)
from es_bench.errors import bad_value


class AtariVectorScores(VectorWrapper):
    """Add ``raw_reward``/``raw_score`` to ``AtariVectorEnv``'s info and optionally clip rewards.

    ALE's vector env runs with ``reward_clipping=False``; this wrapper keeps the unclipped game
    score per sub-env (reset on the autoreset step that follows an episode's end, the vector
    env's ``NEXT_STEP`` autoreset mode), returns float64 rewards like Gymnasium's
    ``SyncVectorEnv``, clipped to [-1, 1] when ``clip_rewards`` is set, and accepts any integer
    action array.

    Args:
        env: An ``ale_py.vector_env.AtariVectorEnv`` built with ``reward_clipping=False``.
        clip_rewards: Clip the returned rewards to [-1, 1].
    """

    def __init__(self, env: VectorEnv, clip_rewards: bool = False):
        super().__init__(env)
        self.clip_rewards = clip_rewards
        self._score = np.zeros(env.num_envs, dtype=np.float64)
        self._ended = np.zeros(env.num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int] | np.ndarray | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset (all or ``options["reset_mask"]``) sub-envs; see ``AtariVectorEnv.reset``."""
        if isinstance(seed, (list, tuple)):  # AtariVectorEnv takes an int or an array
            seed = np.asarray(seed, dtype=np.int64)
        obs, info = self.env.reset(seed=seed, options=options)
        mask = (options or {}).get("reset_mask")
        which = slice(None) if mask is None else mask
        self._score[which] = 0.0
        self._ended[which] = False
        return obs, dict(info, raw_score=self._score.copy())

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env with ``actions`` (an integer array of shape ``(num_envs,)``)."""
        actions = np.asarray(actions)
        if np.issubdtype(actions.dtype, np.integer) and actions.dtype != np.int64:
            actions = actions.astype(np.int64)
        obs, reward, terminated, truncated, info = self.env.step(actions)
        raw = np.asarray(reward, dtype=np.float64)
        self._score[self._ended] = 0.0  # this step was the sub-env's autoreset
        self._score += raw
        self._ended = np.logical_or(terminated, truncated)
        out = np.clip(raw, -1.0, 1.0) if self.clip_rewards else raw
        return obs, out, terminated, truncated, dict(info, raw_reward=raw, raw_score=self._score.copy())


def make_breakout_vector(
    num_envs: int = 1,
    *,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    repeat_action_probability: float = REPEAT_ACTION_PROBABILITY,
    full_action_space: bool = False,
    noop_max: int = NOOP_MAX,
    clip_rewards: bool = False,
    auto_serve: bool = False,
    num_threads: int = 0,
    render_mode: str | None = None,
) -> VectorEnv:
    """Build ``gym.make_vec("es_bench/Breakout-v0", num_envs)`` on ALE's native vector env.

    ``ale_py.vector_env.AtariVectorEnv("breakout", num_envs, frameskip=4, maxpool=True,
    img_height=84, img_width=84, grayscale=True, stack_num=4, noop_max=noop_max,
    use_fire_reset=True, episodic_life=False, reward_clipping=False,
    max_num_frames_per_episode=4 * max_episode_steps, ...)`` (C++ threads, ``NEXT_STEP``
    autoreset) wrapped in :class:`AtariVectorScores`. ``reset(seed=s)`` seeds sub-env ``i`` with
    ``s + i``.

    Args:
        num_envs: Number of sub-envs.
        max_episode_steps: Agent steps before truncation (``gym.make_vec`` passes the registered
            27,000).
        repeat_action_probability: Sticky-action probability (default 0.25, as the scalar env;
            note ``AtariVectorEnv``'s own default is 0).
        full_action_space: Use ALE's 18 actions instead of Breakout's 4.
        noop_max: Random no-op start bound (0 disables it).
        clip_rewards: Clip rewards to [-1, 1]; ``info["raw_score"]`` stays unclipped.
        auto_serve: Serve for the agent (:class:`~es_bench.envs.atari.scalar.AutoServe`). It
            reads the RAM, which ALE's vector env does not give, so the vector env is then a
            Gymnasium ``SyncVectorEnv`` of scalar envs (``TimeLimit(max_episode_steps)``
            each, sub-env ``i`` seeded ``s + i`` as before), slower per step.
        num_threads: C++ worker threads (0: one per core).
        render_mode: Must be ``None``: ``AtariVectorEnv`` cannot render.

    Returns:
        The vector env; observations ``(num_envs, 4, 84, 84)`` uint8.

    Raises:
        ConfigError: If an argument is out of range, or a render mode is requested.
        MissingDependencyError: If ``ale_py`` is not installed.
    """
    check_common(repeat_action_probability, full_action_space, noop_max, clip_rewards)
    check_bool("auto_serve", auto_serve)
    check_int("num_envs", num_envs, 1)
    check_int("max_episode_steps", max_episode_steps, 1)
    check_int("num_threads", num_threads, 0)
    if render_mode is not None:
        raise bad_value(
            "render_mode",
            render_mode,
            "ALE's AtariVectorEnv cannot render; use gym.make_vec(..., "
            "vectorization_mode='sync', render_mode=...) or a scalar env",
        )
    import_ale_py(BREAKOUT_ID)
    if auto_serve:  # serving reads the RAM, which AtariVectorEnv does not give: scalar envs
        settings = dict(
            repeat_action_probability=repeat_action_probability,
            full_action_space=full_action_space,
            noop_max=noop_max,
            clip_rewards=clip_rewards,
            auto_serve=True,
        )
        steps = int(max_episode_steps)
        return SyncVectorEnv([lambda: TimeLimit(make_breakout(**settings), steps)] * int(num_envs))
    from ale_py.vector_env import AtariVectorEnv  # optional dependency, imported when built

    env = AtariVectorEnv(
        GAME,
        int(num_envs),
        num_threads=int(num_threads),
        max_num_frames_per_episode=int(max_episode_steps) * FRAME_SKIP,
        repeat_action_probability=float(repeat_action_probability),
        full_action_space=bool(full_action_space),
        img_height=SCREEN_SIZE,
        img_width=SCREEN_SIZE,
        grayscale=True,
        stack_num=STACK_SIZE,
        frameskip=FRAME_SKIP,
        maxpool=True,
        noop_max=int(noop_max),
        episodic_life=False,
        life_loss_info=False,
        reward_clipping=False,
        use_fire_reset=True,
    )
    return AtariVectorScores(env, clip_rewards=bool(clip_rewards))
