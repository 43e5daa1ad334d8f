"""The optimal return of FlappyBird-v0, computed from the engine, and its reference scores.

Pipes move at a constant 4 px per frame whatever the bird does, so the number of pipes that
reach the bird within the episode cap is the same for every seed. A bird that survives every
step of the cap therefore gets the largest possible return:

* ``paper`` scheme: ``0.1 * max_episode_steps + pipes``;
* ``original`` scheme: ``0.1 * frames + pipes`` with ``frames = max_episode_steps * frame_skip``.

:func:`optimal_return` computes ``pipes`` by running the engine with an invincible bird; the
tests check that the perfect player of :mod:`es_bench.envs.flappy.planner` reaches exactly this
return in the real env on seeds where surviving is possible.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from gymnasium.utils import seeding

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.engine import FlappyEngine
from es_bench.envs.flappy.tables import MAX_VECTOR_FRAME_SKIP
from es_bench.envs.reference import ReferenceScores, add_reference, measured_random

FLAPPY_ID = "FlappyBird-v0"


@lru_cache(maxsize=32)
def pipes_within(max_episode_steps: int = C.MAX_EPISODE_STEPS, frame_skip: int = C.FRAME_SKIP) -> int:
    """Number of pipes a bird that survives ``max_episode_steps`` agent steps passes."""
    frames = max_episode_steps * frame_skip
    if frame_skip > MAX_VECTOR_FRAME_SKIP:  # pipes do not depend on the bird: count frame by frame
        frame_skip, max_episode_steps = 1, frames
    engine = FlappyEngine(1, frame_skip=frame_skip)
    engine.invincible = True
    engine.reset([0], [seeding.np_random(0)[0]])
    flap = np.zeros(1, dtype=bool)
    for _ in range(max_episode_steps):
        engine.step(flap)
    return int(engine.score[0])


def optimal_return(
    max_episode_steps: int = C.MAX_EPISODE_STEPS,
    frame_skip: int = C.FRAME_SKIP,
    reward_scheme: str = "paper",
) -> float:
    """The largest return an episode of FlappyBird-v0 can have under the step cap.

    Args:
        max_episode_steps: The episode cap in agent steps (registered: 1000).
        frame_skip: Frames per agent step (default 4).
        reward_scheme: ``"paper"`` or ``"original"``.

    Returns:
        The return of a bird that survives every step and so passes every pipe.
    """
    pipes = pipes_within(max_episode_steps, frame_skip)
    if reward_scheme == "paper":
        return round(0.1 * max_episode_steps + pipes, 6)
    return round(0.1 * max_episode_steps * frame_skip + pipes, 6)


def _register() -> None:
    random, random_source = measured_random(FLAPPY_ID)
    add_reference(ReferenceScores(
        env_id=FLAPPY_ID,
        random=random,
        random_source=random_source,
        optimal=optimal_return(),
        optimal_source=(
            f"computed: survive all {C.MAX_EPISODE_STEPS} steps (0.1 each) and pass all "
            f"{pipes_within()} pipes in {C.MAX_EPISODE_STEPS * C.FRAME_SKIP} frames "
            "(es_bench.envs.flappy.reference.optimal_return)"
        ),
    ))


_register()
