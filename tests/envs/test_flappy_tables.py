"""The look-up tables of the batched Flappy engine: exact pipe positions, death masks."""

import numpy as np
import pytest

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy import tables as T
from es_bench.envs.flappy.physics import bird_frame, state_code


def test_pipe_codes_round_trip_every_position_the_game_produces():
    recycled = [C.PIPE_RECYCLE_X]
    while recycled[-1] > -56:  # PLE's repeated x -= 4, rounding below x = 2
        recycled.append(recycled[-1] - C.PIPE_SPEED)
    initial = [x0 - 4.0 * k for x0 in C.PIPE_INITIAL_X for k in range(200) if x0 - 4.0 * k >= -56]
    for x in recycled + initial:
        code = int(T.pipe_code(x))
        assert T.pipe_positions()[code] == x  # bit for bit, not approximately


def test_death_mask_matches_frame_by_frame_rules():
    t = T.step_tables(4)
    rng = np.random.default_rng(0)
    for _ in range(2000):
        vel = int(rng.integers(-8, 11))
        thrust, flapped, flap = (bool(b) for b in rng.random(3) < 0.5)
        y, gap_top = int(rng.integers(-7, 391)), int(rng.integers(25, 193))
        code = int(state_code(np.array([vel]), np.array([thrust]), np.array([flapped]))[0])
        case = code * 2 + flap
        expected_bounds, expected_gap = 0, 0
        yy, vv, th, fl = float(y), float(vel), bool(thrust), bool(flapped)
        for f in range(4):
            if yy >= C.GROUND_DEATH_Y or yy <= C.CEILING_DEATH_Y:
                expected_bounds |= 1 << f
            if yy <= gap_top or yy > gap_top + C.GAP_SAFE_BOTTOM_OFFSET:
                expected_gap |= 1 << f
            yy, vv, th, fl = bird_frame(yy, vv, th, fl, bool(flap))
        at_y = case * T.ROW + y + T.Y_BIAS
        assert t.bounds[at_y] == expected_bounds
        assert t.gap[at_y - gap_top] == expected_gap
        played = 4 if not expected_bounds else (expected_bounds & -expected_bounds).bit_length()
        assert t.played[expected_bounds] == played


def test_frame_skip_beyond_the_vector_limit_is_refused():
    with pytest.raises(ValueError, match="frame_skip must be in"):
        T.step_tables(T.MAX_VECTOR_FRAME_SKIP + 1)
