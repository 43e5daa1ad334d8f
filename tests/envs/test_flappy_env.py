"""FlappyBird-v0 (scalar env): checkers, seeding, physics facts, rewards, truncation, errors."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import es_bench  # noqa: F401  (registers the env)
from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.env import FlappyBirdEnv
from es_bench.envs.flappy.planner import plan_episode
from es_bench.envs.flappy.scalar_engine import ScalarFlappyEngine
from es_bench.errors import ConfigError


def rollout(env, seed, actions):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    rewards = []
    for a in actions:
        obs, r, term, trunc, _ = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


@pytest.mark.filterwarnings("error")  # a checker warning fails the test
def test_gymnasium_check_env_passes_with_render_checks():
    check_env(gym.make("FlappyBird-v0", render_mode="rgb_array").unwrapped)


@pytest.mark.filterwarnings("error")
def test_sb3_check_env_passes():
    sb3_check_env(gym.make("FlappyBird-v0"), warn=True)


def test_also_reachable_with_module_prefix():
    env = gym.make("es_bench:FlappyBird-v0")
    assert isinstance(env.unwrapped, FlappyBirdEnv)
    assert env.spec.max_episode_steps == C.MAX_EPISODE_STEPS


def test_spaces():
    env = gym.make("FlappyBird-v0")
    assert env.action_space == gym.spaces.Discrete(2)
    assert env.observation_space.shape == (8,)
    assert env.observation_space.dtype == np.float32
    raw = gym.make("FlappyBird-v0", normalize_obs=False)
    obs, _ = raw.reset(seed=0)
    assert obs[0] == C.BIRD_START_Y and obs[1] == 0.0
    assert obs[2] == pytest.approx(340 - 57)  # first pipe centre minus bird x


def test_same_seed_same_episode_and_different_seed_differs():
    actions = np.random.default_rng(0).integers(0, 2, 300)
    a_obs, a_rew = rollout(gym.make("FlappyBird-v0"), 7, actions)
    b_obs, b_rew = rollout(gym.make("FlappyBird-v0"), 7, actions)
    c_obs, _ = rollout(gym.make("FlappyBird-v0"), 8, actions)
    assert np.array_equal(a_obs, b_obs) and np.array_equal(a_rew, b_rew)
    assert not np.array_equal(a_obs[0], c_obs[0])  # gaps differ


def test_velocity_is_reset_between_episodes():
    # PLE keeps the previous episode's velocity; es_bench does not.
    env = gym.make("FlappyBird-v0", normalize_obs=False)
    env.reset(seed=0)
    term = False
    while not term:
        _, _, term, _, _ = env.step(0)
    obs, _ = env.reset()
    assert obs[1] == 0.0 and obs[0] == C.BIRD_START_Y


def test_one_agent_step_moves_pipes_16_px():
    env = FlappyBirdEnv(normalize_obs=False)
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(0)
    assert obs0[2] - obs1[2] == pytest.approx(4 * C.PIPE_SPEED) == 16.0


def test_flap_gives_velocity_minus_8_then_one_frame_without_gravity():
    eng = ScalarFlappyEngine(frame_skip=1)
    eng.reset(np.random.default_rng(0))
    for _ in range(6):  # let the initial flap finish and the bird fall a little
        eng.step(False)
    y0 = eng.y
    eng.step(True)
    assert eng.vel == -8.0 and eng.y == y0 - 8.0
    eng.step(False)  # thrust frame: no gravity
    assert eng.vel == -8.0 and eng.y == y0 - 16.0
    eng.step(False)
    assert eng.vel == -7.0


def test_velocity_caps_at_max_drop_speed():
    eng = ScalarFlappyEngine(frame_skip=1)
    eng.reset(np.random.default_rng(0))
    for _ in range(25):
        eng.step(False)
    assert eng.vel == C.MAX_DROP_SPEED


def test_gap_tops_are_uniform_in_ple_bounds():
    env = FlappyBirdEnv(normalize_obs=False)
    tops = []
    for seed in range(300):
        obs, _ = env.reset(seed=seed)
        tops += [obs[3], obs[6]]
    tops = np.array(tops)
    assert tops.min() >= C.PIPE_GAP_TOP_MIN and tops.max() <= C.PIPE_GAP_TOP_MAX
    assert tops.min() <= 30 and tops.max() >= 187  # both ends are reached
    assert set(np.unique(tops)) <= set(range(25, 193))


def test_ground_death_terminates_with_minus_one():
    env = FlappyBirdEnv(normalize_obs=False)
    env.reset(seed=0)
    rewards = []
    term = False
    while not term:
        obs, r, term, trunc, _ = env.step(0)
        rewards.append(r)
    assert not trunc
    assert rewards[-1] == -1.0 and all(r == pytest.approx(0.1) for r in rewards[:-1])
    # the bird died on the ground: the frame before death had y >= 380.48 (then moved once more)
    assert obs[0] - obs[1] >= C.GROUND_DEATH_Y


def test_ceiling_death():
    eng = ScalarFlappyEngine(frame_skip=1)
    eng.reset(np.random.default_rng(0))
    eng.y = 5.0
    eng.vel = 0.0
    while eng.alive:
        eng.step(True)
    assert eng.y - eng.vel <= C.CEILING_DEATH_Y


def test_pipe_collision_outside_gap_kills():
    eng = ScalarFlappyEngine(frame_skip=1)
    eng.reset(np.random.default_rng(0))
    eng.pipe_x[0] = 60.0  # inside the hit window 31 < x < 100
    eng.pipe_gap_top[0] = 100
    eng.y, eng.vel, eng.flapped = 100.0, 0.0, False  # y <= gap top: dead
    eng.step(False)
    assert not eng.alive
    eng.reset(np.random.default_rng(0))
    eng.pipe_x[0] = 60.0
    eng.pipe_gap_top[0] = 100
    eng.y, eng.vel, eng.flapped = 176.0, 0.0, False  # y == gap top + 76: still alive
    eng.step(False)
    assert eng.alive


def test_each_pipe_scores_exactly_once():
    eng = ScalarFlappyEngine(frame_skip=1)
    eng.reset(np.random.default_rng(0))
    # keep the bird in every gap by teleporting it (tests scoring, not flying)
    scored_x = []
    for _ in range(2000):
        xs = list(eng.pipe_x)
        for k, x in enumerate(xs):
            if C.PIPE_HIT_MIN_X - 8 < x < C.PIPE_HIT_MAX_X + 8:
                eng.y = eng.pipe_gap_top[k] + 40.0
        eng.vel, eng.flapped = 0.0, False
        before = eng.score
        eng.step(False)
        assert eng.alive
        if eng.score > before:
            scored_x.append(min(x for x in xs if x >= C.SCORE_MIN_X - 1))
    crossings = 0
    # pipes cross the bird line at x = 83..87 once each; count them independently
    eng2 = ScalarFlappyEngine(frame_skip=1)
    eng2.reset(np.random.default_rng(0))
    for _ in range(2000):
        before = list(eng2.pipe_x)
        eng2.y, eng2.vel, eng2.flapped = 200.0, 0.0, False
        eng2.alive = True
        eng2.step(False)
        crossings += sum(1 for x in before if C.SCORE_MIN_X <= x < C.SCORE_MAX_X)
    assert len(scored_x) == crossings > 40


@pytest.mark.parametrize(("scheme", "alive_reward", "death_reward"),
                         [("paper", 0.1, -1.0), ("original", 0.4, -5.0)])
def test_reward_schemes(scheme, alive_reward, death_reward):
    env = FlappyBirdEnv(reward_scheme=scheme)
    env.reset(seed=0)
    rewards, term = [], False
    while not term:
        _, r, term, _, info = env.step(0)
        rewards.append(r)
    assert info["score"] == 0
    assert rewards[0] == pytest.approx(alive_reward)
    if scheme == "paper":
        assert rewards[-1] == death_reward
    else:  # +0.1 for each frame survived in the death step, then -5
        assert death_reward <= rewards[-1] < death_reward + 0.4


def test_pipe_reward_is_added():
    plan = plan_episode(0, max_steps=120)
    env = FlappyBirdEnv()
    env.reset(seed=0)
    got = [env.step(a)[1] for a in plan.actions]
    assert any(r == pytest.approx(1.1) for r in got)  # +0.1 step, +1 pipe


def test_truncation_at_registered_cap():
    env = gym.make("FlappyBird-v0", max_episode_steps=5)
    env.reset(seed=0)
    for _ in range(4):
        _, _, term, trunc, _ = env.step(0)
        assert not term and not trunc
    _, _, term, trunc, _ = env.step(0)
    assert trunc and not term
    assert gym.spec("FlappyBird-v0").max_episode_steps == 1000


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"frame_skip": 0}, "invalid frame_skip: got 0; use an integer >= 1"),
    ({"frame_skip": 2.5}, "invalid frame_skip: got 2.5"),
    ({"reward_scheme": "clipped"}, "invalid reward_scheme: got 'clipped'; use one of ['paper', 'original']"),
    ({"render_mode": "ansi"}, "invalid render_mode: got 'ansi'"),
])
def test_bad_kwargs_raise_clear_error(kwargs, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        gym.make("FlappyBird-v0", **kwargs)


def test_invalid_action_and_step_after_end():
    env = FlappyBirdEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="actions are 0"):
        env.step(2)
    term = False
    while not term:
        _, _, term, _, _ = env.step(0)
    with pytest.raises(RuntimeError, match="reset"):
        env.step(0)


def test_rgb_array_render():
    env = gym.make("FlappyBird-v0", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (C.SCREEN_HEIGHT, C.SCREEN_WIDTH, 3) and frame.dtype == np.uint8
    env.step(1)
    assert not np.array_equal(frame, env.render())
    env.close()


def test_human_render_runs_headless():
    env = gym.make("FlappyBird-v0", render_mode="human")
    env.reset(seed=0)
    env.step(0)
    env.close()
