"""The rules of Flappy Bird (es_bench.envs.flappy.rules): PLE's numbers, and the tables built from them."""

import numpy as np
import pytest

from es_bench.envs.flappy import rules
from es_bench.envs.flappy import tables as T


def test_death_rules_are_ples():
    assert rules.hits_bounds(380.48) and rules.hits_bounds(381.0) and not rules.hits_bounds(380.0)
    assert rules.hits_bounds(0.0) and not rules.hits_bounds(1.0)
    assert not rules.pipe_can_hit(31.0) and rules.pipe_can_hit(31.6) and rules.pipe_can_hit(99.6)
    assert not rules.pipe_can_hit(100.0)
    assert rules.outside_gap(100.0, 100) and not rules.outside_gap(101.0, 100)
    assert not rules.outside_gap(176.0, 100) and rules.outside_gap(177.0, 100)
    assert rules.bird_dies(150.0, 60.0, 100) is False
    assert rules.bird_dies(90.0, 60.0, 100) and not rules.bird_dies(90.0, 20.0, 100)
    assert rules.bird_dies(390.0, 300.0, 100)


def test_pipe_rules_are_ples():
    assert rules.pipe_scores(83.0) and rules.pipe_scores(86.6) and not rules.pipe_scores(87.0)
    assert not rules.pipe_scores(82.6)
    assert rules.pipe_recycles(-52.4) and not rules.pipe_recycles(-52.0)
    assert rules.pipe_ahead(31.6) and not rules.pipe_ahead(31.0)
    assert rules.RECYCLED_PIPE_X == 397.6
    gaps = rules.draw_gaps(np.random.default_rng(0), 10_000)
    assert gaps.min() == 25 and gaps.max() == 192


@pytest.mark.parametrize(("scheme", "pipes", "died", "frames_alive", "reward"), [
    ("paper", 0, False, 4, 0.1),
    ("paper", 1, False, 4, 1.1),
    ("paper", 0, True, 2, -1.0),
    ("paper", 1, True, 0, 0.0),
    ("original", 0, False, 4, 0.4),
    ("original", 1, False, 4, 1.4),
    ("original", 0, True, 3, 0.1 * 3 - 5.0),
    ("original", 1, True, 1, 0.1 + 1 - 5.0),
])
def test_step_reward(scheme, pipes, died, frames_alive, reward):
    assert rules.step_reward(scheme, pipes, died, frames_alive) == reward


@pytest.mark.parametrize("frame_skip", [1, 4, 9, 16])
@pytest.mark.parametrize("scheme", rules.REWARD_SCHEMES)
def test_reward_table_is_step_reward_of_every_outcome(frame_skip, scheme):
    table = T.reward_table(frame_skip, scheme)
    played = T.step_tables(frame_skip).played
    size = 1 << frame_skip
    rng = np.random.default_rng(frame_skip)
    for mask in {0, 1, size - 1, *rng.integers(0, size, 50).tolist()}:
        died = mask != 0
        for passed in (0, 1):
            expected = rules.step_reward(scheme, passed, died, int(played[mask]) - died)
            assert table[mask + passed * size] == expected  # bit for bit


def test_pipe_code_thresholds_follow_the_rules():
    positions = [rules.RECYCLED_PIPE_X]
    while positions[-1] > -60:
        positions.append(positions[-1] - 4.0)
    positions += [x0 - 4.0 * k for x0 in (340.0, 484.0, 628.0) for k in range(200) if x0 - 4.0 * k >= -60]
    for x in positions:
        code = int(T.pipe_code(x))
        assert rules.pipe_recycles(x) == (code < T.RECYCLE_BELOW_CODE), x
        assert rules.pipe_ahead(x) == (code > T.PASSED_MAX_CODE), x


def test_window_and_score_tables_follow_the_rules():
    t = T.step_tables(4)
    x = T.pipe_positions()
    for code in range(T.X_BIAS - 60 * 10 // 4, T.X_CODES):
        for f in range(4):
            at = x[max(code - 10 * f, 0)]
            assert bool(t.window[code] >> f & 1) == rules.pipe_can_hit(at), (code, f)
        scored = [f for f in range(4) if rules.pipe_scores(x[max(code - 10 * f, 0)])]
        assert t.score_frame[code] == (scored[0] if scored else 127)
