import csv
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CheckpointCallback,
    EvalCallback,
    StopTrainingOnMaxEpisodes,
    StopTrainingOnRewardThreshold,
)
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

import es_bench
from es_bench.algos import ESAlgo, MlpPolicy
from es_bench.algos.callbacks import per_generation
from es_bench.errors import ConfigError


def paper_flappy(seed: int = 1, **kw) -> ESAlgo:
    args = dict(population_size=16, sigma=0.05, learning_rate=0.005, seed=seed, backend="serial")
    args.update(kw)
    return ESAlgo("MlpPolicy", "FlappyBird-v0", **args)


def mean_return(model: ESAlgo, env_id: str, seeds: range) -> float:
    env = gym.make(env_id)
    total = []
    for s in seeds:
        obs, _ = env.reset(seed=s)
        ret, done = 0.0, False
        while not done:
            action, _ = model.predict(obs)
            obs, r, term, trunc, _ = env.step(action)
            ret += r
            done = term or trunc
        total.append(ret)
    return float(np.mean(total))


class StopAfter(BaseCallback):
    es_bench_per_generation = True  # on_step once per generation, after the update

    def __init__(self, generations: int):
        super().__init__()
        self.generations = generations
        self.seen_timesteps: list[int] = []

    def _on_step(self) -> bool:
        self.seen_timesteps.append(self.num_timesteps)
        return self.n_calls < self.generations


def test_exported_from_package():
    assert es_bench.ESAlgo is ESAlgo
    model = paper_flappy()
    assert isinstance(model.policy, MlpPolicy)
    assert [type(m) for m in model.policy.net] == [nn.Linear, nn.Tanh, nn.Linear, nn.Tanh, nn.Linear]


def test_flappy_paper_settings_improve_clearly():
    # population 16, sigma 0.05, lr 0.005, 64x64 Tanh; a random policy scores 0.78
    model = paper_flappy(seed=1)
    before = mean_return(model, "FlappyBird-v0", range(100, 110))
    model.learn(100_000)
    after = mean_return(model, "FlappyBird-v0", range(100, 110))
    assert before < 2.0
    assert after >= 10.0  # passes pipes: >= 12x the random return


def test_num_timesteps_counts_real_env_steps(step_counter):
    model = ESAlgo("MlpPolicy", "es_bench_test/CountingCartPole-v0", population_size=6,
                   episodes_per_candidate=2, seed=0, backend="serial")
    step_counter.steps = 0  # ignore the steps SB3's own env wrapper took
    cb = StopAfter(4)
    model.learn(10**9, callback=cb)
    assert model.num_timesteps == step_counter.steps
    assert cb.seen_timesteps[-1] == model.num_timesteps
    assert len(cb.seen_timesteps) == 4 == model._n_updates
    assert sum(ep["l"] for ep in model.ep_info_buffer) == model.num_timesteps


def test_learn_stops_at_budget_and_continues():
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=0, backend="serial")
    model.learn(300)
    first = model.num_timesteps
    assert first >= 300
    model.learn(300, reset_num_timesteps=False)
    assert model.num_timesteps >= first + 300
    model.learn(100)  # reset: counts from zero again
    assert 100 <= model.num_timesteps < first + 300


def test_callback_false_stops_training():
    model = paper_flappy()
    cb = StopAfter(3)
    model.learn(10**8, callback=cb)
    assert model._n_updates == 3
    assert cb.seen_timesteps == sorted(cb.seen_timesteps)


def test_episode_based_sb3_callbacks_see_the_generation_episodes():
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=8, episodes_per_candidate=2,
                   seed=0, backend="serial")
    model.learn(10**9, callback=StopTrainingOnMaxEpisodes(max_episodes=40))
    # 16 episodes per generation, counted as they end: the 40th ends in generation 3, discarded
    assert model._n_updates == 2


def test_eval_callback_with_reward_threshold_stops_training(tmp_path):
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=16, sigma=0.1, learning_rate=0.05,
                   seed=0, backend="serial")
    stop = StopTrainingOnRewardThreshold(reward_threshold=150, verbose=0)
    eval_cb = EvalCallback(Monitor(gym.make("CartPole-v1")), callback_on_new_best=stop, eval_freq=200,
                           n_eval_episodes=3, best_model_save_path=str(tmp_path), verbose=0)
    model.learn(2_000_000, callback=eval_cb)
    assert eval_cb.best_mean_reward >= 150
    assert model.num_timesteps < 2_000_000
    assert (tmp_path / "best_model.zip").exists()
    ESAlgo.load(tmp_path / "best_model.zip")


