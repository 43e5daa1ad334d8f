"""``ESAlgo.load(path, **overrides)``: every key either takes effect in the next learn or is refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from es_bench.algos import ESAlgo
from es_bench.algos.load_overrides import overridable_keys
from es_bench.errors import ConfigError


def _model() -> ESAlgo:
    return ESAlgo("MlpPolicy", "CartPole-v1", population_size=8, sigma=0.1, learning_rate=0.05,
                  seed=5, backend="serial", policy_kwargs={"net_arch": [8]})


def _generations(model: ESAlgo, n: int) -> None:
    target = model._n_updates + n
    model.learn(10**9, callback=lambda _l, _g: model._n_updates < target, log_interval=None,
                reset_num_timesteps=False)


@pytest.fixture(scope="module")
def saved(tmp_path_factory: pytest.TempPathFactory) -> Path:
    model = _model()
    _generations(model, 2)
    path = tmp_path_factory.mktemp("zips") / "m.zip"
    model.save(path)
    return path


def _load(path: Path, **overrides) -> ESAlgo:
    return ESAlgo.load(path, env="CartPole-v1", **overrides)


def test_sigma_override_takes_effect_and_keeps_the_optimiser_state(saved):
    plain = _load(saved)
    model = _load(saved, sigma=0.5)
    assert model.sigma == model.es.sigma == 0.5 and plain.es.sigma == 0.1
    for name in ("theta", "_m", "_v"):
        np.testing.assert_array_equal(getattr(model.es, name), getattr(plain.es, name))
    assert model.es.step_count == plain.es.step_count == 2
    # the same as changing sigma by hand on the loaded model
    plain.sigma = plain.es.sigma = 0.5
    _generations(model, 1)
    _generations(plain, 1)
    np.testing.assert_array_equal(model.get_flat_params(), plain.get_flat_params())
    assert model.logger.name_to_value["train/sigma"] == 0.5


def test_population_size_override_plays_that_many_candidates(saved):
    model = _load(saved, population_size=4)
    assert model.population_size == model.es.population_size == 4
    _generations(model, 1)
    assert len(model.ep_info_buffer) == 2 * 8 + 4  # two saved generations of 8, then one of 4
    assert model.es.step_count == 3


def test_an_odd_population_with_antithetic_sampling_is_refused(saved):
    with pytest.raises(ConfigError, match="invalid population_size: got 5; antithetic sampling needs"):
        _load(saved, population_size=5)
    model = _load(saved, population_size=5, antithetic=False)
    assert model.es.num_noise == 5


def test_a_new_optimizer_starts_from_zero_moments(saved):
    model = _load(saved, optimizer="sgd", momentum=0.5)
    assert model.es.optimizer == "sgd" and model.es.momentum == 0.5 and model.es.step_count == 0
    assert not model.es._m.any() and not model.es._v.any()
    kept = _load(saved, beta1=0.8)
    assert kept.es.beta1 == 0.8 and kept.es.step_count == 2 and kept.es._m.any()


def test_learning_rate_and_run_settings_take_effect(saved):
    model = _load(saved, learning_rate=0.5, episodes_per_candidate=2, max_episode_steps=20,
                  clip_obs=0.5, backend="serial", batched_forward="numpy")
    assert model.lr_schedule(1.0) == 0.5
    settings = model._settings()
    assert settings.episodes_per_candidate == 2 and settings.max_episode_steps == 20
    assert settings.clip_obs == model.policy.clip_obs == 0.5
    obs = np.full((1, 4), 100.0, dtype=np.float32)
    assert model.normalize_obs(obs).max() == 0.5
    _generations(model, 1)
    assert model.logger.name_to_value["train/learning_rate"] == 0.5
    lengths = [ep["l"] for ep in list(model.ep_info_buffer)[-16:]]
    assert len(model.ep_info_buffer) == 2 * 8 + 16 and max(lengths) <= 20


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"seed": 1}, r"invalid ESAlgo.load override seed=1: a loaded model continues its saved random"),
        ({"obs_norm_epsilon": 1e-5}, "override obs_norm_epsilon=1e-05: it is part of the saved"),
        ({"normalize_observations": False},
         "override normalize_observations=False: the model was saved with normalize_observations=True"),
        ({"policy_kwargs": {"net_arch": [4]}},
         r"the model was saved with policy_kwargs=\{'net_arch': \[8\]\}"),
        ({"sigmaa": 0.5}, r"invalid ESAlgo.load keyword: got 'sigmaa'; ESAlgo.load takes env, .* sigma, "),
        ({"obs_rms": None}, "invalid ESAlgo.load keyword: got 'obs_rms'"),
        ({"sigma": -1.0}, "invalid sigma: got -1.0"),
        ({"episodes_per_candidate": 0}, "invalid episodes_per_candidate: got 0"),
    ],
)
def test_refused_overrides_name_the_key_and_what_to_do(saved, overrides, match):
    with pytest.raises(ConfigError, match=match):
        _load(saved, **overrides)


def test_saved_values_of_the_fixed_keys_are_accepted(saved):
    model = _load(saved, normalize_observations=True, policy_kwargs={"net_arch": [8]})
    assert model.normalize_observations


def test_every_constructor_keyword_is_either_an_override_or_refused():
    assert set(overridable_keys(ESAlgo)) == {
        "population_size", "sigma", "learning_rate", "episodes_per_candidate", "antithetic",
        "fitness_shaping", "optimizer", "momentum", "beta1", "beta2", "weight_decay",
        "normalize_observations", "clip_obs", "max_episode_steps", "backend", "n_workers",
        "backend_kwargs", "vectorization_mode", "batched_forward", "stats_window_size",
        "tensorboard_log", "policy_kwargs", "verbose",
    }
