"""Evaluation schedule, the batched evaluator, the pausable training clock."""

from __future__ import annotations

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
