"""Breakout's settings (ids, frame skip, screen, caps, reference numbers) and argument checks.

Shared by the scalar wrappers (:mod:`.scalar`) and the vector env (:mod:`.vector`).
"""

from __future__ import annotations

import numbers
from types import ModuleType
from typing import Any

import numpy as np

from es_bench.errors import bad_value, missing_dependency

BREAKOUT_ID = "es_bench/Breakout-v0"
BREAKOUT_RAM_ID = "es_bench/BreakoutRAM-v0"
GAME = "breakout"
FRAME_SKIP = 4
EMULATOR_FPS = 60  # the Atari 2600 (NTSC) draws 60 frames a second
SCREEN_SIZE = 84
STACK_SIZE = 4
NOOP_MAX = 30
MAX_EPISODE_STEPS = 27_000  # agent steps; x FRAME_SKIP = 108,000 frames
REPEAT_ACTION_PROBABILITY = 0.25  # ALE v5 / Machado et al. (2018) sticky actions
RAM_SIZE = 128
#: FIRE's index in Breakout's minimal action set (NOOP, FIRE, RIGHT, LEFT) and in ALE's full 18.
FIRE_ACTION = 1
#: Breakout's RAM byte of the ball's height: 0 while no ball is in play (``auto_serve`` serves then).
BALL_Y_RAM = 101

HUMAN_SCORE = 30.5
GAME_MAX_SCORE = 864.0  # two walls of 432 points; the game ends after the second


def render_fps(frame_skip: int = FRAME_SKIP) -> int | float:
    """Rendered frames per second: one frame per agent step, which plays ``frame_skip`` emulator frames.

    The emulator runs at :data:`EMULATOR_FPS` (60) frames per second, so at the frame skip of 4
    a video of one frame per agent step plays in real time at 15 frames per second (ALE's
    ``AtariEnv`` says 30, which would play it at double speed). An ``int`` where the division
    is exact, as for ``FlappyBird-v0``.
    """
    fps = EMULATOR_FPS / frame_skip
    return int(fps) if fps.is_integer() else fps


def import_ale_py(env_id: str = BREAKOUT_ID) -> ModuleType:
    """Import ``ale_py`` or raise :class:`~es_bench.errors.MissingDependencyError` with the install hint."""
    # ale_py is a heavy optional dependency (the "atari" extra): imported only when an env is
    # built, so that `import es_bench` works, and stays fast, without it
    try:
        import ale_py
    except ImportError as e:
        raise missing_dependency("ale_py", "atari", env_id) from e
    return ale_py


def check_int(name: str, value: Any, low: int) -> None:
    """Raise a one-line ConfigError unless ``value`` is an integer >= ``low``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise bad_value(name, value, f"use an integer >= {low}")


def check_bool(name: str, value: Any) -> None:
    """Raise a one-line ConfigError unless ``value`` is a bool."""
    if not isinstance(value, (bool, np.bool_)):
        raise bad_value(name, value, "use True or False")


def check_common(
    repeat_action_probability: Any, full_action_space: Any, noop_max: Any, clip_rewards: Any
) -> None:
    """Check the arguments the scalar and the vector factories share."""
    p = repeat_action_probability
    if isinstance(p, bool) or not isinstance(p, numbers.Real) or not 0.0 <= p <= 1.0:
        raise bad_value(
            "repeat_action_probability",
            p,
            "use a probability in [0, 1] (0.25, the default, is ALE v5's sticky actions; 0 is a "
            "deterministic emulator)",
        )
    check_bool("full_action_space", full_action_space)
    check_int("noop_max", noop_max, 0)
    check_bool("clip_rewards", clip_rewards)
