"""The observation statistics live in the policy: predict, save, export and parameters keep them.

``tests/algos/data/esalgo_flappy_pinned.npz`` was computed by the code that kept them outside the
policy (``model.obs_rms`` a plain RunningMeanStd): training must stay bit for bit the same.
``esalgo_obsrms_in_state_flappy.sb3`` was saved by that code (statistics only in the es_bench
part of the zip, none in ``policy.pth``); ``..._continued.npz`` is what it computed after
continuing that zip to 6000 steps.
"""

from __future__ import annotations

import copy
import io
import pickle
from pathlib import Path

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.running_mean_std import RunningMeanStd

from es_bench.algos import ESAlgo
from es_bench.algos.policies import ESPolicy, MlpPolicy
from es_bench.errors import ConfigError

DATA = Path(__file__).parent / "data"


def _flappy(seed: int = 3, **kwargs) -> ESAlgo:
    return ESAlgo("MlpPolicy", "FlappyBird-v0", population_size=8, sigma=0.1, learning_rate=0.05,
                  seed=seed, backend="serial", policy_kwargs={"net_arch": [16]}, **kwargs)


@pytest.fixture(scope="module")
def trained() -> ESAlgo:
    model = _flappy()
    model.learn(3000, log_interval=None)
    return model


def _obs(n: int = 64) -> np.ndarray:
    return np.random.default_rng(0).uniform(-3, 3, (n, 8)).astype(np.float32)


def test_training_is_bit_identical_to_the_statistics_outside_the_policy(trained):
    pinned = np.load(DATA / "esalgo_flappy_pinned.npz")
    assert trained._n_updates == int(pinned["n_updates"]) == 23
    assert trained.num_timesteps == int(pinned["num_timesteps"])
    np.testing.assert_array_equal(trained.get_flat_params(), pinned["params"])
    np.testing.assert_array_equal([ep["r"] for ep in trained.ep_info_buffer], pinned["returns"])
    np.testing.assert_array_equal(trained.obs_rms.mean, pinned["mean"])
    np.testing.assert_array_equal(trained.obs_rms.var, pinned["var"])
    assert trained.obs_rms.count == float(pinned["count"])
    assert trained.es.fingerprint() == int(pinned["fingerprint"])


def test_the_statistics_are_policy_buffers(trained):
    state = trained.policy.state_dict()
    assert {"obs_mean", "obs_var", "obs_count"} <= set(state)
    assert state["obs_mean"].dtype == th.float64
    np.testing.assert_array_equal(state["obs_mean"].numpy(), trained.obs_rms.mean)
    np.testing.assert_array_equal(state["obs_var"].numpy(), trained.obs_rms.var)
    assert float(state["obs_count"]) == trained.obs_rms.count == trained.num_timesteps + 1e-4
    # not parameters: ES's flat vector is unchanged
    assert trained.policy.num_params == sum(p.numel() for p in trained.policy.net.parameters())


def test_policy_predict_on_raw_observations_equals_model_predict(trained):
    obs = _obs()
    actions, _ = trained.policy.predict(obs)
    np.testing.assert_array_equal(actions, trained.predict(obs)[0])
    # the same as the network on observations normalised by hand (VecNormalize's formula)
    rms = trained.obs_rms
    by_hand = np.clip((obs - rms.mean) / np.sqrt(rms.var + 1e-8), -10, 10).astype(np.float32)
    np.testing.assert_array_equal(trained.normalize_obs(obs), by_hand)
    with th.no_grad():
        scores = trained.policy.net(th.as_tensor(by_hand))
    np.testing.assert_array_equal(actions, scores.argmax(dim=1).numpy())
    # and the statistics matter: unnormalised inputs choose other actions
    with th.no_grad():
        raw_actions = trained.policy.net(th.as_tensor(obs)).argmax(dim=1).numpy()
    assert not np.array_equal(actions, raw_actions)


def test_policy_save_load_torch_save_and_state_dict_keep_the_statistics(trained, tmp_path):
    obs = _obs()
    expected = trained.predict(obs)[0]
    trained.policy.save(tmp_path / "policy.pth")
    loaded = MlpPolicy.load(tmp_path / "policy.pth")
    assert loaded.normalize_observations and loaded.clip_obs == 10.0
    np.testing.assert_array_equal(loaded.predict(obs)[0], expected)
    buffer = io.BytesIO()
    th.save(trained.policy, buffer)
    buffer.seek(0)
    exported = th.load(buffer, weights_only=False)
    np.testing.assert_array_equal(exported.predict(obs)[0], expected)
    fresh = _flappy(seed=9).policy
    fresh.load_state_dict(trained.policy.state_dict())
    np.testing.assert_array_equal(fresh.predict(obs)[0], expected)


