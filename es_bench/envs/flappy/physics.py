"""The bird's equations of motion (PLE's ``BirdPlayer.flap`` + ``update``), in one place.

:func:`bird_frame` is the single source of the bird rules: the scalar engine calls it every
frame, and the batched engine tabulates it once per frame skip (:func:`step_table`) so that a
whole agent step of N birds is a few table look-ups.

A live bird always has ``y > -48`` at the start of a frame (it dies on the frame its ``y <= 0``
is checked, and the velocity is at least -8), so PLE's "no flap above y = -48" rule never
applies to a live bird, and a step's motion depends only on ``(vel, thrust, flapped, action)``.
Velocities are integers from -8 to 10, so there are 19 * 2 * 2 * 2 = 152 distinct cases.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from es_bench.envs.flappy import constants as C

VEL_MIN = -8
VEL_MAX = int(C.MAX_DROP_SPEED)
N_VEL = VEL_MAX - VEL_MIN + 1


def bird_frame(
    y: float, vel: float, thrust: bool, flapped: bool, flap: bool
) -> tuple[float, float, bool, bool]:
    """Advance the bird by one frame.

    Args:
        y: Bird centre y at the start of the frame.
        vel: Vertical velocity.
        thrust: Whether the thrust was applied on the previous frame (PLE ``thrust_time > 0``).
        flapped: Whether a flap is armed.
        flap: Whether the flap key is pressed this frame.

    Returns:
        ``(y, vel, thrust, flapped)`` after the frame.
    """
    if flap and y > C.FLAP_MIN_Y:
        vel = 0.0
        flapped = True
    if vel < C.MAX_DROP_SPEED and not thrust:
        vel = vel + C.GRAVITY
    if flapped and not thrust:
        vel = vel - C.FLAP_POWER
        thrust, flapped = True, True
    else:
        thrust, flapped = False, False
    return y + vel, vel, thrust, flapped


def state_code(vel: np.ndarray, thrust: np.ndarray, flapped: np.ndarray) -> np.ndarray:
    """Encode a bird's motion state ``(vel, thrust, flapped)`` as one integer (vectorised)."""
    return ((vel.astype(np.intp) - VEL_MIN) * 2 + thrust) * 2 + flapped


@dataclass(frozen=True)
class StepTable:
    """The motion of a bird over one agent step, for each of the 152 cases.

    Rows are ``state_code(vel, thrust, flapped) * 2 + flap``.

    Attributes:
        dy_start: ``(152, frame_skip)``: y offset at the start of each frame (where PLE checks
            collisions), relative to the y at the start of the step.
        dy_after: ``(152, frame_skip)``: y offset after each frame's move.
        code_after: ``(152, frame_skip)``: :func:`state_code` after each frame.
    """

    dy_start: np.ndarray
    dy_after: np.ndarray
    code_after: np.ndarray


@lru_cache(maxsize=8)
def step_table(frame_skip: int) -> StepTable:
    """Tabulate :func:`bird_frame` over one agent step of ``frame_skip`` frames."""
    rows = N_VEL * 8
    shape = (rows, frame_skip)
    dy_start, dy_after, vel_after = np.zeros(shape), np.zeros(shape), np.zeros(shape)
    thrust_after, flapped_after = np.zeros(shape, bool), np.zeros(shape, bool)
    for v in range(VEL_MIN, VEL_MAX + 1):
        for thrust0 in (False, True):
            for flapped0 in (False, True):
                for flap in (False, True):
                    code = state_code(np.array([v]), np.array([thrust0]), np.array([flapped0]))
                    r = int(code[0]) * 2 + flap
                    # start high enough that the "y > -48" rule never bites
                    y, vel, thrust, flapped = 1000.0, float(v), thrust0, flapped0
                    for f in range(frame_skip):
                        dy_start[r, f] = y - 1000.0
                        y, vel, thrust, flapped = bird_frame(y, vel, thrust, flapped, flap)
                        dy_after[r, f] = y - 1000.0
                        vel_after[r, f] = vel
                        thrust_after[r, f] = thrust
                        flapped_after[r, f] = flapped
    return StepTable(dy_start, dy_after, state_code(vel_after, thrust_after, flapped_after))
