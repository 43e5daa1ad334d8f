"""Env instances are used as given (lanes are copies); ids keep the native vector env; no VecNormalize."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize

from es_bench.algos import ESAlgo
from es_bench.algos.lanes import recipe_for
from es_bench.errors import ConfigError


def _short_cartpole() -> gym.Env:
    env = gym.make("CartPole-v1")
    env.unwrapped.x_threshold = 0.05  # an attribute set after make: episodes end early
    return env


def _es(env, **kwargs) -> ESAlgo:
    kwargs = {"backend": "serial", **kwargs}
    return ESAlgo("MlpPolicy", env, population_size=4, seed=0, policy_kwargs={"net_arch": [8]}, **kwargs)


def _one_generation(model: ESAlgo) -> list[int]:
    model.learn(1, log_interval=None)  # one generation
    return [int(ep["l"]) for ep in model.ep_info_buffer]


def test_lanes_are_copies_of_the_instance_as_given():
    env = _short_cartpole()
    recipe = recipe_for(env)
    assert recipe.vectorization_mode == "sync" and recipe.env_bytes is not None
    env.unwrapped.x_threshold = 9.0  # changed after the model took its copy: not seen
    lanes = recipe.make_lanes(2)
    assert [e.unwrapped.x_threshold for e in lanes.envs] == [0.05, 0.05]
    assert lanes.envs[0] is not lanes.envs[1] is not env


def test_wrappers_and_attributes_of_an_instance_shape_the_episodes():
    wrapped = gym.wrappers.TransformReward(_short_cartpole(), lambda r: 10.0 * r)
    model = _es(wrapped)
    lengths = _one_generation(model)
    returns = [ep["r"] for ep in model.ep_info_buffer]
    assert len(lengths) == 4 and max(lengths) < 20  # the default x_threshold (2.4) gives more
    assert returns == [10.0 * n for n in lengths]
    default = _one_generation(_es(gym.make("CartPole-v1")))
    assert min(default) > max(lengths)


def test_an_instance_and_its_id_train_identically_when_unchanged():
    a = _es("CartPole-v1")
    b = _es(gym.make("CartPole-v1"))
    assert _one_generation(a) == _one_generation(b)
    np.testing.assert_array_equal(a.get_flat_params(), b.get_flat_params())


def test_ids_and_specs_keep_the_native_vector_env():
    assert recipe_for("FlappyBird-v0").vectorization_mode == "vector_entry_point"
    spec = gym.make("FlappyBird-v0", reward_scheme="paper").spec
    recipe = recipe_for(spec)
    assert recipe.vectorization_mode == "vector_entry_point" and recipe.env_bytes is None
    model = ESAlgo("MlpPolicy", spec, population_size=4, seed=0, backend="serial")
    assert model._env_recipe.spec.kwargs["reward_scheme"] == "paper"
    assert model.resolved_backend() == "serial"


def test_the_native_vector_env_of_an_instance_is_refused():
    with pytest.raises(ConfigError, match=r"pass 'FlappyBird-v0' .* instead of the env instance"):
        _es(gym.make("FlappyBird-v0"), vectorization_mode="vector_entry_point")


def test_an_instance_that_cannot_be_pickled_is_played_in_process():
    env = _short_cartpole()
    env.unwrapped.lock = __import__("threading").Lock()  # cannot be pickled
    model = _es(env)
    assert model._env_recipe is None
    assert max(_one_generation(model)) < 20
    with pytest.raises(ConfigError, match="can only be evaluated in-process"):
        _es(env, backend="processes").learn(100)


def test_vec_normalize_is_refused_everywhere(tmp_path):
    venv = VecNormalize(make_vec_env("CartPole-v1", n_envs=2))
    message = "got a VecNormalize-wrapped VecEnv; ESAlgo normalises observations itself"
    with pytest.raises(ConfigError, match=message):
        _es(venv)
    model = _es("CartPole-v1")
    with pytest.raises(ConfigError, match=message):
        model.set_env(venv)
    model.save(tmp_path / "m.zip")
    with pytest.raises(ConfigError, match=message):
        ESAlgo.load(tmp_path / "m.zip", env=venv)