def test_save_load_resume_is_bit_for_bit(tmp_path):
    uninterrupted = paper_flappy(seed=3)
    uninterrupted.learn(10**9, callback=StopAfter(8))

    first_half = paper_flappy(seed=3)
    first_half.learn(10**9, callback=StopAfter(4))
    first_half.save(tmp_path / "half.zip")
    resumed = ESAlgo.load(tmp_path / "half.zip", env="FlappyBird-v0")
    assert resumed._n_updates == 4 and resumed.num_timesteps == first_half.num_timesteps
    resumed.learn(10**9, callback=StopAfter(4), reset_num_timesteps=False)

    np.testing.assert_array_equal(resumed.get_flat_params(), uninterrupted.get_flat_params())
    assert resumed.es.fingerprint() == uninterrupted.es.fingerprint()
    assert resumed.num_timesteps == uninterrupted.num_timesteps
    np.testing.assert_array_equal(resumed.obs_rms.mean, uninterrupted.obs_rms.mean)
    np.testing.assert_array_equal(resumed.obs_rms.var, uninterrupted.obs_rms.var)


def test_checkpoint_saved_during_learn_resumes_exactly(tmp_path):
    full = paper_flappy(seed=4, learning_rate=lambda p: 0.01 * p)
    budget = 20_000
    full.learn(budget, callback=per_generation(CheckpointCallback(save_freq=3, save_path=str(tmp_path))))
    ckpts = sorted(tmp_path.glob("rl_model_*_steps.zip"), key=lambda p: int(p.stem.split("_")[2]))
    assert ckpts
    resumed = ESAlgo.load(ckpts[0], env="FlappyBird-v0")
    assert resumed._n_updates == 3
    resumed.learn(budget - resumed.num_timesteps, reset_num_timesteps=False)
    np.testing.assert_array_equal(resumed.get_flat_params(), full.get_flat_params())
    assert resumed.num_timesteps == full.num_timesteps


def test_loaded_model_predicts_identically(tmp_path):
    model = paper_flappy()
    model.learn(3000)
    model.save(tmp_path / "m.zip")
    loaded = ESAlgo.load(tmp_path / "m.zip")  # no env: prediction only
    obs = np.random.default_rng(0).uniform(-1, 1, (50, 8)).astype(np.float32)
    np.testing.assert_array_equal(model.predict(obs)[0], loaded.predict(obs)[0])
    with pytest.raises(ConfigError, match="no environment to learn on"):
        loaded.learn(1000)


def test_works_with_make_vec_env():
    venv = make_vec_env("CartPole-v1", n_envs=4, seed=0)
    model = ESAlgo("MlpPolicy", venv, population_size=16, sigma=0.1, learning_rate=0.05, seed=0)
    assert model.resolved_backend() == "serial"
    model.learn(30_000)
    assert model.n_envs == 4
    assert mean_return(model, "CartPole-v1", range(3)) >= 150


def test_works_with_plain_id_and_gym_env_instances():
    a = ESAlgo("MlpPolicy", "CartPole-v1", population_size=8, seed=2, backend="serial")
    b = ESAlgo("MlpPolicy", gym.make("CartPole-v1"), population_size=8, seed=2, backend="serial")
    a.learn(3000)
    b.learn(3000)
    np.testing.assert_array_equal(a.get_flat_params(), b.get_flat_params())


def test_continuous_actions_are_clipped_means():
    model = ESAlgo("MlpPolicy", "Pendulum-v1", population_size=8, seed=0, backend="serial",
                   policy_kwargs={"net_arch": [32] * 4})
    model.learn(4000)
    obs = np.random.default_rng(0).uniform(-1, 1, (20, 3)).astype(np.float32)
    actions, _ = model.predict(obs)
    assert actions.shape == (20, 1)
    assert np.all(np.abs(actions) <= 2.0)


def test_image_observations_with_cnn_policy():
    model = ESAlgo("CnnPolicy", "es_bench_test/TinyImage-v0", population_size=4, seed=0,
                   backend="serial", policy_kwargs={"features_extractor_kwargs": {"features_dim": 16}})
    assert model.observation_space.shape == (1, 36, 36)  # transposed as SB3 does
    assert not model.normalize_observations and model.obs_rms is None
    model.learn(200)
    assert model.num_timesteps >= 200


