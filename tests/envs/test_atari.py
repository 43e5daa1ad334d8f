"""es_bench/Breakout-v0 and es_bench/BreakoutRAM-v0: preprocessing done once, spaces, vector env."""

import re
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check
from stable_baselines3.common.env_checker import check_env as sb3_check

import es_bench  # noqa: F401
from es_bench.errors import ConfigError, MissingDependencyError

pytest.importorskip("ale_py")  # optional engine (the "atari" extra; installed by the "test" extra)

from ale_py.env import AtariEnv

from es_bench.envs.atari import (
    BALL_Y_RAM,
    BREAKOUT_ID,
    BREAKOUT_RAM_ID,
    FIRE_ACTION,
    MAX_EPISODE_STEPS,
    AlePreprocessing,
    SeededLoads,
    resize_area,
)
from es_bench.envs.atari import scalar as atari_scalar

IDS = [BREAKOUT_ID, BREAKOUT_RAM_ID]
# gymnasium.utils.env_checker.check_env's note on a wrapped env (after its colour code)
WRAPPED_ENV_NOTE = (
    r".*" + re.escape("WARN: The environment (<TimeLimit<OrderEnforcing<PassiveEnvChecker<")
    + r".*" + re.escape(") is different from the unwrapped version (<AtariEnv<")
)


def frame_number(env) -> int:
    return env.unwrapped.ale.getEpisodeFrameNumber()


def test_registration():
    for env_id in IDS:
        spec = gym.spec(env_id)
        assert spec.max_episode_steps == MAX_EPISODE_STEPS == 27_000
    assert gym.spec(BREAKOUT_ID).vector_entry_point == "es_bench.envs.atari:make_breakout_vector"


def test_importing_es_bench_imports_neither_ale_nor_mujoco():
    code = "import sys, es_bench; print('ale_py' in sys.modules, 'mujoco' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


def test_missing_ale_py_gives_the_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "ale_py", None)  # makes `import ale_py` fail
    with pytest.raises(MissingDependencyError, match=r"pip install 'es-bench\[atari\]'"):
        gym.make(BREAKOUT_ID)


def test_pixel_spaces():
    env = gym.make(BREAKOUT_ID)
    assert env.observation_space == gym.spaces.Box(0, 255, (4, 84, 84), np.uint8)
    assert env.action_space == gym.spaces.Discrete(4)
    assert env.unwrapped.get_action_meanings() == ["NOOP", "FIRE", "RIGHT", "LEFT"]
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.uint8 and obs in env.observation_space
    assert (obs[:3] == 0).all() and obs[3].any()  # zero padding, newest frame last
    for _ in range(3):
        obs, *_ = env.step(env.action_space.sample())
    assert obs in env.observation_space and obs.reshape(4, -1).any(axis=1).all()


def test_ram_spaces():
    env = gym.make(BREAKOUT_RAM_ID)
    assert env.observation_space == gym.spaces.Box(0.0, 1.0, (128,), np.float32)
    assert env.action_space == gym.spaces.Discrete(4)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs in env.observation_space
    raw = env.unwrapped.ale.getRAM()
    np.testing.assert_array_equal(obs, raw.astype(np.float32) / 255)
    obs, *_ = env.step(1)
    np.testing.assert_array_equal(obs * 255, env.unwrapped.ale.getRAM())


@pytest.mark.parametrize("env_id", IDS)
def test_one_agent_step_advances_the_emulator_exactly_four_frames(env_id):
    env = gym.make(env_id)
    assert env.unwrapped._frameskip == 1  # the emulator itself never skips
    env.reset(seed=3)
    env.action_space.seed(3)
    for _ in range(50):
        before = frame_number(env)
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert not (terminated or truncated)
        assert frame_number(env) - before == 4
        assert info["episode_frame_number"] == frame_number(env)


