"""Validation of the keyword arguments shared by the scalar and the vector Flappy Bird env."""

from __future__ import annotations

from es_bench.envs.flappy.rules import REWARD_SCHEMES
from es_bench.errors import bad_value

RENDER_MODES = ("human", "rgb_array")


def check_options(frame_skip: object, reward_scheme: object, render_mode: object) -> None:
    """Raise a one-line ConfigError for a bad ``frame_skip``, ``reward_scheme`` or ``render_mode``."""
    if isinstance(frame_skip, bool) or not isinstance(frame_skip, int) or frame_skip < 1:
        raise bad_value("frame_skip", frame_skip, "use an integer >= 1 (the default is 4)")
    if reward_scheme not in REWARD_SCHEMES:
        raise bad_value("reward_scheme", reward_scheme, f"use one of {list(REWARD_SCHEMES)}")
    if render_mode is not None and render_mode not in RENDER_MODES:
        raise bad_value("render_mode", render_mode, f"use None or one of {list(RENDER_MODES)}")


def check_max_episode_steps(max_episode_steps: object) -> None:
    """Raise a one-line ConfigError unless ``max_episode_steps`` is None or a positive int."""
    if max_episode_steps is None:
        return
    if (isinstance(max_episode_steps, bool) or not isinstance(max_episode_steps, int)
            or max_episode_steps < 1):
        raise bad_value("max_episode_steps", max_episode_steps, "use None or an integer >= 1")
