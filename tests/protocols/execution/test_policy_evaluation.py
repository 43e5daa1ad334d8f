"""Evaluation schedule, the batched evaluator, the pausable training clock."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

from es_bench.protocols.execution.clock import TrainingClock
from es_bench.protocols.execution.policy_evaluation import EvalTimer, PolicyEvaluator, eval_seed


def test_schedule_by_steps_skips_missed_points():
    s = EvalTimer(every_steps=100)
    assert not s.due(99, 0.0)
    assert s.due(100, 0.0)
    s.mark(350, 0.0)  # one long generation jumped past 100..300
    assert not s.due(399, 0.0)
    assert s.due(400, 0.0)


def test_schedule_by_seconds():
    s = EvalTimer(every_seconds=2.5)
    assert not s.due(10**9, 2.4)
    assert s.due(0, 2.5)
    s.mark(0, 2.6)
    assert not s.due(0, 4.9) and s.due(0, 5.0)


def test_schedule_needs_exactly_one():
    with pytest.raises(ValueError):
        EvalTimer()
    with pytest.raises(ValueError):
        EvalTimer(every_steps=1, every_seconds=1.0)
    with pytest.raises(ValueError):
        EvalTimer(every_steps=1, first_steps=1000)
    with pytest.raises(ValueError, match="belong to the geometric schedule"):
        EvalTimer(every_steps=1, ratio=1.5)
    with pytest.raises(ValueError, match="ratio must be a finite number > 1"):
        EvalTimer(first_steps=1000, ratio=1.0)


def test_geometric_due_points():
    # 1000, then x1.25 rounded (1562.5 -> 1562, 1952.5 -> 1952: round half to even)
    s = EvalTimer(first_steps=1000, ratio=1.25)
    assert s.due_points(6000) == [1000, 1250, 1562, 1952, 2440, 3050, 3812, 4765, 5956]
    assert s.ratio == 1.25 and EvalTimer(first_steps=10).ratio == 1.25  # the default
    # a tiny start still advances at least one step per point
    assert EvalTimer(first_steps=1, ratio=1.25).due_points(12) == [1, 2, 3, 4, 5, 6, 8, 10, 12]


def test_geometric_gap_cap_makes_the_tail_regular():
    s = EvalTimer(first_steps=1000, ratio=1.25, max_gap_steps=2000)
    # 7445 -> 9306 (gap 1861), then round(9306 * 1.25) - 9306 = 2326 > 2000: every 2000 steps
    assert s.due_points(16000) == [1000, 1250, 1562, 1952, 2440, 3050, 3812, 4765, 5956, 7445, 9306,
                                   11306, 13306, 15306]
    assert s.geometric_after(10**9) == 9306 + ((10**9 - 9306) // 2000 + 1) * 2000  # no walk


def test_geometric_every_gap_within_20_percent():
    s = EvalTimer(first_steps=1000, ratio=1.25)
    points = s.due_points(10**7)
    gaps = [(b - a) / b for a, b in itertools.pairwise(points)]
    assert max(gaps) <= 0.2 + 1e-3  # 1 - 1/1.25, give or take the rounding to whole steps
    assert len(points) == 42  # log(10**4) / log(1.25) + 1: dense early, few in all


def test_geometric_timer_due_and_missed_points():
    s = EvalTimer(first_steps=1000, ratio=1.25)
    assert not s.due(999, 10**6) and s.due(1000, 0.0)  # steps only, seconds ignored
    s.mark(1000, 0.0)
    assert s.next_due == 1250
    s.mark(2000, 0.0)  # one long generation jumped past 1250, 1562, 1952
    assert s.next_due == 2440 and not s.due(2439, 0.0) and s.due(2440, 0.0)
    s.mark(0, 0.0)  # an evaluation at the start (at_start) leaves the first point due
    assert s.next_due == 1000


def test_timer_from_a_resolved_schedule():
    assert EvalTimer.from_schedule({"every_steps": 300, "every_seconds": None}).every_steps == 300
    geo = EvalTimer.from_schedule(
        {"every_steps": None, "every_seconds": None, "first_steps": 500, "ratio": 2.0, "max_gap_steps": None}
    )
    assert geo.due_points(5000) == [500, 1000, 2000, 4000]


def test_eval_seed_is_derived_and_distinct():
    assert eval_seed(0) == eval_seed(0)
    assert len({eval_seed(s) for s in range(100)}) == 100
    assert all(eval_seed(s) != s for s in range(100))
    assert all(0 <= eval_seed(s) < 2**31 for s in range(100))


class _Constant:
    def __init__(self, action):
        self.action = action
        self.calls = 0

    def predict(self, obs, deterministic=True):
        self.calls += 1
        return np.full(len(obs), self.action), None


def test_evaluator_plays_one_episode_per_env_and_repeats_seeds():
    ev = PolicyEvaluator("CartPole-v1", {}, episodes=4, deterministic=True, max_episode_steps=None, seed=7)
    try:
        a = ev.evaluate(_Constant(0))
        b = ev.evaluate(_Constant(0))
    finally:
        ev.close()
    assert len(a.returns) == 4
    assert a == b  # the same episode seeds every time
    assert all(r == length for r, length in zip(a.returns, a.lengths, strict=True))  # +1 per step
    assert a.mean == pytest.approx(np.mean(a.returns))


def test_evaluator_cap_and_transform():
    ev = PolicyEvaluator("CartPole-v1", {}, episodes=2, deterministic=True, max_episode_steps=3, seed=0)
    seen = []
    try:
        res = ev.evaluate(_Constant(1), obs_transform=lambda o: seen.append(o.shape) or o)
    finally:
        ev.close()
    assert res.lengths == (3, 3)
    assert seen[0] == (2, 4)


def test_clock_excludes_paused_time():
    clock = TrainingClock()
    with clock.paused():
        time.sleep(0.2)
        x = 0
        for i in range(200_000):  # burn CPU while paused
            x += i
    assert clock.seconds() < 0.1
    assert clock.wall_seconds() >= 0.2
    assert clock.cpu_seconds() < 0.05