@pytest.mark.parametrize("env_id", IDS)
def test_render_fps_is_one_frame_per_agent_step_of_the_60_hz_emulator(env_id):
    """A video of one frame per agent step (4 frames at 60 Hz) plays in real time at 15 fps."""
    env = gym.make(env_id, render_mode="rgb_array")
    assert env.metadata["render_fps"] == 15  # what RecordVideo and `es-bench video` write at
    assert env.unwrapped.metadata["render_fps"] == 30  # ALE's own value: double speed
    env.reset(seed=0)
    for _ in range(2):
        before = frame_number(env)
        env.step(0)
        assert frame_number(env) - before == 60 // env.metadata["render_fps"]  # frames per video frame
        assert env.render().shape == (210, 160, 3)
    one = AlePreprocessing(AtariEnv("breakout", obs_type="ram", frameskip=1), frame_skip=3)
    assert one.metadata["render_fps"] == 20 and AtariEnv.metadata["render_fps"] == 30  # untouched


def test_frame_skip_inside_ale_is_rejected():
    with pytest.raises(ValueError, match="skipped twice"):
        AlePreprocessing(AtariEnv("breakout", obs_type="grayscale", frameskip=4))


def test_fire_and_noop_reset():
    env = gym.make(BREAKOUT_ID, noop_max=0)
    _, info = env.reset(seed=0)
    assert info["episode_frame_number"] == 1  # only the FIRE frame
    env = gym.make(BREAKOUT_ID)
    env.reset(seed=0)  # later resets draw their no-ops from the same generator
    starts = {env.reset()[1]["episode_frame_number"] for _ in range(60)}
    assert min(starts) >= 1 and max(starts) <= 29 and len(starts) > 10


def test_seeded_reset_is_deterministic():
    env = gym.make(BREAKOUT_ID)
    a, _ = env.reset(seed=5)
    rollout_a = [env.step(i % 4)[0] for i in range(30)]
    b, _ = env.reset(seed=5)
    rollout_b = [env.step(i % 4)[0] for i in range(30)]
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(np.array(rollout_a), np.array(rollout_b))


def test_full_game_episode_with_raw_score_and_optional_clipping():
    env = gym.make(BREAKOUT_ID, clip_rewards=True, repeat_action_probability=0.0)
    env.reset(seed=1)
    env.action_space.seed(1)
    lives, clipped, raw, info = [], 0.0, 0.0, {}
    terminated = truncated = False
    while not (terminated or truncated):
        _, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert -1.0 <= reward <= 1.0
        clipped += reward
        raw += info["raw_reward"]
        lives.append(info["lives"])
    assert terminated and not truncated
    assert lives[0] == 5 and lives[-1] == 0 and sorted(lives, reverse=True) == lives
    assert info["raw_score"] == raw >= clipped


def test_bad_kwargs_raise_config_error():
    with pytest.raises(ConfigError, match=r"invalid repeat_action_probability: got 1\.5"):
        gym.make(BREAKOUT_ID, repeat_action_probability=1.5)
    with pytest.raises(ConfigError, match="invalid noop_max: got -1"):
        gym.make(BREAKOUT_RAM_ID, noop_max=-1)
    with pytest.raises(ConfigError, match="invalid clip_rewards"):
        gym.make(BREAKOUT_ID, clip_rewards="yes")
    with pytest.raises(ConfigError, match="invalid render_mode"):
        gym.make_vec(BREAKOUT_ID, num_envs=2, render_mode="rgb_array")


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_and_sb3_env_checkers(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test ...
        # ... except Gymnasium's advice to check the raw env: es_bench's Breakout *is* the
        # documented wrapper stack around ale_py's AtariEnv, so the wrapped env is the one to check
        warnings.filterwarnings("ignore", message=WRAPPED_ENV_NOTE, category=UserWarning)
        gym_check(gym.make(env_id), skip_render_check=True)
        sb3_check(gym.make(env_id), warn=True)


def test_resize_area_basic_properties():
    flat = np.full((210, 160), 77, np.uint8)
    np.testing.assert_array_equal(resize_area(flat), np.full((84, 84), 77, np.uint8))
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (210, 160), dtype=np.uint8)
    out = resize_area(img).astype(float)
    assert abs(out.mean() - img.mean()) < 0.5  # area averaging preserves the mean