def test_logger_writes_sb3_keys(tmp_path):
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=0, backend="serial",
                   learning_rate=lambda progress: 0.02 * progress)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(2000, log_interval=1)
    with open(tmp_path / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    keys = set(rows[0])
    for key in ("rollout/ep_rew_mean", "rollout/ep_len_mean", "time/fps", "time/total_timesteps",
                "train/learning_rate", "train/sigma", "train/grad_norm", "train/fitness_mean"):
        assert key in keys
    lrs = [float(r["train/learning_rate"]) for r in rows]
    assert lrs == sorted(lrs, reverse=True) and lrs[-1] < lrs[0] == 0.02
    assert int(rows[-1]["time/total_timesteps"]) == model.num_timesteps


def test_progress_bar_runs():
    model = ESAlgo("MlpPolicy", "CartPole-v1", population_size=4, seed=0, backend="serial")
    model.learn(1000, progress_bar=True)
    assert model.num_timesteps >= 1000


def test_observation_normalization_contract():
    model = paper_flappy()
    assert model.normalize_observations
    assert isinstance(model.obs_rms, RunningMeanStd)
    assert model.clip_obs == 10.0 and model.obs_norm_epsilon == 1e-8
    model.learn(2000)
    assert model.obs_rms.count == pytest.approx(model.num_timesteps + 1e-4)
    # same function as a VecNormalize holding these statistics
    venv = VecNormalize(make_vec_env("FlappyBird-v0", n_envs=1), norm_reward=False,
                        clip_obs=model.clip_obs, epsilon=model.obs_norm_epsilon)
    venv.obs_rms = model.obs_rms
    obs = np.random.default_rng(0).uniform(-3, 3, (7, 8)).astype(np.float32)
    np.testing.assert_array_equal(model.normalize_obs(obs), venv.normalize_obs(obs))
    off = paper_flappy(normalize_observations=False)
    assert off.obs_rms is None and off.normalize_obs(obs) is obs


def test_get_set_parameters_and_flat_params():
    a = paper_flappy(seed=0)
    b = paper_flappy(seed=9)
    b.set_parameters(a.get_parameters())
    np.testing.assert_array_equal(a.get_flat_params(), b.get_flat_params())
    np.testing.assert_array_equal(b.es.theta, a.get_flat_params())
    vec = np.linspace(-1, 1, a.get_flat_params().size, dtype=np.float32)
    a.set_flat_params(vec)
    np.testing.assert_array_equal(a.get_flat_params(), vec)
    np.testing.assert_array_equal(a.es.theta, vec)


def test_same_seed_reproducible_different_seed_differs():
    runs = []
    for seed in (7, 7, 8):
        m = paper_flappy(seed=seed)
        m.learn(5000)
        runs.append(m.get_flat_params())
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"sigma": 0.0}, "invalid sigma: got 0.0"),
        ({"population_size": 15}, "antithetic sampling needs an even population"),
        ({"learning_rate": -1.0}, "invalid learning_rate"),
        ({"episodes_per_candidate": 0}, "invalid episodes_per_candidate"),
        ({"backend": "mpi"}, "invalid backend"),
        ({"vectorization_mode": "fast"}, "invalid vectorization_mode"),
        ({"n_workers": 0}, "invalid n_workers"),
        ({"fitness_shaping": "ranks"}, "invalid fitness_shaping"),
    ],
)
def test_bad_hyperparameters_raise_clear_errors(kwargs, match):
    with pytest.raises(ConfigError, match=match) as info:
        ESAlgo("MlpPolicy", "CartPole-v1", **kwargs)
    assert "\n" not in str(info.value)


def test_unsupported_policy_and_action_space():
    with pytest.raises(ConfigError, match="invalid policy"):
        ESAlgo("MultiInputPolicy", "CartPole-v1")

    class MultiDiscreteEnv(gym.Env):
        observation_space = spaces.Box(-1, 1, (2,), np.float32)
        action_space = spaces.MultiDiscrete([2, 3])

        def reset(self, *, seed=None, options=None):
            return np.zeros(2, np.float32), {}

        def step(self, action):
            return np.zeros(2, np.float32), 0.0, True, False, {}

    with pytest.raises(ConfigError, match="Discrete and Box action spaces only"):
        ESAlgo("MlpPolicy", MultiDiscreteEnv())


def test_a_model_saved_by_es_bench_0_1_0_loads_and_continues_exactly():
    # Saved by the previous layout (ESAlgo with its own master/replica protocol, OpenAIES pickled
    # with its noise cache): CartPole-v1, population 4, net_arch [8], seed 11, after 2
    # generations; the .npz holds what that version computed 2 generations later.
    data = Path(__file__).parent / "data"
    with open(data / "esalgo_0.1.0_cartpole.sb3", "rb") as f:
        model = ESAlgo.load(f, env="CartPole-v1")
    assert model._n_updates == 2 and model.backend_kwargs == {}
    assert model.es._cache is None  # dropped on unpickling
    model.learn(10**9, callback=lambda _l, _g: model._n_updates < 4, log_interval=None,
                reset_num_timesteps=False)
    expected = np.load(data / "esalgo_0.1.0_cartpole_continued.npz")
    np.testing.assert_array_equal(model.get_flat_params(), expected["params"])
    assert model.num_timesteps == int(expected["num_timesteps"])
    assert model.es.fingerprint() == int(expected["fingerprint"])
