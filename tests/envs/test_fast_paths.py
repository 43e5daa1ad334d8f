"""The shortcuts of the native step: each equals what it replaces, value for value.

The SB3 adapter checks int64 actions with one unsigned comparison instead of ``min``/``max``
and remembers ``round(r, 6)`` of episode returns; the batched engine looks up the observation
in one gather and keeps its pipes ordered from the next pipe on. Bit-for-bit agreement of the
whole step with ``make_vec_env`` and the scalar env is tested in test_sb3_vec_env.py and
test_flappy_vector.py; these tests pin the shortcuts themselves, edge cases included.
"""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from es_bench.envs.flappy.engine import FlappyEngine
from es_bench.envs.flappy.features import normalize_features
from es_bench.envs.sb3_vec_env import RoundedReturns, _outside

INT64 = np.iinfo(np.int64)


def _bits(x: float) -> bytes:
    return struct.pack("<d", x)


@pytest.mark.parametrize("low, stop", [(0, 2), (-3, 4), (5, 6), (INT64.min, 0), (0, INT64.max)])
def test_int64_action_check_equals_min_max(low, stop):
    rng = np.random.default_rng(0)
    for _ in range(500):
        actions = rng.integers(-10, 10, size=rng.integers(1, 6)).astype(np.int64)
        if rng.random() < 0.3:  # the extremes, where a - low wraps around
            actions[0] = rng.choice([INT64.min, INT64.max, INT64.min + 1, INT64.max - 1])
        assert _outside(actions, low, stop) == bool(actions.min() < low or actions.max() >= stop)


def test_other_action_dtypes_keep_min_max():
    assert not _outside(np.array([0.0, 1.0]), 0, 2)
    assert _outside(np.array([0.0, 2.0]), 0, 2)
    assert not _outside(np.array([np.nan, 5.0]), 0, 2)  # as min/max: NaN compares False
    assert _outside(np.array([0, 2], dtype=np.int32), 0, 2)
    assert not _outside(np.array([True, False]), 0, 2)


def test_rounded_returns_are_round_bit_for_bit():
    rng = np.random.default_rng(1)
    rounded = RoundedReturns(max_size=50)
    values = [*(rng.choice([0.1, -1.0, 1.0, 0.7], size=rng.integers(1, 40)).sum() for _ in range(300)),
              *(rng.normal(size=100) * 1e3).tolist(), 0.0, -0.0, math.inf, -math.inf, 1e-7, -4e-7]
    for _ in range(3):  # misses, then hits (and the dict starting over when full)
        for x in values:
            x = float(x)
            assert _bits(rounded[x]) == _bits(round(x, 6)), x
    assert len(rounded) <= 50
    assert math.isnan(rounded[math.nan]) and math.nan not in rounded
    assert _bits(rounded[-0.0]) == _bits(-0.0) and _bits(rounded[0.0]) == _bits(0.0)


def test_observation_is_the_normalized_game_state_while_pipes_rotate():
    """The one-gather observation equals the features computed from PLE-unit state."""
    n = 32
    engine = FlappyEngine(n)
    engine.reset(np.arange(n), [np.random.default_rng(s) for s in range(n)])
    rng = np.random.default_rng(2)
    rotations = 0
    for _ in range(400):
        next_pipe = engine._next_slot.copy()
        raw = engine.game_state()  # flap when low in the next gap, with noise: birds pass pipes
        flap = (raw[:, 0] > raw[:, 3] + 40 + 30 * rng.random(n)) & (raw[:, 1] >= 0)
        engine.step(flap ^ (rng.random(n) < 0.02))
        rotations += int(np.count_nonzero(engine._next_slot != next_pipe))
        for normalize in (False, True):
            raw = engine.game_state()
            want = (normalize_features(raw) if normalize else raw).astype(np.float32)
            live = engine.alive  # a dead bird's features may leave the tabulated range
            assert np.array_equal(engine.observation(normalize)[live], want[live])
        dead = np.flatnonzero(~engine.alive)
        engine.reset(dead)
    assert rotations > 50  # birds passed pipes: the pipe ranks were rotated
