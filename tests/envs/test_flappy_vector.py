"""The native vector FlappyBird-v0: agreement with the scalar env, autoreset, seeding."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import es_bench  # noqa: F401
from es_bench.envs.flappy.engine import FlappyEngine
from es_bench.envs.flappy.scalar_engine import ScalarFlappyEngine
from es_bench.envs.flappy.vector import FlappyBirdVectorEnv
from es_bench.errors import ConfigError


def test_make_vec_uses_native_vector_env():
    venv = gym.make_vec("FlappyBird-v0", num_envs=4)
    assert isinstance(venv, FlappyBirdVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _info = venv.reset(seed=0)
    assert obs.shape == (4, 8) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    assert venv.max_episode_steps == 1000


@pytest.mark.parametrize("normalize_obs", [True, False])
@pytest.mark.parametrize("reward_scheme", ["paper", "original"])
def test_scalar_and_vector_agree_for_thousands_of_steps(normalize_obs, reward_scheme):
    n, steps = 8, 3000
    kwargs = {"normalize_obs": normalize_obs, "reward_scheme": reward_scheme}
    venv = gym.make_vec("FlappyBird-v0", num_envs=n, autoreset_mode="SameStep",
                        max_episode_steps=200, **kwargs)
    envs = [gym.make("FlappyBird-v0", max_episode_steps=200, **kwargs) for _ in range(n)]
    vobs, _ = venv.reset(seed=100)
    sobs = np.stack([e.reset(seed=100 + i)[0] for i, e in enumerate(envs)])
    assert np.array_equal(vobs, sobs)
    rng = np.random.default_rng(0)
    episodes = 0
    for t in range(steps):
        # a flap-heavy policy that passes pipes now and then
        actions = (rng.random(n) < 0.3).astype(np.int64) if t % 3 else np.zeros(n, np.int64)
        vobs, vrew, vterm, vtrunc, info = venv.step(actions)
        for i, env in enumerate(envs):
            obs, rew, term, trunc, _ = env.step(int(actions[i]))
            assert (vrew[i], vterm[i], vtrunc[i]) == (rew, term, trunc), (t, i)
            if term or trunc:
                episodes += 1
                assert np.array_equal(info["final_obs"][i], obs), (t, i)
                obs, _ = env.reset()
            assert np.array_equal(vobs[i], obs), (t, i)
    assert episodes > 30


def _pipe_seeking_actions(raw_obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Flap when the bird is low in the next gap (raw features), with some noise: passes pipes."""
    n = len(raw_obs)
    threshold = raw_obs[:, 3] + 40 + 30 * rng.random(n)
    actions = ((raw_obs[:, 0] > threshold) & (raw_obs[:, 1] >= 0)).astype(np.int64)
    actions[rng.random(n) < 0.02] ^= 1
    return actions


