"""The rules of Flappy Bird (PLE's ``FlappyBird``), each written once.

Every rule of the game is one small pure function (or constant) here, and everything that
plays the game uses these and nothing else:

* the scalar engine (:mod:`.scalar_engine`) calls them frame by frame;
* the batched engine's look-up tables (:mod:`.tables`) are built by evaluating them over every
  value the game can produce, so the vector env follows the same rules without restating them;
* the optimal return (:mod:`.reference`) is a sum of :func:`step_reward`.

The bird's motion is :func:`es_bench.envs.flappy.physics.bird_frame`; the numbers are in
:mod:`.constants`. One PLE frame, in PLE's order:

1. collisions are checked on the positions of the previous frame: the bird dies if
   :func:`bird_dies` (ground, ceiling, or a pipe in the collision window with the bird outside
   its gap);
2. a pipe where :func:`pipe_scores` holds gives +1 (exactly once per pipe, since pipes move
   4 px per frame and the scoring window is 4 px wide);
3. a pipe where :func:`pipe_recycles` holds moves to :data:`RECYCLED_PIPE_X` with a new gap
   (:func:`draw_gaps`);
4. the bird moves (:func:`~es_bench.envs.flappy.physics.bird_frame`): a flap (action 1, and
   ``y > -48``) sets ``vel = 0`` and arms the thrust; gravity adds 1 while ``vel < 10`` and no
   thrust is active; an armed thrust adds -9 once (so a flap gives ``vel = -8``) and the frame
   after it has no gravity; then ``y += vel``;
5. every pipe moves ``x -= PIPE_SPEED``.

An agent step repeats its action for ``frame_skip`` frames and stops after the frame in which
the bird dies; its reward is :func:`step_reward`. The observation's "next pipe" is the first
pipe in cyclic order where :func:`pipe_ahead` holds.

The functions take Python scalars and are one expression each: the scalar engine calls them in
its inner loop, where a NumPy call would cost more than the rule.
"""

from __future__ import annotations

import numpy as np

from es_bench.envs.flappy import constants as C

REWARD_SCHEMES = ("paper", "original")

# The bird at the start of an episode: (y, vel, thrust, flapped). PLE starts with a flap armed;
# unlike PLE the velocity is reset between episodes.
BIRD_START = (C.BIRD_START_Y, 0.0, False, True)

# A recycled pipe goes here (then moves with the others in the same frame).
RECYCLED_PIPE_X = C.PIPE_RECYCLE_X

# Pipes never come closer than this (the initial spacing; a recycled pipe lands further back).
# Because the collision window is narrower, at most one pipe, the next one, can kill or score
# in a frame, and only the pipe before it can be recycled: both engines rely on this.
MIN_PIPE_SPACING = C.PIPE_INITIAL_X[1] - C.PIPE_INITIAL_X[0]
assert C.PIPE_HIT_MAX_X - C.PIPE_HIT_MIN_X < MIN_PIPE_SPACING
assert C.SCORE_MIN_X > C.PIPE_HIT_MIN_X and C.SCORE_MAX_X < C.PIPE_HIT_MAX_X


# ----------------------------------------------------------------------------------- death
def hits_bounds(y: float) -> bool:
    """Whether a bird at ``y`` is on the ground (``y >= 380.48``) or at the ceiling (``y <= 0``)."""
    return y >= C.GROUND_DEATH_Y or y <= C.CEILING_DEATH_Y


def pipe_can_hit(x: float) -> bool:
    """Whether a pipe centred at ``x`` is in the collision window (``31 < x < 100``)."""
    return C.PIPE_HIT_MIN_X < x < C.PIPE_HIT_MAX_X


def outside_gap(y: float, gap_top: float) -> bool:
    """Whether a bird at ``y`` is outside the gap (it lives while ``gap_top < y <= gap_top + 76``)."""
    return y <= gap_top or y > gap_top + C.GAP_SAFE_BOTTOM_OFFSET


def bird_dies(y: float, pipe_x: float, gap_top: float) -> bool:
    """Whether the frame's collision check kills a bird at ``y`` next to the pipe ``(pipe_x, gap_top)``."""
    return hits_bounds(y) or (pipe_can_hit(pipe_x) and outside_gap(y, gap_top))


# ----------------------------------------------------------------------------------- pipes
def pipe_scores(x: float) -> bool:
    """Whether a pipe centred at ``x`` scores this frame (``83 <= x < 87``)."""
    return C.SCORE_MIN_X <= x < C.SCORE_MAX_X


def pipe_recycles(x: float) -> bool:
    """Whether a pipe centred at ``x`` has left the screen (``x < -52``); see :data:`RECYCLED_PIPE_X`."""
    return x < C.PIPE_RECYCLE_BELOW_X


def pipe_ahead(x: float) -> bool:
    """Whether a pipe's right edge is still ahead of the bird (PLE's ``getGameState`` "next pipe")."""
    return x + C.PIPE_WIDTH / 2 > C.BIRD_X


def draw_gaps(rng: np.random.Generator, size: int) -> np.ndarray:
    """Draw ``size`` gap tops, uniform in ``{25, ..., 192}`` (PLE's range), from ``rng``.

    Gaps are drawn in blocks: one call for ``k * GAP_BUFFER`` gaps gives the same numbers as
    ``k`` calls for ``GAP_BUFFER``, so the engines may draw any whole number of blocks at once.
    """
    return rng.integers(C.PIPE_GAP_TOP_MIN, C.PIPE_GAP_TOP_MAX + 1, size=size)


# ---------------------------------------------------------------------------------- reward
def step_reward(scheme: str, pipes: int, died: bool, frames_alive: int) -> float:
    """The reward of one agent step.

    Args:
        scheme: ``"paper"`` (the paper's text: +0.1 for a step that ends alive, -1 instead on
            the step of the death, +1 per pipe) or ``"original"`` (the original study's code:
            +0.1 per frame that ends alive, +1 per pipe, -5 on death).
        pipes: Pipes scored in the step.
        died: Whether the bird died in the step.
        frames_alive: Frames of the step after which the bird was alive (``frame_skip``, or the
            frames before the death frame).

    Returns:
        The reward, added in this order (the engines' results agree to the last bit).
    """
    if scheme == "paper":
        return (-1.0 if died else 0.1) + pipes
    return 0.1 * frames_alive + pipes + (-5.0 if died else 0.0)
