"""The optimal and never-flap returns of FlappyBird-v0, computed from the rules, and its reference scores.

Pipes move at a constant 4 px per frame whatever the bird does, so the pipes that reach the
bird in each step of the episode are the same for every seed. A bird that survives every step
of the cap therefore gets the largest possible return: the sum of
:func:`~es_bench.envs.flappy.rules.step_reward` over the steps, with no death and every pipe
scored, i.e.

* ``paper`` scheme: ``0.1 * max_episode_steps + pipes``;
* ``original`` scheme: ``0.1 * frames + pipes`` with ``frames = max_episode_steps * frame_skip``.

:func:`optimal_return` finds the pipes of each step by running the engine with an invincible
bird; the tests check that the perfect player of :mod:`es_bench.envs.flappy.planner` reaches
exactly this return in the real env on seeds where surviving is possible.

The trivial policy of Flappy Bird never flaps: the bird falls from its start and hits the ground
before the first pipe reaches it, whatever the seed, so :func:`never_flap_return` is exact too
(``paper`` scheme: 8 steps of +0.1, then -1 on the ninth).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from gymnasium.utils import seeding

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.engine import FlappyEngine
from es_bench.envs.flappy.rules import step_reward
from es_bench.envs.flappy.scalar_engine import ScalarFlappyEngine
from es_bench.envs.flappy.tables import MAX_VECTOR_FRAME_SKIP
from es_bench.envs.scores import ReferenceScores, measured_random

FLAPPY_ID = C.ENV_ID


@lru_cache(maxsize=32)
def pipes_per_step(
    max_episode_steps: int = C.MAX_EPISODE_STEPS, frame_skip: int = C.FRAME_SKIP
) -> tuple[int, ...]:
    """Pipes scored in each agent step by a bird that survives ``max_episode_steps`` steps."""
    if frame_skip > MAX_VECTOR_FRAME_SKIP:  # pipes do not depend on the bird: count frame by frame
        frames = pipes_per_step(max_episode_steps * frame_skip, 1)
        return tuple(sum(frames[i:i + frame_skip]) for i in range(0, len(frames), frame_skip))
    engine = FlappyEngine(1, frame_skip=frame_skip)
    engine.invincible = True
    engine.reset([0], [seeding.np_random(0)[0]])
    flap = np.zeros(1, dtype=bool)
    return tuple(int(engine.step(flap)[2][0]) for _ in range(max_episode_steps))


def pipes_within(max_episode_steps: int = C.MAX_EPISODE_STEPS, frame_skip: int = C.FRAME_SKIP) -> int:
    """Number of pipes a bird that survives ``max_episode_steps`` agent steps passes."""
    return sum(pipes_per_step(max_episode_steps, frame_skip))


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
        The return of a bird that survives every step and so passes every pipe, rounded to
        6 decimals (the float sum of the step rewards).
    """
    total = sum(step_reward(reward_scheme, pipes, False, frame_skip)
                for pipes in pipes_per_step(max_episode_steps, frame_skip))
    return round(total, 6)


def never_flap_return(
    max_episode_steps: int = C.MAX_EPISODE_STEPS,
    frame_skip: int = C.FRAME_SKIP,
    reward_scheme: str = "paper",
) -> float:
    """The return of the policy that never flaps (the trivial policy of FlappyBird-v0).

    Played by the scalar engine until the bird dies (or the cap); the tests check it is the
    same in the registered env on every seed tried.

    Args:
        max_episode_steps: The episode cap in agent steps (registered: 1000).
        frame_skip: Frames per agent step (default 4).
        reward_scheme: ``"paper"`` or ``"original"``.

    Returns:
        The episode's return, rounded to 6 decimals.
    """
    engine = ScalarFlappyEngine(frame_skip=frame_skip, reward_scheme=reward_scheme)
    engine.reset(seeding.np_random(0)[0])
    total = 0.0
    for _ in range(max_episode_steps):
        reward, died = engine.step(False)
        total += reward
        if died:
            break
    return round(total, 6)


def references() -> tuple[ReferenceScores, ...]:
    """The reference scores of FlappyBird-v0 (collected by :mod:`es_bench.envs.reference`)."""
    random, random_source = measured_random(FLAPPY_ID)
    return (ReferenceScores(
        env_id=FLAPPY_ID,
        random=random,
        random_source=random_source,
        optimal=optimal_return(),
        optimal_source=(
            f"computed: survive all {C.MAX_EPISODE_STEPS} steps (0.1 each) and pass all "
            f"{pipes_within()} pipes in {C.MAX_EPISODE_STEPS * C.FRAME_SKIP} frames "
            "(es_bench.envs.flappy.reference.optimal_return)"
        ),
        trivial=never_flap_return(),
        trivial_source=(
            "computed: never flap; the bird falls to the ground before the first pipe on every "
            "seed (es_bench.envs.flappy.reference.never_flap_return)"
        ),
    ),)