# ---------------------------------------------------------------------------------------------
# Vector env (ALE's native AtariVectorEnv)


def test_vector_spaces_match_the_scalar_env():
    venv = gym.make_vec(BREAKOUT_ID, num_envs=3)
    env = gym.make(BREAKOUT_ID)
    assert type(venv.unwrapped).__name__ == "AtariVectorEnv"
    assert venv.single_observation_space == env.observation_space
    assert venv.single_action_space == env.action_space
    obs, info = venv.reset(seed=0)
    assert obs.shape == (3, 4, 84, 84) and obs.dtype == np.uint8
    obs, reward, *_, info = venv.step(np.ones(3, dtype=np.int32))
    assert obs.shape == (3, 4, 84, 84) and obs.dtype == np.uint8
    assert reward.dtype == np.float64 and info["raw_score"].shape == (3,)
    venv.close()


def test_vector_clip_rewards_keeps_raw_score():
    venv = gym.make_vec(BREAKOUT_ID, num_envs=4, clip_rewards=True, noop_max=0)
    venv.reset(seed=0)
    rng = np.random.default_rng(0)
    clipped = np.zeros(4)
    for _ in range(150):
        _, reward, terminated, truncated, info = venv.step(rng.integers(0, 4, 4))
        assert not (terminated | truncated).any()
        assert ((reward >= -1) & (reward <= 1)).all()
        np.testing.assert_array_equal(np.clip(info["raw_reward"], -1, 1), reward)
        clipped += reward
    assert (info["raw_score"] >= clipped).all() and info["raw_score"].sum() > 0
    venv.close()


def test_the_served_vector_env_is_the_scalar_served_env_per_sub_env():
    """auto_serve: gym.make_vec gives scalar envs (ALE's vector env has no RAM), sub-env i seeded s + i."""
    n, seed, cap = 2, 7, 300
    venv = gym.make_vec(BREAKOUT_ID, num_envs=n, auto_serve=True, max_episode_steps=cap)
    assert isinstance(venv, gym.vector.SyncVectorEnv)
    envs = [gym.make(BREAKOUT_ID, auto_serve=True, max_episode_steps=cap) for _ in range(n)]
    vobs, _ = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        np.testing.assert_array_equal(env.reset(seed=seed + i)[0], vobs[i])
    for _ in range(90):  # never FIRE: the env serves (a NOOP game lasts about 120 steps)
        vobs, vrew, _, _, vinfo = venv.step(np.zeros(n, dtype=np.int64))
        for i, env in enumerate(envs):
            obs, rew, _, _, info = env.step(0)
            np.testing.assert_array_equal(obs, vobs[i])
            expected = (vrew[i], vinfo["forced_fire"][i], vinfo["lives"][i])
            assert (rew, info["forced_fire"], info["lives"]) == expected
    assert vinfo["lives"].max() < 5
    venv.close()


@pytest.mark.parametrize("sticky", [0.0, 0.25])
def test_vector_and_scalar_agree_on_a_seeded_rollout(sticky):
    """Sub-env i of the vector env seeded s equals the scalar env seeded s + i, step for step.

    With no-op starts off (noop_max=0) everything agrees bit for bit, sticky actions, episode
    ends and the autoreset included, except one thing ALE does: on a truncation step its C++
    loop stops before capturing the last frame, so that one final observation differs.
    """
    n, cap, steps, seed = 2, 180, 400, 5  # a rollout with both game overs and truncations
    kwargs = dict(noop_max=0, repeat_action_probability=sticky, max_episode_steps=cap)
    venv = gym.make_vec(BREAKOUT_ID, num_envs=n, **kwargs)
    envs = [gym.make(BREAKOUT_ID, **kwargs) for _ in range(n)]
    vobs, _ = venv.reset(seed=seed)
    ended = [False] * n
    for i, env in enumerate(envs):
        obs, _ = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs, vobs[i])
    actions = np.random.default_rng(seed).integers(0, 4, (steps, n))
    game_overs = truncations = 0
    for t in range(steps):
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(actions[t])
        for i, env in enumerate(envs):
            if ended[i]:  # the vector env's NEXT_STEP autoreset
                obs, info = env.reset()
                rew, term, trunc = 0.0, False, False
            else:
                obs, rew, term, trunc, info = env.step(int(actions[t, i]))
            ended[i] = term or trunc
            game_overs += term
            truncations += trunc
            assert (rew, term, trunc) == (vrew[i], vterm[i], vtrunc[i]), (t, i)
            assert info["episode_frame_number"] == vinfo["episode_frame_number"][i]
            assert info["lives"] == vinfo["lives"][i]
            assert info["raw_score"] == vinfo["raw_score"][i]
            if trunc:  # ALE's last-frame quirk: only the newest frame may differ
                np.testing.assert_array_equal(obs[:3], vobs[i][:3])
            else:
                np.testing.assert_array_equal(obs, vobs[i], err_msg=f"step {t}, env {i}")
    assert game_overs >= 1 and truncations >= 1
    venv.close()