@pytest.mark.parametrize("frame_skip", [1, 2, 8, 16])
@pytest.mark.parametrize("autoreset_mode", ["NextStep", "SameStep"])
def test_scalar_and_vector_agree_while_passing_pipes(frame_skip, autoreset_mode):
    """Every frame skip the vector env accepts, both autoreset modes, a policy that scores."""
    n, steps = 8, max(1500, 6000 // frame_skip)
    kwargs = {"normalize_obs": False, "frame_skip": frame_skip, "max_episode_steps": 300}
    venv = gym.make_vec("FlappyBird-v0", num_envs=n, autoreset_mode=autoreset_mode, **kwargs)
    envs = [gym.make("FlappyBird-v0", **kwargs) for _ in range(n)]
    vobs, _ = venv.reset(seed=7)
    for i, env in enumerate(envs):
        assert np.array_equal(vobs[i], env.reset(seed=7 + i)[0])
    rng = np.random.default_rng(1)
    restart = np.zeros(n, dtype=bool)
    pipes = 0
    for t in range(steps):
        actions = _pipe_seeking_actions(vobs, rng)
        vobs, vrew, vterm, vtrunc, info = venv.step(actions)
        for i, env in enumerate(envs):
            if restart[i]:  # NEXT_STEP: this step only resets the sub-env
                obs, _ = env.reset()
                rew, term, trunc, restart[i] = 0.0, False, False, False
            else:
                obs, rew, term, trunc, _ = env.step(int(actions[i]))
                pipes += rew >= 1.0
            assert (vrew[i], vterm[i], vtrunc[i]) == (rew, term, trunc), (t, i)
            if term or trunc:
                if autoreset_mode == "SameStep":
                    assert np.array_equal(info["final_obs"][i], obs), (t, i)
                    obs, _ = env.reset()
                else:
                    restart[i] = True
            assert np.array_equal(vobs[i], obs), (t, i)
    assert pipes > 100  # the comparison covered scoring and pipe recycling


def test_batched_pipe_positions_equal_the_scalar_engine_floats():
    """Pipe x off screen too (below x = 2 PLE's repeated subtraction rounds)."""
    batched, scalar = FlappyEngine(1), ScalarFlappyEngine()
    batched.invincible = True
    rng = np.random.default_rng(0)
    batched.reset([0], [rng])
    scalar.reset(np.random.default_rng(0))
    seen = set()
    for _ in range(400):
        batched.step(np.zeros(1, bool))
        for _ in range(4):
            scalar._frame(False)
        assert batched.pipe_x[0].tolist() == scalar.pipe_x
        assert batched.pipe_gap_top[0].tolist() == scalar.pipe_gap_top
        seen.update(scalar.pipe_x)
    assert min(seen) < -50 and max(seen) > 390


def test_next_step_autoreset_semantics():
    venv = gym.make_vec("FlappyBird-v0", num_envs=2)
    venv.reset(seed=0)
    done_at = None
    for t in range(200):
        _, _, term, _, _ = venv.step(np.array([0, 1]))
        if term[0]:
            done_at = t
            break
    assert done_at is not None
    _, rew, term, trunc, info = venv.step(np.array([0, 0]))
    assert rew[0] == 0.0 and not term[0] and not trunc[0]
    assert info["frames"][0] == 0  # freshly reset


def test_disabled_autoreset_with_reset_mask():
    venv = gym.make_vec("FlappyBird-v0", num_envs=3, autoreset_mode=AutoresetMode.DISABLED)
    obs0, _ = venv.reset(seed=[5, 6, 7])
    for _ in range(5):
        venv.step(np.zeros(3, np.int64))
    obs, _ = venv.reset(seed=[5, None, None], options={"reset_mask": np.array([True, False, False])})
    assert np.array_equal(obs[0], obs0[0]) and not np.array_equal(obs[1], obs0[1])


def test_seed_int_means_seed_plus_index():
    a, _ = gym.make_vec("FlappyBird-v0", num_envs=3).reset(seed=10)
    b, _ = gym.make_vec("FlappyBird-v0", num_envs=3).reset(seed=[10, 11, 12])
    c = np.stack([gym.make("FlappyBird-v0").reset(seed=10 + i)[0] for i in range(3)])
    assert np.array_equal(a, b) and np.array_equal(a, c)


def test_truncation_in_vector_env():
    venv = gym.make_vec("FlappyBird-v0", num_envs=2, max_episode_steps=3)
    venv.reset(seed=0)
    for _ in range(2):
        _, _, term, trunc, _ = venv.step(np.zeros(2, np.int64))
        assert not trunc.any()
    _, _, term, trunc, _ = venv.step(np.zeros(2, np.int64))
    assert trunc.all() and not term.any()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"num_envs": 0}, "invalid num_envs: got 0"),
    ({"num_envs": 2, "frame_skip": 0}, "invalid frame_skip: got 0"),
    ({"num_envs": 2, "frame_skip": 17}, "invalid frame_skip: got 17; the vector env supports at most 16"),
    ({"num_envs": 2, "autoreset_mode": "Sometimes"}, "invalid autoreset_mode: got 'Sometimes'"),
    ({"num_envs": 2, "max_episode_steps": -1}, "invalid max_episode_steps: got -1"),
])
def test_bad_vector_kwargs(kwargs, message):
    with pytest.raises(ConfigError, match=message):
        FlappyBirdVectorEnv(**kwargs)


