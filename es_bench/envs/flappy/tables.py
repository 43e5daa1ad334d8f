"""Look-up tables that turn a whole agent step of N birds into a few integer gathers.

The batched engine (:mod:`es_bench.envs.flappy.engine`) keeps every quantity the rules compare
as a small integer, so each rule of an agent step becomes a table indexed by those integers:

* bird y is always an integer (it starts at 256 and moves by integer velocities); the engine
  stores ``y + Y_BIAS``;
* a bird's motion over a step depends only on its *case*,
  ``state_code(vel, thrust, flapped) * 2 + flap`` (152 values, see :mod:`.physics`);
* pipe x takes two families of values, ``4k`` (the initial pipes) and ``397.6 - 4k`` (recycled
  pipes), so ``2.5 * x`` is an integer (``10k`` or ``10k + 4``); the engine stores the *pipe
  code* ``round(2.5 * x) + X_BIAS``. :func:`pipe_positions` maps a code back to the exact float
  that PLE's frame-by-frame subtraction gives (also below zero, where that subtraction rounds).

The death rules of a step become bit masks over its frames (bit ``f`` set where the check at
the start of frame ``f`` kills the bird): ``bounds[case, y]`` for the ground and the ceiling,
``gap[case, y - gap_top]`` for being outside a pipe's gap, and ``window[pipe code]`` for the
frames in which the next pipe is in the collision window. The first death frame is the lowest
set bit of ``(gap & window) | bounds``.

Nothing here restates a rule: every table is the rule function of :mod:`.rules` (or
:func:`~es_bench.envs.flappy.physics.bird_frame`) evaluated at every value the game can produce,
and the code thresholds the engine compares against (recycling, the next pipe) are found by
evaluating the rule at every pipe code, with a check that the rule is such a threshold.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy import rules
from es_bench.envs.flappy.physics import N_VEL, VEL_MIN, step_table

Y_BIAS = 256  # stored bird y = y + Y_BIAS; a live bird has y in [-7, 390]
ROW = 1024  # columns per case in the bounds and gap tables
X_BIAS = 256  # stored pipe code = 2.5 * x + X_BIAS; a pipe has x in [-56, 628]
X_CODES = 2048
CODE_STEP = round(2.5 * C.PIPE_SPEED)  # a pipe's code goes down by 10 per frame
N_CODES = N_VEL * 4  # state codes (vel, thrust, flapped)
N_CASES = N_CODES * 2  # cases (state code, flap)
MAX_VECTOR_FRAME_SKIP = 16  # beyond this a step can reach the pipe after the next one

START_Y = int(rules.BIRD_START[0]) + Y_BIAS  # stored y of a new bird
RECYCLE_CODE = round(2.5 * rules.RECYCLED_PIPE_X) + X_BIAS
INITIAL_CODES = tuple(round(2.5 * x) + X_BIAS for x in C.PIPE_INITIAL_X)


def pipe_code(x: np.ndarray | float) -> np.ndarray:
    """The stored code of pipe positions ``x`` (exact for every x the game produces)."""
    return np.floor(np.asarray(x, dtype=np.float64) * 2.5 + 0.5).astype(np.int64) + X_BIAS


@lru_cache(maxsize=1)
def pipe_positions() -> np.ndarray:
    """Pipe code -> the exact float x the game gives (``float64``, shape ``(X_CODES,)``).

    Codes ``10k + X_BIAS`` are the integers ``4k``; codes ``10k + 4 + X_BIAS`` up to 397.6 are the values that
    PLE's repeated ``x -= 4`` gives from 397.6 (exact above x = 2, rounded below it). Other codes
    are never produced by the game and hold ``(code - X_BIAS) / 2.5``.
    """
    codes = np.arange(X_CODES)
    x = (codes - X_BIAS) / 2.5
    family_zero = (codes - X_BIAS) % CODE_STEP == 0
    x[family_zero] = (codes[family_zero] - X_BIAS) // CODE_STEP * C.PIPE_SPEED
    value, code = rules.RECYCLED_PIPE_X, RECYCLE_CODE
    while code >= 0:  # the chain of recycled positions, subtracting 4 at a time as PLE does
        x[code] = value
        value -= C.PIPE_SPEED
        code -= CODE_STEP
    return x


def _at_every_pipe_code(rule: Callable[[float], bool]) -> np.ndarray:
    """``rule(x)`` for the position ``x`` of every pipe code (bool, shape ``(X_CODES,)``)."""
    return np.array([rule(x) for x in pipe_positions().tolist()], dtype=bool)


def _threshold(holds: np.ndarray) -> int:
    """The code ``c`` such that ``holds`` is true exactly below ``c`` (pipe x grows with the code)."""
    c = int(np.argmin(holds)) if not holds.all() else holds.size
    if not (holds[:c].all() and not holds[c:].any()):
        raise AssertionError("a pipe rule is not a threshold on x; the engine's code test would differ")
    return c


# A pipe is recycled on the frame whose check finds rules.pipe_recycles (x < -52): code < this.
RECYCLE_BELOW_CODE = _threshold(_at_every_pipe_code(rules.pipe_recycles))
# The next pipe is passed once rules.pipe_ahead fails (x <= 31): code <= this.
PASSED_MAX_CODE = _threshold(~_at_every_pipe_code(rules.pipe_ahead)) - 1


def _tabulate(rule: Callable[[float], bool], values: np.ndarray) -> np.ndarray:
    """``rule(v)`` for every element of an integer-valued array (evaluated once per distinct value)."""
    ints = values.astype(np.int64)
    if not np.array_equal(ints, values):
        raise AssertionError("bird heights in the tables must be integers")
    lo, hi = int(ints.min()), int(ints.max())
    table = np.array([rule(float(v)) for v in range(lo, hi + 1)], dtype=bool)
    return table[ints - lo]


def _height_outside_gap(height: float) -> bool:
    # rules.outside_gap depends on y - gap_top only (both are integers in the game)
    return rules.outside_gap(height, 0.0)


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
    hit = _tabulate(rules.hits_bounds, checked)
    bounds = (hit * bits).sum(axis=2, dtype=np.int64).astype(mask_type)
    outside = _tabulate(_height_outside_gap, checked)
    gap = (outside * bits).sum(axis=2, dtype=np.int64).astype(mask_type)

    # the code checked at the start of frame f (clipped: codes below 0 never play)
    frame_codes = np.clip(np.arange(X_CODES)[:, None] - CODE_STEP * np.arange(fs), 0, X_CODES - 1)
    in_window = _at_every_pipe_code(rules.pipe_can_hit)[frame_codes]
    window = (in_window * bits).sum(axis=1, dtype=np.int64).astype(mask_type)
    scores = _at_every_pipe_code(rules.pipe_scores)[frame_codes]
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


@lru_cache(maxsize=16)
def reward_table(frame_skip: int, reward_scheme: str) -> np.ndarray:
    """:func:`~es_bench.envs.flappy.rules.step_reward` of every step outcome, float64.

    A step's outcome is its death mask (which gives whether the bird died and the frames it
    played, see :class:`StepTables`) and whether it scored a pipe (at most one per step): the
    reward of death mask ``m`` and ``passed`` is at ``m + passed * 2 ** frame_skip``.
    """
    played = step_tables(frame_skip).played
    died = np.arange(played.size) != 0
    # step_reward of each distinct (passed, died, frames played), then one entry per mask
    distinct = np.array([[[rules.step_reward(reward_scheme, passed, bool(d), p - d)
                           for p in range(frame_skip + 1)] for d in (0, 1)] for passed in (0, 1)])
    return distinct[:, died.astype(np.intp), played].ravel()


def vel_of_code() -> np.ndarray:
    """State code -> bird velocity (``float64``, shape ``(N_CODES,)``)."""
    return (np.arange(N_CODES) >> 2) + float(VEL_MIN)
