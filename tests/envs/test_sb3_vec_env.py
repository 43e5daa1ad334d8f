"""The SB3 VecEnv over native vector envs: SB3's VecEnv contract, bit-for-bit make_vec_env, learn.

Every comparison is against what SB3's ``make_vec_env(env_id, n_envs, seed)`` (a DummyVecEnv of
Monitor-wrapped scalar envs) returns for the same seed and actions, so that swapping the
adapter into the protocols changes no stored result.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize

import es_bench  # noqa: F401  registers FlappyBird-v0
from es_bench.envs.sb3_vec_env import (
    COMPENSATED_SUM,
    EXACT_NATIVE_ENV_IDS,
    EpisodeSums,
    NativeVecEnv,
    NativeVecEnvError,
    make_sb3_vec_env,
    uses_native_vec_env,
)
from es_bench.errors import ConfigError

FLAPPY = "FlappyBird-v0"
Policy = Callable[[np.ndarray, np.random.Generator], np.ndarray]


def _random_policy(obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return (rng.random(len(obs)) < 0.3).astype(np.int64)


def _pipe_seeking_policy(raw_obs: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Flap when the bird is low in the next gap (raw features), with noise: long episodes, pipes."""
    threshold = raw_obs[:, 3] + 40 + 30 * rng.random(len(raw_obs))
    actions = ((raw_obs[:, 0] > threshold) & (raw_obs[:, 1] >= 0)).astype(np.int64)
    actions[rng.random(len(raw_obs)) < 0.02] ^= 1
    return actions


def _assert_infos_equal(got: list[dict[str, Any]], want: list[dict[str, Any]], where: Any) -> None:
    """Infos equal key for key, in order, value types included."""
    assert len(got) == len(want), where
    for i, (a, b) in enumerate(zip(got, want, strict=True)):
        assert list(a) == list(b), (where, i, list(a), list(b))
        for key, value in b.items():
            if key == "terminal_observation":
                assert a[key].dtype == value.dtype and np.array_equal(a[key], value), (where, i)
            elif key == "episode":
                assert list(a[key]) == ["r", "l", "t"], (where, i)
                assert (a[key]["r"], a[key]["l"]) == (value["r"], value["l"]), (where, i, a[key], value)
                assert type(a[key]["r"]) is float and type(a[key]["l"]) is int
            else:
                assert a[key] == value and type(a[key]) is type(value), (where, i, key, a[key], value)


