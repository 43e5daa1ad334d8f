"""The computed optimal return of FlappyBird-v0, checked against a perfect player in the env."""

import gymnasium as gym
import pytest

import es_bench  # noqa: F401
from es_bench.envs import reference_scores
from es_bench.envs.flappy.planner import plan_episode
from es_bench.envs.flappy.reference import optimal_return, pipes_within


def test_optimal_return_formula():
    pipes = pipes_within(1000, 4)
    assert 100 < pipes < 110  # one pipe per ~37.7 frames after the first at frame 65
    assert optimal_return() == pytest.approx(0.1 * 1000 + pipes)
    assert optimal_return(reward_scheme="original") == pytest.approx(0.1 * 4000 + pipes)
    assert reference_scores("FlappyBird-v0").optimal == optimal_return()


@pytest.mark.parametrize("seed", [0, 1])
def test_perfect_bird_reaches_the_optimal_return(seed):
    plan = plan_episode(seed)
    assert plan.survived
    env = gym.make("FlappyBird-v0")
    env.reset(seed=seed)
    total, trunc, term = 0.0, False, False
    for action in plan.actions:
        _, r, term, trunc, info = env.step(action)
        total += r
        if term or trunc:
            break
    assert trunc and not term
    assert total == pytest.approx(optimal_return(), abs=1e-9)
    assert info["score"] == pipes_within()


def test_no_policy_beats_the_optimal_return_on_a_short_cap():
    # on a 150-step cap the planner's best bird is exactly at the bound
    plan = plan_episode(1, max_steps=150)
    env = gym.make("FlappyBird-v0", max_episode_steps=150)
    env.reset(seed=1)
    total = sum(env.step(a)[1] for a in plan.actions)
    assert total == pytest.approx(optimal_return(max_episode_steps=150), abs=1e-9)


def test_planner_reports_infeasible_seed():
    # seed 3 has a gap sequence that PLE's climb rate (16 px per step) cannot fly
    plan = plan_episode(3)
    assert not plan.survived
    env = gym.make("FlappyBird-v0")
    env.reset(seed=3)
    steps = 0
    for action in plan.actions:
        _, _, term, _, _ = env.step(action)
        steps += 1
        if term:
            break
    assert term and steps == len(plan.actions)
