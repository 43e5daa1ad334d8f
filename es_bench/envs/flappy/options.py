"""Validation of the keyword arguments shared by the scalar and the vector Flappy Bird env."""

from __future__ import annotations

from es_bench.envs.flappy.constants import FPS
from es_bench.envs.flappy.rules import REWARD_SCHEMES
from es_bench.errors import bad_value

RENDER_MODES = ("human", "rgb_array")
VECTOR_RENDER_MODES = ("rgb_array",)  # as Gymnasium's CartPoleVectorEnv


def render_fps(frame_skip: int) -> int | float:
    """Rendered frames per second: one frame per agent step, which plays ``frame_skip`` game frames.

    The game runs at :data:`~es_bench.envs.flappy.constants.FPS` (30) frames per second, so at
    the default frame skip of 4 a video of one frame per step plays at 7.5 frames per second.
    The value is an ``int`` where the division is exact (``gymnasium.utils.play`` wants one).
    """
    fps = FPS / frame_skip
    return int(fps) if fps.is_integer() else fps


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