def _assert_same_rollout(
    n_envs: int,
    steps: int,
    seed: int,
    env_kwargs: dict[str, Any] | None = None,
    policy: Policy = _random_policy,
    generic: bool = False,
) -> tuple[dict[str, int], NativeVecEnv]:
    """Step the adapter and make_vec_env side by side; everything equal.

    Args:
        generic: Step the adapter on the vector env's Gymnasium ``step`` (its path for vector
            envs without ``step_arrays``).

    Returns:
        What the rollout covered (episodes, truncations, pipes passed) and the (closed) adapter.
    """
    native = make_sb3_vec_env(FLAPPY, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    if generic:
        native._step_arrays = None
    dummy = make_vec_env(FLAPPY, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    assert isinstance(native, NativeVecEnv)
    rng = np.random.default_rng(seed)
    obs_n, obs_d = native.reset(), dummy.reset()
    assert obs_n.dtype == obs_d.dtype and np.array_equal(obs_n, obs_d)
    assert native.reset_infos == dummy.reset_infos
    seen = {"episodes": 0, "truncations": 0, "pipes": 0}
    for t in range(steps):
        if t == steps // 2:  # a reseed and an explicit reset mid-way, as SB3's set_random_seed does
            assert native.seed(seed + 1000) == dummy.seed(seed + 1000)
            obs_n, obs_d = native.reset(), dummy.reset()
            assert np.array_equal(obs_n, obs_d)
        actions = policy(obs_d, rng)
        obs_n, rew_n, done_n, info_n = native.step(actions)
        obs_d, rew_d, done_d, info_d = dummy.step(actions)
        assert obs_n.dtype == obs_d.dtype and np.array_equal(obs_n, obs_d), t
        assert rew_n.dtype == rew_d.dtype == np.float32 and np.array_equal(rew_n, rew_d), t
        assert done_n.dtype == done_d.dtype == np.bool_ and np.array_equal(done_n, done_d), t
        _assert_infos_equal(info_n, info_d, t)
        ended = [info for info in info_d if "episode" in info]
        seen["episodes"] += len(ended)
        seen["truncations"] += sum(info["TimeLimit.truncated"] for info in ended)
        seen["pipes"] += sum(info["score"] for info in ended)
        assert native.reset_infos == dummy.reset_infos, t
    for name in ("get_episode_rewards", "get_episode_lengths", "get_total_steps"):
        assert native.env_method(name) == dummy.env_method(name), name
    assert native.action_space.sample() == dummy.action_space.sample()
    native.close()
    dummy.close()
    return seen, native


# ------------------------------------------------------------------ bit for bit against make_vec_env
@pytest.mark.parametrize(("n_envs", "steps"), [(1, 4000), (8, 3000), (64, 2000)])
def test_equals_make_vec_env_with_a_random_policy(n_envs, steps):
    seen, _ = _assert_same_rollout(n_envs, steps, seed=11 * n_envs)
    assert seen["episodes"] > steps * n_envs / 30  # short random episodes: many autoresets


@pytest.mark.parametrize(
    "kwargs", [{}, {"normalize_obs": False, "reward_scheme": "original", "max_episode_steps": 40}]
)
def test_equals_make_vec_env_without_step_arrays(kwargs):
    """The adapter's path for native vector envs that give only Gymnasium's ``step``."""
    policy = _pipe_seeking_policy if kwargs else _random_policy
    seen, native = _assert_same_rollout(8, 600, 9, kwargs, policy, generic=True)
    assert native._step_arrays is None and seen["episodes"] > 40


def test_equals_make_vec_env_on_long_episodes_with_pipes_and_truncations():
    kwargs = {"normalize_obs": False, "reward_scheme": "original", "max_episode_steps": 40}
    seen, _ = _assert_same_rollout(8, 600, 3, kwargs, _pipe_seeking_policy)
    assert seen["episodes"] > 40 and seen["truncations"] > 10 and seen["pipes"] > 10


def test_equals_make_vec_env_with_the_paper_reward_scheme_and_raw_features():
    kwargs = {"normalize_obs": False, "max_episode_steps": 200}
    seen, _ = _assert_same_rollout(4, 1500, 5, kwargs, _pipe_seeking_policy)
    assert seen["episodes"] > 20 and seen["pipes"] > 20


def _plain_sum(values: list[float]) -> float:
    """CPython <= 3.11's ``sum`` of floats (start 0): one addition after the other."""
    total = 0
    for x in values:
        total = total + x
    return total


def _neumaier_sum(values: list[float]) -> float:
    """CPython >= 3.12's ``sum`` of floats (start 0), transcribed from ``builtin_sum_impl``."""
    if not values:
        return 0
    f, c = 0 + values[0], 0.0
    for x in values[1:]:
        t = f + x
        c += (f - t) + x if abs(f) >= abs(x) else (x - t) + f
        f = t
    return f + c if c and math.isfinite(c) else f


@pytest.mark.parametrize("compensated", [False, True])
def test_episode_sums_are_pythons_sum_bit_for_bit(compensated):
    rng = np.random.default_rng(0)
    n, steps = 16, 400
    # rewards whose sums round: decimals, mixed magnitudes, cancellations
    rewards = rng.choice([0.1, 0.4, 1.0, -1.0, -5.0, 1.1, 1e-9, 3e8, -3e8], size=(steps, n))
    ends = rng.random((steps, n)) < 0.05
    sums = EpisodeSums(n, compensated=compensated)
    # this Python's own sum, as the Monitor calls it, for the branch it uses; else the transcription
    reference = sum if compensated == COMPENSATED_SUM else (_neumaier_sum if compensated else _plain_sum)
    episode: list[list[float]] = [[] for _ in range(n)]
    differs, checked = 0, 0
    for t in range(steps):
        sums.add(rewards[t])
        for i in range(n):
            episode[i].append(float(rewards[t, i]))
        rows = np.flatnonzero(ends[t])
        got, lengths = sums.take(rows)
        for k, i in enumerate(rows):
            assert got[k] == reference(episode[i]) and lengths[k] == len(episode[i]), (t, i)
            differs += _plain_sum(episode[i]) != _neumaier_sum(episode[i])
            checked += 1
            episode[i] = []
    assert checked > 100 and differs > 10  # the two sums do differ on these episodes


def test_the_sum_transcriptions_are_this_pythons_sum():
    rng = np.random.default_rng(1)
    for _ in range(200):
        values = rng.choice([0.1, 0.7, -1.0, 1e-9, 3e8, -3e8], size=rng.integers(1, 60)).tolist()
        assert sum(values) == (_neumaier_sum if COMPENSATED_SUM else _plain_sum)(values)


def test_max_episode_steps_none_keeps_the_registered_cap_as_gym_make_does():
    native = NativeVecEnv(FLAPPY, 2, seed=0, env_kwargs={"max_episode_steps": None})
    assert native.venv.max_episode_steps == 1000 == gym.spec(FLAPPY).max_episode_steps


# ------------------------------------------------------------------ SB3's VecEnv contract
def test_reset_returns_only_observations_of_the_right_shape_and_dtype():
    venv = make_sb3_vec_env(FLAPPY, n_envs=5, seed=0)
    assert isinstance(venv, VecEnv) and venv.num_envs == 5
    assert venv.observation_space == gym.make(FLAPPY).observation_space
    assert venv.action_space == gym.spaces.Discrete(2)
    obs = venv.reset()
    assert isinstance(obs, np.ndarray) and obs.shape == (5, 8) and obs.dtype == np.float32
    assert all(venv.observation_space.contains(o) for o in obs)
    assert venv.reset_infos == [{"score": 0, "frames": 0}] * 5


def test_step_returns_obs_float32_rewards_bool_dones_and_one_info_per_env():
    venv = make_sb3_vec_env(FLAPPY, n_envs=3, seed=0)
    venv.reset()
    obs, rewards, dones, infos = venv.step(np.array([0, 1, 0]))
    assert obs.shape == (3, 8) and obs.dtype == np.float32
    assert rewards.shape == (3,) and rewards.dtype == np.float32
    assert rewards.tolist() == pytest.approx([0.1, 0.1, 0.1])
    assert dones.shape == (3,) and dones.dtype == np.bool_ and not dones.any()
    assert infos == [{"score": 0, "frames": 4, "TimeLimit.truncated": False}] * 3


def test_step_async_then_step_wait_is_step():
    a, b = (make_sb3_vec_env(FLAPPY, n_envs=4, seed=2) for _ in range(2))
    a.reset(), b.reset()
    for t in range(50):
        actions = np.array([t % 2, 0, 1, t % 3 == 0], dtype=np.int64)
        a.step_async(actions)
        got, want = a.step_wait(), b.step(actions)
        for x, y in zip(got[:3], want[:3], strict=True):
            assert np.array_equal(x, y)
    with pytest.raises(RuntimeError, match="without step_async"):
        a.step_wait()


def test_autoreset_puts_the_last_observation_in_info_and_returns_the_next_episode_start():
    venv = make_sb3_vec_env(FLAPPY, n_envs=1, seed=7)
    scalar = gym.make(FLAPPY)
    obs = venv.reset()
    want, _ = scalar.reset(seed=7)
    assert np.array_equal(obs, want[None])
    returns, ended = 0.0, 0
    for _ in range(200):  # never flap: the bird falls to the ground within a few steps
        obs, reward, done, infos = venv.step(np.zeros(1, dtype=np.int64))
        want, r, term, trunc, _ = scalar.step(0)
        returns += r
        assert reward[0] == np.float32(r) and done[0] == (term or trunc)
        if done[0]:
            ended += 1
            assert np.array_equal(infos[0]["terminal_observation"], want)
            assert infos[0]["TimeLimit.truncated"] is False
            assert infos[0]["episode"]["r"] == round(returns, 6)
            want, _ = scalar.reset()  # the same generator goes on
            returns = 0.0
        assert np.array_equal(obs[0], want)
    assert ended >= 5


def test_truncation_sets_timelimit_truncated_and_a_monitor_episode():
    venv = make_sb3_vec_env(FLAPPY, n_envs=2, seed=0, env_kwargs={"max_episode_steps": 3})
    venv.reset()
    for _ in range(2):
        _, _, dones, _ = venv.step(np.zeros(2, dtype=np.int64))
        assert not dones.any()
    _, rewards, dones, infos = venv.step(np.zeros(2, dtype=np.int64))
    assert dones.all() and rewards.tolist() == pytest.approx([0.1, 0.1])
    for info in infos:
        assert info["TimeLimit.truncated"] is True
        assert info["episode"]["r"] == 0.3 and info["episode"]["l"] == 3
        assert list(info) == ["score", "frames", "episode", "TimeLimit.truncated", "terminal_observation"]
    assert venv.get_attr("episode_lengths") == [[3], [3]]
    assert venv.env_method("get_total_steps") == [3, 3]


def test_seeding_is_deterministic_and_follows_vec_env_seed():
    def trajectory(venv: VecEnv) -> list[np.ndarray]:
        out = [venv.reset()]
        out += [venv.step(np.array([t % 2] * venv.num_envs))[0] for t in range(30)]
        return out

    same = [trajectory(make_sb3_vec_env(FLAPPY, n_envs=3, seed=4)) for _ in range(2)]
    assert all(np.array_equal(x, y) for x, y in zip(*same, strict=True))
    other = trajectory(make_sb3_vec_env(FLAPPY, n_envs=3, seed=5))
    assert not all(np.array_equal(x, y) for x, y in zip(same[0], other, strict=True))
    venv = make_sb3_vec_env(FLAPPY, n_envs=3, seed=0)
    assert venv.seed(4) == [4, 5, 6]
    assert all(np.array_equal(x, y) for x, y in zip(trajectory(venv), same[0], strict=True))
    # sub-env i with seed s + i: sub-env 1 of seed 4 plays sub-env 0 of seed 5
    assert all(np.array_equal(x[1], y[0]) for x, y in zip(same[0], other, strict=True))


def test_seed_none_draws_from_numpy_as_make_vec_env_does():
    state = np.random.get_state()  # noqa: NPY002  (VecEnv.seed(None) draws from the global generator)
    try:
        np.random.seed(123)  # noqa: NPY002
        native = make_sb3_vec_env(FLAPPY, n_envs=2, seed=None)
        np.random.seed(123)  # noqa: NPY002
        dummy = make_vec_env(FLAPPY, n_envs=2, seed=None)
    finally:
        np.random.set_state(state)  # noqa: NPY002
    assert native._seeds == dummy._seeds and native._seeds[0] is not None
    assert np.array_equal(native.reset(), dummy.reset())


def test_env_is_wrapped_answers_as_make_vec_env_does():
    native = make_sb3_vec_env(FLAPPY, n_envs=2, seed=0)
    dummy = make_vec_env(FLAPPY, n_envs=2, seed=0)
    for wrapper in (
        Monitor,
        gym.wrappers.TimeLimit,
        gym.wrappers.OrderEnforcing,
        gym.Wrapper,
        gym.wrappers.RecordEpisodeStatistics,
        gym.wrappers.ClipReward,
    ):
        assert native.env_is_wrapped(wrapper) == dummy.env_is_wrapped(wrapper), wrapper
    assert native.env_is_wrapped(Monitor, indices=[1]) == [True]


def test_get_attr_set_attr_and_env_method():
    venv = make_sb3_vec_env(FLAPPY, n_envs=3, seed=0, env_kwargs={"reward_scheme": "original"})
    assert venv.get_attr("reward_scheme") == ["original"] * 3
    assert venv.get_attr("frame_skip", indices=[0, 2]) == [4, 4]
    assert venv.get_attr("observation_space", 1) == [venv.observation_space]
    assert venv.get_attr("render_mode") == [None] * 3 and venv.render_mode is None
    assert venv.has_attr("frame_skip") and not venv.has_attr("no_such_attribute")
    with pytest.raises(AttributeError, match="has no attribute 'no_such_attribute' shared by its sub-envs"):
        venv.get_attr("no_such_attribute")
    venv.set_attr("normalize_obs", False)
    assert venv.get_attr("normalize_obs") == [False] * 3
    with pytest.raises(NativeVecEnvError, match=r"set_attr\('normalize_obs'\) for sub-envs \[1\]"):
        venv.set_attr("normalize_obs", True, indices=[1])
    assert venv.env_method("get_episode_rewards") == [[], [], []]
    with pytest.raises(NativeVecEnvError, match=r"env_method\('reset'\) is not available"):
        venv.env_method("reset")


def test_render_raises_a_clear_error_and_close_is_idempotent():
    venv = make_sb3_vec_env(FLAPPY, n_envs=2, seed=0)
    venv.reset()
    with pytest.raises(NativeVecEnvError, match="does not render; render a scalar"):
        venv.render()
    with pytest.raises(NativeVecEnvError, match="does not render"):
        venv.get_images()
    venv.close()
    venv.close()
    assert venv.closed


def test_bad_actions_and_per_env_options_are_refused():
    venv = make_sb3_vec_env(FLAPPY, n_envs=2, seed=0)
    venv.reset()
    with pytest.raises(
        ValueError, match=r"invalid actions \[0, 2\]; FlappyBird-v0 actions are integers in \[0, 1\]"
    ):
        venv.step(np.array([0, 2]))
    with pytest.raises(ValueError, match=r"actions must have shape \(2,\), got \(3,\)"):
        venv.step(np.array([0, 1, 0]))
    obs, *_ = venv.step(np.array([[0], [1]]))  # (n, 1), as some policies give, is reshaped
    assert obs.shape == (2, 8)
    venv.set_options([{"a": 1}, {}])
    with pytest.raises(ConfigError, match="set the same options for every sub-env"):
        venv.reset()


# ------------------------------------------------------------------ which VecEnv make_sb3_vec_env builds
def test_make_sb3_vec_env_uses_the_native_env_only_where_it_is_exact():
    assert EXACT_NATIVE_ENV_IDS == {FLAPPY, "es_bench/FlappyBird-v0"}
    assert uses_native_vec_env(FLAPPY) and uses_native_vec_env("es_bench/FlappyBird-v0")
    assert not uses_native_vec_env("CartPole-v1")
    assert not uses_native_vec_env("es_bench/Breakout-v0")  # native, but not bit for bit
    assert not uses_native_vec_env("NoSuchEnv-v0")
    assert isinstance(make_sb3_vec_env("CartPole-v1", n_envs=2, seed=0), DummyVecEnv)
    assert isinstance(make_sb3_vec_env(FLAPPY, n_envs=2, seed=0, native=False), DummyVecEnv)
    # the vector env allows at most 16 frames per step: the scalar envs take over
    assert isinstance(make_sb3_vec_env(FLAPPY, 2, 0, {"frame_skip": 20}), DummyVecEnv)


def test_make_sb3_vec_env_errors_say_what_to_do():
    with pytest.raises(ConfigError, match="invalid n_envs: got 0; use an integer >= 1"):
        make_sb3_vec_env(FLAPPY, n_envs=0)
    with pytest.raises(ConfigError, match="invalid native: got 'yes'"):
        make_sb3_vec_env(FLAPPY, native="yes")  # type: ignore[arg-type]
    with pytest.raises(
        ConfigError, match="invalid env_id: got 'Acrobot-v1'; this env has no native vector env"
    ):
        make_sb3_vec_env("Acrobot-v1", native=True)
    with pytest.raises(ConfigError, match="its vector env cannot be built with autoreset_mode=SameStep"):
        make_sb3_vec_env("CartPole-v1", native=True)  # Gymnasium's CartPoleVectorEnv: next-step only
    with pytest.raises(ConfigError, match="invalid frame_skip: got 20"):
        make_sb3_vec_env(FLAPPY, env_kwargs={"frame_skip": 20}, native=True)
    with pytest.raises(ConfigError, match="invalid env_kwargs\\['autoreset_mode'\\]"):
        NativeVecEnv(FLAPPY, 2, env_kwargs={"autoreset_mode": "NextStep"})
    with pytest.raises(ConfigError, match="invalid reward_scheme"):  # bad for the scalar envs too
        make_sb3_vec_env(FLAPPY, env_kwargs={"reward_scheme": "nope"})


def test_protocol_runs_train_dqn_and_ppo_on_the_native_adapter():
    from es_bench.protocols.execution.single_run import build_model

    model = build_model("PPO", "MlpPolicy", FLAPPY, {}, {"n_steps": 16}, seed=0, n_envs=4)
    # the runner wraps it in FiniteObservations (NaN/inf guard): the adapter is underneath
    assert isinstance(model.get_env().unwrapped, NativeVecEnv) and model.get_env().num_envs == 4
    model = build_model(
        "DQN", "MlpPolicy", FLAPPY, {}, {}, seed=0, n_envs=2, vec_normalize={"norm_reward": False}
    )
    assert isinstance(model.get_env(), VecNormalize) and isinstance(model.get_env().unwrapped, NativeVecEnv)


# ------------------------------------------------------------------ training gives the same model
@pytest.fixture
def one_thread():
    threads = th.get_num_threads()
    th.set_num_threads(1)
    yield
    th.set_num_threads(threads)


def _params(model: Any) -> dict[str, th.Tensor]:
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def _assert_same_model(a: Any, b: Any) -> None:
    pa, pb = _params(a), _params(b)
    assert pa.keys() == pb.keys()
    for key in pa:
        assert th.equal(pa[key], pb[key]), key
    assert a.num_timesteps == b.num_timesteps and a._n_updates == b._n_updates > 0
    assert [(e["r"], e["l"]) for e in a.ep_info_buffer] == [(e["r"], e["l"]) for e in b.ep_info_buffer]
    assert len(a.ep_info_buffer) > 10


def test_dqn_learns_exactly_the_same_parameters_on_the_adapter(one_thread):
    def train(native: bool) -> DQN:
        venv = make_sb3_vec_env(FLAPPY, n_envs=8, seed=0, native=native)
        model = DQN(
            "MlpPolicy",
            venv,
            learning_starts=400,
            buffer_size=2000,
            batch_size=32,
            train_freq=2,
            target_update_interval=200,
            policy_kwargs={"net_arch": [32, 32]},
            seed=0,
            device="cpu",
        )
        return model.learn(3000)

    native, dummy = train(True), train(False)
    assert isinstance(native.get_env(), NativeVecEnv) and isinstance(dummy.get_env(), DummyVecEnv)
    _assert_same_model(native, dummy)
    rb_n, rb_d = native.replay_buffer, dummy.replay_buffer
    for field in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        assert np.array_equal(getattr(rb_n, field), getattr(rb_d, field)), field


def test_ppo_with_vec_normalize_learns_exactly_the_same_parameters_on_the_adapter(one_thread):
    def train(native: bool) -> PPO:
        venv = VecNormalize(
            make_sb3_vec_env(FLAPPY, n_envs=8, seed=1, native=native, env_kwargs={"max_episode_steps": 40})
        )
        model = PPO(
            "MlpPolicy",
            venv,
            n_steps=64,
            batch_size=128,
            n_epochs=2,
            policy_kwargs={"net_arch": [32, 32]},
            seed=1,
            device="cpu",
        )
        return model.learn(3072)

    native, dummy = train(True), train(False)
    _assert_same_model(native, dummy)
    vn_n, vn_d = native.get_vec_normalize_env(), dummy.get_vec_normalize_env()
    assert np.array_equal(vn_n.obs_rms.mean, vn_d.obs_rms.mean)
    assert np.array_equal(vn_n.ret_rms.var, vn_d.ret_rms.var)


# ------------------------------------------------------------------ a protocol stores the same results
FLAPPY_PROTOCOL = """\
name: adapter-e2e
env: {id: FlappyBird-v0}
seeds: [0]
budget: {timesteps: 4096}
eval: {every_steps: 2048, episodes: 3}
threshold: {fractions: [0.01]}
executor: {jobs: 1, threads_per_run: 1}
algorithms:
  es:
    algo: ESAlgo
    hyperparams: {population_size: 4, sigma: 0.05, learning_rate: 0.01, backend: serial}
    policy_kwargs: {net_arch: [16], activation_fn: Tanh}
  dqn:
    algo: DQN
    n_envs: 8
    hyperparams: {learning_starts: 500, buffer_size: 2000, batch_size: 32, train_freq: 2}
    policy_kwargs: {net_arch: [16], activation_fn: Tanh}
  ppo:
    algo: PPO
    n_envs: 8
    vec_normalize: {norm_reward: true}
    hyperparams: {n_steps: 64, batch_size: 128, n_epochs: 2}
    policy_kwargs: {net_arch: [16]}
  es_dqn:
    algo: DQN
    n_envs: 8
    pretrain: {from: es, timesteps: 1000, prefill_steps: 400}
    hyperparams: {buffer_size: 2000, batch_size: 32, train_freq: 2}
"""


def _stored(out: Any) -> dict[str, Any]:
    """Everything a run stores except its clock readings."""
    from es_bench.protocols.store import Store

    with Store(out) as store:
        curves = {
            run_id: [(p.phase, p.timesteps, p.return_mean, p.returns, p.length_mean) for p in curve]
            for run_id, curve in store.curves().items()
        }
        finals = {
            k: (f.timesteps, f.final_return_mean, f.pretrain_timesteps, f.stop_reason)
            for k, f in store.final_metrics().items()
        }
        assert all(r.status == "finished" for r in store.runs())
    return {"curves": curves, "finals": finals}


@pytest.mark.slow
def test_a_flappy_protocol_stores_the_same_results_as_on_make_vec_env(tmp_path, monkeypatch):
    import es_bench.envs.sb3_vec_env as sb3_vec_env
    from es_bench.cli import main

    path = tmp_path / "p.yaml"
    path.write_text(FLAPPY_PROTOCOL, encoding="utf-8")
    assert uses_native_vec_env(FLAPPY)
    assert main(["run", str(path), "--out", str(tmp_path / "native"), "--quiet", "--no-report"]) == 0
    monkeypatch.setattr(sb3_vec_env, "EXACT_NATIVE_ENV_IDS", frozenset())  # the old make_vec_env path
    assert not uses_native_vec_env(FLAPPY)
    assert main(["run", str(path), "--out", str(tmp_path / "dummy"), "--quiet", "--no-report"]) == 0
    native, dummy = _stored(tmp_path / "native"), _stored(tmp_path / "dummy")
    assert len(native["curves"]) == 4
    assert native == dummy
