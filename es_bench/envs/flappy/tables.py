"""Look-up tables that turn a whole agent step of N birds into a few integer gathers.

The batched engine (:mod:`es_bench.envs.flappy.engine`) keeps every quantity the rules compare
as a small integer, so each rule of an agent step becomes a table indexed by those integers:

* bird y is always an integer (it starts at 256 and moves by integer velocities); the engine
  stores ``y + Y_BIAS``;
* a bird's motion over a step depends only on its *case*,
  ``state_code(vel, thrust, flapped) * 2 + flap`` (152 values, see :mod:`.physics`);
* pipe x takes two families of values, ``4k`` (the initial pipes) and ``397.6 - 4k`` (recycled
  pipes), so ``2.5 * x`` is an integer (``10k`` or ``10k + 4``); the engine stores the *pipe
  code* ``round(2.5 * x) + X_BIAS``. :data:`PipeTables.x` maps a code back to the exact float
  that PLE's frame-by-frame subtraction gives (also below zero, where that subtraction rounds).

The death rules of a step become bit masks over its frames (bit ``f`` set where the check at
the start of frame ``f`` kills the bird): ``bounds[case, y]`` for the ground and the ceiling,
``gap[case, y - gap_top]`` for being outside a pipe's gap, and ``window[pipe code]`` for the
frames in which the next pipe is in the collision window. The first death frame is the lowest
set bit of ``(gap & window) | bounds``. Everything here is computed from
:func:`~es_bench.envs.flappy.physics.step_table` and the constants, so the rules keep one source.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.physics import N_VEL, VEL_MIN, step_table

Y_BIAS = 256  # stored bird y = y + Y_BIAS; a live bird has y in [-7, 390]
ROW = 1024  # columns per case in the bounds and gap tables
X_BIAS = 256  # stored pipe code = 2.5 * x + X_BIAS; a pipe has x in [-56, 628]
X_CODES = 2048
N_CODES = N_VEL * 4  # state codes (vel, thrust, flapped)
N_CASES = N_CODES * 2  # cases (state code, flap)
MAX_VECTOR_FRAME_SKIP = 16  # beyond this a step can reach the pipe after the next one

RECYCLE_CODE = round(2.5 * C.PIPE_RECYCLE_X) + X_BIAS
INITIAL_CODES = tuple(round(2.5 * x) + X_BIAS for x in C.PIPE_INITIAL_X)
# a pipe is recycled on the check that sees x < -52, i.e. 2.5 * x < -130
RECYCLE_BELOW_CODE = round(2.5 * C.PIPE_RECYCLE_BELOW_X) + X_BIAS
# the next pipe is passed once its right edge is behind the bird: x <= 31, i.e. 2.5 * x <= 77
PASSED_MAX_CODE = int(np.floor(2.5 * C.PIPE_HIT_MIN_X)) + X_BIAS


def pipe_code(x: np.ndarray | float) -> np.ndarray:
    """The stored code of pipe positions ``x`` (exact for every x the game produces)."""
    return np.floor(np.asarray(x, dtype=np.float64) * 2.5 + 0.5).astype(np.int64) + X_BIAS


@dataclass(frozen=True)
class StepTables:
    """The tables of one agent step of ``frame_skip`` frames.

    Attributes:
        frame_skip: Frames per agent step.
        bounds: ``(N_CASES * ROW,)`` frame masks of ground/ceiling deaths, at ``case * ROW + y + Y_BIAS``.
        gap: ``(N_CASES * ROW,)`` frame masks of "outside the gap", at
            ``case * ROW + y + Y_BIAS - gap_top``.
        window: ``(X_CODES,)`` frame masks of the frames in which a pipe is in the collision window.
        score_frame: ``(X_CODES,)`` the frame whose check scores the pipe, or a large number.
        played: ``(2 ** frame_skip,)`` frames played given the death mask (death frame included).
        dy: ``(N_CASES * (frame_skip + 1),)`` y offset after ``p`` frames, at ``case * (frame_skip + 1) + p``.
        code: Same layout: the state code after ``p`` frames (``p = 0``: the code of the case).
    """

    frame_skip: int
    bounds: np.ndarray
    gap: np.ndarray
    window: np.ndarray
    score_frame: np.ndarray
    played: np.ndarray
    dy: np.ndarray
    code: np.ndarray


@lru_cache(maxsize=8)
def step_tables(frame_skip: int) -> StepTables:
    """Build (once per ``frame_skip``) the tables of :class:`StepTables`."""
    if not 1 <= frame_skip <= MAX_VECTOR_FRAME_SKIP:
        raise ValueError(f"frame_skip must be in [1, {MAX_VECTOR_FRAME_SKIP}], got {frame_skip}")
    fs = frame_skip
    table = step_table(fs)
    mask_type = np.uint8 if fs <= 8 else np.uint16
    bits = (1 << np.arange(fs)).astype(mask_type)

    # the y checked at the start of frame f is y + dy_start[case, f]; the same offsets applied to
    # y - gap_top give the bird's height inside the gap
    ys = np.arange(ROW, dtype=np.float64) - Y_BIAS
    checked = ys[None, :, None] + table.dy_start[:, None, :]  # (case, column, frame)
    hit = (checked >= C.GROUND_DEATH_Y) | (checked <= C.CEILING_DEATH_Y)
    bounds = (hit * bits).sum(axis=2, dtype=np.int64).astype(mask_type)
    outside = (checked <= 0) | (checked > C.GAP_SAFE_BOTTOM_OFFSET)
    gap = (outside * bits).sum(axis=2, dtype=np.int64).astype(mask_type)

    x = pipe_positions()
    codes = np.arange(X_CODES)
    checked_x = np.stack([x[np.clip(codes - 10 * f, 0, X_CODES - 1)] for f in range(fs)], axis=1)
    in_window = (checked_x > C.PIPE_HIT_MIN_X) & (checked_x < C.PIPE_HIT_MAX_X)
    window = (in_window * bits).sum(axis=1, dtype=np.int64).astype(mask_type)
    scores = (checked_x >= C.SCORE_MIN_X) & (checked_x < C.SCORE_MAX_X)
    score_frame = np.where(scores.any(axis=1), scores.argmax(axis=1), 127).astype(np.int64)

    masks = np.arange(1 << fs)
    lowest = np.array([(m & -m).bit_length() for m in masks.tolist()])  # lowest set bit + 1
    played = np.where(masks == 0, fs, lowest).astype(np.int64)

    cases = np.arange(N_CASES)
    dy = np.concatenate([np.zeros((N_CASES, 1)), table.dy_after], axis=1)
    code = np.concatenate([(cases // 2)[:, None], table.code_after], axis=1)
    return StepTables(
        frame_skip=fs,
        bounds=bounds.ravel(), gap=gap.ravel(), window=window, score_frame=score_frame,
        played=played, dy=dy.astype(np.int64).ravel(), code=code.astype(np.intp).ravel(),
    )


@lru_cache(maxsize=1)
def pipe_positions() -> np.ndarray:
    """Pipe code -> the exact float x the game gives (``float64``, shape ``(X_CODES,)``).

    Codes ``10k + X_BIAS`` are the integers ``4k``; codes ``10k + 4 + X_BIAS`` up to 397.6 are the values that
    PLE's repeated ``x -= 4`` gives from 397.6 (exact above x = 2, rounded below it). Other codes
    are never produced by the game and hold ``(code - X_BIAS) / 2.5``.
    """
    codes = np.arange(X_CODES)
    x = (codes - X_BIAS) / 2.5
    family_zero = (codes - X_BIAS) % 10 == 0
    x[family_zero] = (codes[family_zero] - X_BIAS) // 10 * 4.0
    value, code = C.PIPE_RECYCLE_X, RECYCLE_CODE
    while code >= 0:  # the chain of recycled positions, subtracting 4 at a time as PLE does
        x[code] = value
        value -= C.PIPE_SPEED
        code -= 10
    return x


def vel_of_code() -> np.ndarray:
    """State code -> bird velocity (``float64``, shape ``(N_CODES,)``)."""
    return (np.arange(N_CODES) >> 2) + float(VEL_MIN)