def _play(env_id: str, serve: bool, cap: int, seed: int, policy) -> tuple[int, bool, list, list, list]:
    """Play ``policy(t)``; return (steps, terminated, lives, forced_fire, ball-in-play-before) per step."""
    env = gym.make(env_id, auto_serve=serve, max_episode_steps=cap)
    _, info = env.reset(seed=seed)
    assert info["lives"] == 5 and info.get("forced_fire", False) is False
    ale = env.unwrapped.ale
    lives, forced, no_ball = [], [], []
    t = 0
    terminated = truncated = False
    while not (terminated or truncated):
        no_ball.append(int(ale.getRAM()[BALL_Y_RAM]) == 0)
        _, _, terminated, truncated, info = env.step(policy(t))
        lives.append(info["lives"])
        forced.append(info.get("forced_fire", False))
        t += 1
    return t, terminated, lives, forced, no_ball


NEVER_FIRE = {"noop": lambda t: 0, "left": lambda t: 3, "jitter": lambda t: 2 + t % 2}


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("policy", NEVER_FIRE.values(), ids=NEVER_FIRE.keys())
def test_auto_serve_serves_for_a_policy_that_never_fires(env_id, policy):
    """Without it such a policy waits for the cap; with it each game ends, FIRE forced while no ball is up."""
    for seed in range(6):
        steps, over, *_ = _play(env_id, False, 600, seed, policy)
        assert not over  # the game waits for FIRE, at the start or after the first lost life
        steps, over, lives, forced, no_ball = _play(env_id, True, 2000, seed, policy)
        assert over and steps < 600 and lives[-1] == 0, (seed, steps)
        assert forced == no_ball[: len(forced)] and 4 <= sum(forced) <= 8  # about one FIRE a life


def test_the_resets_fire_frame_is_lost_to_sticky_actions_a_quarter_of_the_time():
    """Why auto_serve presses FIRE at the start too: with sticky actions the reset's FIRE may not serve."""
    unserved = 0
    for seed in range(40):
        env = gym.make(BREAKOUT_RAM_ID, max_episode_steps=300)
        env.reset(seed=seed)
        lives = [env.step(3)[4]["lives"] for _ in range(300)]  # always LEFT: a served ball is lost
        unserved += lives[-1] == 5
    assert 4 <= unserved <= 20  # 40 x 0.25 = 10 expected
    env = gym.make(BREAKOUT_RAM_ID, max_episode_steps=300, repeat_action_probability=0.0)
    for seed in range(10):
        env.reset(seed=seed)
        assert [env.step(3)[4]["lives"] for _ in range(300)][-1] < 5


@pytest.mark.parametrize("full", [False, True])
def test_fire_action_is_fire_in_both_action_sets(full):
    meanings = gym.make(BREAKOUT_ID, full_action_space=full).unwrapped.get_action_meanings()
    assert meanings[FIRE_ACTION] == "FIRE"