def test_step_before_reset_is_an_error():
    venv = gym.make_vec("FlappyBird-v0", num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros(2, np.int64))


@pytest.mark.parametrize("policy", ["random", "pipe_seeking"])
def test_scalar_and_vector_agree_across_gap_buffer_refills(policy):
    """One block of gaps per refill: new episodes (random) and recycled pipes (pipe seeking) refill."""
    n, steps = 6, 2500
    kwargs = {"normalize_obs": False, "max_episode_steps": 400}
    venv = FlappyBirdVectorEnv(num_envs=n, autoreset_mode="SameStep", **kwargs)
    venv.engine = FlappyEngine(n, gap_blocks=1)
    refills = []
    refill = venv.engine._refill
    venv.engine._refill = lambda i: (refills.append(i), refill(i))
    envs = [gym.make("FlappyBird-v0", **kwargs) for _ in range(n)]
    vobs, _ = venv.reset(seed=3)
    for i, env in enumerate(envs):
        assert np.array_equal(vobs[i], env.reset(seed=3 + i)[0])
    rng = np.random.default_rng(2)
    for t in range(steps):
        if policy == "random":
            actions = (rng.random(n) < 0.3).astype(np.int64)
        else:
            actions = _pipe_seeking_actions(vobs, rng)
        vobs, vrew, vterm, vtrunc, info = venv.step(actions)
        for i, env in enumerate(envs):
            obs, rew, term, trunc, _ = env.step(int(actions[i]))
            assert (vrew[i], vterm[i], vtrunc[i]) == (rew, term, trunc), (t, i)
            if term or trunc:
                assert np.array_equal(info["final_obs"][i], obs), (t, i)
                obs, _ = env.reset()
            assert np.array_equal(vobs[i], obs), (t, i)
    assert len(refills) >= 2 * n  # the first fill of each bird, then at least as many refills


def test_step_arrays_is_step_in_same_step_mode():
    """step_arrays (the SB3 adapter's step) and step give the same game and the same values."""
    a = FlappyBirdVectorEnv(num_envs=16, autoreset_mode="SameStep", max_episode_steps=30)
    b = FlappyBirdVectorEnv(num_envs=16, autoreset_mode="SameStep", max_episode_steps=30)
    a.reset(seed=4)
    b.reset(seed=4)
    rng = np.random.default_rng(0)
    ended = 0
    for t in range(300):
        actions = (rng.random(16) < 0.2).astype(np.int64)
        r = a.step_arrays(actions)
        obs, rew, term, trunc, info = b.step(actions)
        assert np.array_equal(r.obs, obs) and r.obs.dtype == np.float32, t
        assert np.array_equal(r.reward, rew) and np.array_equal(r.terminated, term), t
        assert np.array_equal(r.truncated, trunc) and np.array_equal(r.done, term | trunc), t
        assert np.array_equal(r.ended, np.flatnonzero(term | trunc)), t
        for key in ("score", "frames"):
            assert np.array_equal(r.info[key], info[key]), t
        if len(r.ended):
            ended += len(r.ended)
            assert np.array_equal(r.final_obs, info["final_obs"][r.ended]), t
            assert info["_final_obs"].tolist() == (term | trunc).tolist()
            for key in ("score", "frames"):
                assert np.array_equal(r.final_info[key], info["final_info"][key][r.ended]), t
        else:
            assert "final_obs" not in info and r.final_obs.shape == (0, 8)
    assert ended > 100
    with pytest.raises(RuntimeError, match="SameStep"):
        FlappyBirdVectorEnv(num_envs=2).step_arrays(np.zeros(2, np.int64))