def test_get_set_parameters_round_trip_the_statistics(trained):
    other = _flappy(seed=9)
    assert other.obs_rms.count == 1e-4
    other.set_parameters(trained.get_parameters())
    np.testing.assert_array_equal(other.obs_rms.mean, trained.obs_rms.mean)
    assert other.obs_rms.count == trained.obs_rms.count
    np.testing.assert_array_equal(other.predict(_obs())[0], trained.predict(_obs())[0])
    np.testing.assert_array_equal(other.es.theta, trained.get_flat_params())


def test_parameters_without_statistics_keep_the_models_own(trained):
    other = _flappy(seed=9)
    params = trained.get_parameters()
    params["policy"] = {k: v for k, v in params["policy"].items() if not k.startswith("obs_")}
    other.set_parameters(params)
    np.testing.assert_array_equal(other.get_flat_params(), trained.get_flat_params())
    assert other.obs_rms.count == 1e-4


def test_statistics_into_a_model_without_normalisation_are_refused(trained):
    off = _flappy(normalize_observations=False)
    assert off.obs_rms is None and "obs_mean" not in off.policy.state_dict()
    with pytest.raises(ConfigError, match="has normalize_observations=False; build it with"):
        off.set_parameters(trained.get_parameters())
    with pytest.raises(ConfigError, match="built with normalize_observations=False"):
        off.obs_rms = RunningMeanStd(shape=(8,))


def test_obs_rms_is_a_view_of_the_buffers():
    model = _flappy()
    view = model.obs_rms
    assert isinstance(view, RunningMeanStd)
    batch = np.random.default_rng(1).normal(2.0, 3.0, (500, 8))
    reference = RunningMeanStd(shape=(8,))
    view.update(batch)
    reference.update(batch)
    np.testing.assert_array_equal(model.policy.obs_mean.numpy(), reference.mean)
    np.testing.assert_array_equal(model.obs_rms.var, reference.var)
    assert model.obs_rms.count == reference.count
    with pytest.raises(ValueError, match="read-only"):
        model.obs_rms.mean[0] = 1.0
    # copies are plain RunningMeanStd, detached from the policy
    for detached in (view.copy(), copy.deepcopy(view), pickle.loads(pickle.dumps(view))):
        assert type(detached) is RunningMeanStd
        np.testing.assert_array_equal(detached.mean, reference.mean)
        detached.update(batch)
    np.testing.assert_array_equal(model.obs_rms.mean, reference.mean)
    # assignment copies into the buffers
    model.obs_rms = reference
    reference.update(batch)
    assert model.obs_rms.count == reference.count - 500


def test_obs_rms_of_the_wrong_shape_or_none_is_refused():
    model = _flappy()
    shape = r"invalid obs_rms: got 'statistics of shape \(3,\)/\(3,\)'; use shape \(8,\)"
    with pytest.raises(ConfigError, match=shape):
        model.obs_rms = RunningMeanStd(shape=(3,))
    with pytest.raises(ConfigError, match="this model normalises observations"):
        model.obs_rms = None


def test_a_zip_with_the_statistics_outside_the_policy_loads_and_continues_exactly():
    pinned = np.load(DATA / "esalgo_flappy_pinned.npz")
    expected = np.load(DATA / "esalgo_obsrms_in_state_flappy_continued.npz")
    model = ESAlgo.load(DATA / "esalgo_obsrms_in_state_flappy.sb3", env="FlappyBird-v0")
    np.testing.assert_array_equal(model.policy.obs_mean.numpy(), pinned["mean"])
    assert float(model.policy.obs_count) == float(pinned["count"])
    model.learn(6000, log_interval=None, reset_num_timesteps=False)
    assert model.num_timesteps == int(expected["num_timesteps"])
    np.testing.assert_array_equal(model.get_flat_params(), expected["params"])
    np.testing.assert_array_equal(model.obs_rms.mean, expected["mean"])
    np.testing.assert_array_equal(model.obs_rms.var, expected["var"])
    assert model.obs_rms.count == float(expected["count"])


def test_a_saved_zip_holds_the_statistics_in_policy_pth(trained, tmp_path):
    trained.save(tmp_path / "m.zip")
    params = ESAlgo.load(tmp_path / "m.zip").get_parameters()
    np.testing.assert_array_equal(params["policy"]["obs_var"].numpy(), trained.obs_rms.var)
    policy = ESPolicy(trained.observation_space, trained.action_space, net_arch=[16],
                      normalize_observations=True)
    policy.load_state_dict(params["policy"])
    np.testing.assert_array_equal(policy.predict(_obs())[0], trained.predict(_obs())[0])