def test_auto_serve_is_checked():
    with pytest.raises(ConfigError, match=r"invalid auto_serve: got 'yes'.*True or False"):
        gym.make(BREAKOUT_RAM_ID, auto_serve="yes")
    with pytest.raises(ConfigError, match=r"invalid auto_serve: got 1.*True or False"):
        gym.make_vec(BREAKOUT_ID, num_envs=2, auto_serve=1)



def _used_env(env_id: str, sticky: float, warm_up: int | None = None) -> gym.Env:
    """A Breakout env; ``warm_up`` first plays part of a game of that seed (a used emulator)."""
    env = gym.make(env_id, repeat_action_probability=sticky, max_episode_steps=3000)
    if warm_up is not None:
        env.reset(seed=warm_up)
        for _ in range(50 + warm_up % 97):
            env.step(2)
    return env


def _episode(env: gym.Env, seed: int) -> tuple[np.ndarray, list]:
    """A whole random-action episode after ``reset(seed=seed)``: observations, rewards, frame counts."""
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 100)
    observations, steps = [obs], [(info["frame_number"], info["episode_frame_number"], info["seeds"])]
    terminated = truncated = False
    while not (terminated or truncated):
        obs, reward, terminated, truncated, info = env.step(int(rng.integers(4)))
        observations.append(obs)
        steps.append((reward, info["lives"], info["frame_number"], info["episode_frame_number"]))
    assert terminated
    return np.array(observations), steps


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("sticky", [0.0, 0.25])
def test_a_kept_seeded_load_plays_as_a_fresh_rom_load(env_id, sticky, monkeypatch):
    """A seeded reset that restores a kept load plays the same episode, frame for frame, as one that loads."""
    seeds = [0, 1, 7]
    monkeypatch.setattr(atari_scalar, "SEEDED_LOADS", SeededLoads(max_states=0))
    fresh = [_episode(_used_env(env_id, sticky), s) for s in seeds]
    kept = SeededLoads()
    monkeypatch.setattr(atari_scalar, "SEEDED_LOADS", kept)
    for seed, (observations, steps) in zip(seeds, fresh, strict=True):
        _episode(_used_env(env_id, sticky, warm_up=seed + 3), seed)  # loads the ROM, keeps the state
        env = _used_env(env_id, sticky, warm_up=seed + 11)
        loads = kept.loads
        again, again_steps = _episode(env, seed)
        assert kept.loads == loads  # restored, not loaded
        assert again_steps == steps
        np.testing.assert_array_equal(again, observations)


def test_a_load_kept_without_ales_generator_would_not_do(monkeypatch):
    """Why the kept state includes ALE's generator: without it sticky actions differ after a restore."""
    differ = 0
    for seed in range(4):
        observations, _ = _episode(_used_env(BREAKOUT_RAM_ID, 0.25), seed)
        base = _used_env(BREAKOUT_RAM_ID, 0.25).unwrapped
        base.ale.setInt("random_seed", seed)
        base.load_game()
        state = base.ale.cloneState(include_rng=False)
        monkeypatch.setattr(SeededLoads, "load", lambda self, env, ale_seed, s=state: env.ale.restoreState(s))
        again, _ = _episode(_used_env(BREAKOUT_RAM_ID, 0.25, warm_up=seed + 50), seed)
        monkeypatch.undo()
        differ += again.shape != observations.shape or not np.array_equal(again, observations)
    assert differ >= 3


def test_seeded_loads_keep_the_most_recently_used_states():
    loads = SeededLoads(max_states=2)
    env = AtariEnv("breakout", obs_type="ram", frameskip=1)
    for seed in [1, 2, 1, 3, 1, 2]:  # 3 pushes out 2 (1 was used after it); 2 loads again
        env.ale.setInt("random_seed", seed)
        loads.load(env, seed)
    assert loads.loads == 4
    loads.clear()
    loads.load(env, 1)
    assert loads.loads == 5
    off = SeededLoads(max_states=0)
    for _ in range(3):
        off.load(env, 1)
    assert off.loads == 3
    with pytest.raises(ConfigError, match=r"invalid max_states: got -1"):
        SeededLoads(max_states=-1)
