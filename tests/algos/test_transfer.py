"""Exact ES -> DQN/PPO transfer (issue 5).

Random (or barely trained) ES weights are enough: the claim under test is that the transferred
model computes the same function, not that the ES policy is good.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.torch_layers import FlattenExtractor, NatureCNN
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecNormalize
from torch import nn

import es_bench  # noqa: F401  (registers the envs)
from es_bench.algos import ESAlgo
from es_bench.algos.transfer import (
    PRETRAINED_DQN_EPS,
    es_to_dqn,
    es_to_ppo,
    es_vec_normalize,
    prefill_replay_buffer,
    pretrained_dqn_kwargs,
    transfer_policy_kwargs,
)
from es_bench.errors import ConfigError, TransferError

FLAPPY = "FlappyBird-v0"
BREAKOUT = "es_bench/Breakout-v0"
BREAKOUT_RAM = "es_bench/BreakoutRAM-v0"
CHEETAH = "es_bench/HalfCheetah-v0"
N_OBS = 1000
EVAL_STEPS = 150  # episode cap for the evaluation comparisons (keeps the file fast)
DQN_SMALL = {"buffer_size": 2_000, "learning_starts": 0}


@pytest.fixture(scope="module", autouse=True)
def _run_in_tmp(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """MuJoCo writes MUJOCO_LOG.TXT into the working directory; keep it out of the repo."""
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(tmp_path_factory.mktemp("transfer"))
        yield


def _needs(env_id: str) -> None:
    if env_id in (BREAKOUT, BREAKOUT_RAM):
        pytest.importorskip("ale_py")
    if env_id == CHEETAH:
        pytest.importorskip("mujoco")


def _make(env_id: str, max_episode_steps: int | None = None) -> gym.Env:
    if max_episode_steps is None:
        return gym.make(env_id)
    return gym.make(env_id, max_episode_steps=max_episode_steps)


def _real_obs(env_id: str, n: int, seed: int = 0) -> np.ndarray:
    """Observations from random play (resets included)."""
    env = _make(env_id)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    while len(out) < n:
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
        out.append(obs)
    env.close()
    return np.stack(out[:n])


def _sampled_obs(space: spaces.Box, n: int, rng: np.random.Generator, real: np.ndarray) -> np.ndarray:
    """Observations spread over the space (Gaussian around real ones where it is unbounded)."""
    if np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high)):
        space.seed(int(rng.integers(2**31)))
        return np.stack([space.sample() for _ in range(n)])
    scale = real.std(axis=0) + 1.0
    return (real.mean(axis=0) + rng.normal(size=(n, *space.shape)) * 3 * scale).astype(space.dtype)


def _test_obs(es: ESAlgo, env_id: str, n_real: int, n: int = N_OBS) -> np.ndarray:
    """``n`` observations: real ones, sampled ones and (with obs normalization) extreme ones."""
    rng = np.random.default_rng(1)
    real = _real_obs(env_id, n_real)
    parts = [real]
    if es.obs_rms is not None:  # far outside the statistics: exercises the +-clip_obs branch
        std = np.sqrt(es.obs_rms.var)
        extreme = es.obs_rms.mean + rng.choice([-1, 1], size=(20, *real.shape[1:])) * 50 * std
        parts.append(extreme.astype(real.dtype))
    parts.append(_sampled_obs(es.observation_space, n - sum(len(p) for p in parts), rng, real))
    return np.concatenate(parts)[:n]


def _make_es(
    env_id: str, policy: str = "MlpPolicy", net_arch: list[int] | None = None, seed: int = 0
) -> ESAlgo:
    """An untrained ES model with non-trivial obs statistics (from real observations)."""
    policy_kwargs = {} if net_arch is None else {"net_arch": net_arch}
    es = ESAlgo(policy, _make(env_id), seed=seed, backend="serial", policy_kwargs=policy_kwargs)
    if es.obs_rms is not None:
        es.obs_rms.update(_real_obs(env_id, 300, seed=seed + 7).astype(np.float64))
    return es


def _eval_env(env_id: str, seed: int) -> DummyVecEnv:
    venv = DummyVecEnv([lambda: Monitor(_make(env_id, EVAL_STEPS))])
    venv.seed(seed)
    return venv


def _same_first_evaluation(
    es: ESAlgo, model: DQN | PPO, env_id: str, n_episodes: int = 3, seed: int = 123
) -> tuple[list[float], list[int]]:
    """Evaluate ES and the transferred model on identically seeded envs; return the ES scores."""
    es_scores, es_lengths = evaluate_policy(
        es, _eval_env(env_id, seed), n_eval_episodes=n_episodes, return_episode_rewards=True
    )
    venv: VecEnv = _eval_env(env_id, seed)
    if es.obs_rms is not None:
        venv = es_vec_normalize(es, venv)
        venv.seed(seed)
    scores, lengths = evaluate_policy(
        model, venv, n_eval_episodes=n_episodes, deterministic=True, return_episode_rewards=True
    )
    assert scores == es_scores
    assert lengths == es_lengths
    return es_scores, es_lengths


def _normalized(vec_normalize: VecNormalize | None, obs: np.ndarray) -> np.ndarray:
    return obs if vec_normalize is None else vec_normalize.normalize_obs(obs)


def _es_outputs(es: ESAlgo, obs: np.ndarray) -> th.Tensor:
    with th.no_grad():
        return es.policy(es.policy.obs_to_tensor(obs)[0])  # the ES policy normalises raw obs itself


def _state(model: DQN | PPO) -> dict[str, th.Tensor]:
    return {k: v.detach().clone() for k, v in model.policy.state_dict().items()}


def _assert_unchanged(model: DQN | PPO, before: dict[str, th.Tensor]) -> None:
    after = model.policy.state_dict()
    assert after.keys() == before.keys()
    assert all(th.equal(after[k], v) for k, v in before.items())


# ------------------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="module")
def flappy_es() -> ESAlgo:
    es = ESAlgo(
        "MlpPolicy",
        FLAPPY,
        seed=0,
        backend="serial",
        population_size=8,
        policy_kwargs={"net_arch": [64, 64], "activation_fn": nn.Tanh},
    )
    es.learn(total_timesteps=1_000)  # a real ES update and obs statistics from ES itself
    assert es.num_timesteps > 0 and es.obs_rms is not None and es.obs_rms.count > 1
    return es


@pytest.fixture(scope="module")
def breakout_ram_es() -> ESAlgo:
    _needs(BREAKOUT_RAM)
    return _make_es(BREAKOUT_RAM, net_arch=[256, 256])


@pytest.fixture(scope="module")
def breakout_cnn_es() -> ESAlgo:
    _needs(BREAKOUT)
    es = _make_es(BREAKOUT, policy="CnnPolicy")
    assert es.obs_rms is None  # images are only divided by 255
    return es


@pytest.fixture(scope="module")
def cheetah_es() -> ESAlgo:
    _needs(CHEETAH)
    es = _make_es(CHEETAH, net_arch=[32, 32, 32, 32])
    es.set_flat_params(es.get_flat_params() * 4)  # larger outputs: some actions get clipped
    return es


def _dqn(es: ESAlgo, env_id: str, policy: str = "MlpPolicy", **kwargs) -> DQN:
    kwargs = {**DQN_SMALL, "policy_kwargs": transfer_policy_kwargs(es, "DQN"), **kwargs}
    return DQN(policy, _make(env_id), seed=0, **kwargs)


def _ppo(es: ESAlgo, env_id: str, policy: str = "MlpPolicy", **kwargs) -> PPO:
    policy_kwargs = {**transfer_policy_kwargs(es, "PPO"), **kwargs.pop("policy_kwargs", {})}
    return PPO(policy, _make(env_id), seed=0, n_steps=64, policy_kwargs=policy_kwargs, **kwargs)


# ----------------------------------------------------------------------------- DQN exactness


@pytest.mark.parametrize(
    ("es_fixture", "env_id", "n_real"),
    [("flappy_es", FLAPPY, 400), ("breakout_ram_es", BREAKOUT_RAM, 400)],
    ids=["flappy", "breakout-ram"],
)
def test_dqn_mlp_greedy_actions_identical(
    request: pytest.FixtureRequest, es_fixture: str, env_id: str, n_real: int
) -> None:
    es: ESAlgo = request.getfixturevalue(es_fixture)
    dqn = _dqn(es, env_id)
    vec_normalize = es_to_dqn(es, dqn)

    assert isinstance(vec_normalize, VecNormalize)
    assert dqn.get_env() is vec_normalize and not vec_normalize.training
    assert not vec_normalize.norm_reward and vec_normalize.clip_obs == es.clip_obs
    np.testing.assert_array_equal(vec_normalize.obs_rms.mean, es.obs_rms.mean)
    assert vec_normalize.obs_rms is not es.obs_rms  # a copy: DQN training never touches ES

    obs = _test_obs(es, env_id, n_real)
    assert obs.shape == (N_OBS, *es.observation_space.shape)
    es_actions, _ = es.predict(obs, deterministic=True)
    dqn_actions, _ = dqn.predict(_normalized(vec_normalize, obs), deterministic=True)
    np.testing.assert_array_equal(dqn_actions, es_actions)
    assert len(np.unique(es_actions)) > 1  # the comparison is not vacuous

    # the whole network, output head included, in the online AND the target network
    q_in = dqn.policy.obs_to_tensor(_normalized(vec_normalize, obs))[0]
    with th.no_grad():
        assert th.equal(dqn.q_net(q_in), _es_outputs(es, obs))
        assert th.equal(dqn.q_net_target(q_in), _es_outputs(es, obs))


def test_dqn_cnn_greedy_actions_identical(breakout_cnn_es: ESAlgo) -> None:
    es = breakout_cnn_es
    dqn = _dqn(es, BREAKOUT, policy="CnnPolicy")
    assert es_to_dqn(es, dqn) is None  # no obs normalization for images
    assert isinstance(dqn.q_net.features_extractor, NatureCNN)

    obs = _test_obs(es, BREAKOUT, n_real=100)
    assert obs.dtype == np.uint8 and obs.shape == (N_OBS, 4, 84, 84)
    es_actions, _ = es.predict(obs, deterministic=True)
    dqn_actions, _ = dqn.predict(obs, deterministic=True)
    np.testing.assert_array_equal(dqn_actions, es_actions)
    with th.no_grad():
        q_in = dqn.policy.obs_to_tensor(obs[:100])[0]
        assert th.equal(dqn.q_net_target(q_in), _es_outputs(es, obs[:100]))


@pytest.mark.parametrize(
    ("es_fixture", "env_id", "policy"),
    [
        ("flappy_es", FLAPPY, "MlpPolicy"),
        ("breakout_ram_es", BREAKOUT_RAM, "MlpPolicy"),
        ("breakout_cnn_es", BREAKOUT, "CnnPolicy"),
    ],
    ids=["flappy", "breakout-ram", "breakout-pixels"],
)
def test_dqn_first_evaluation_scores_like_es(
    request: pytest.FixtureRequest, es_fixture: str, env_id: str, policy: str
) -> None:
    es: ESAlgo = request.getfixturevalue(es_fixture)
    dqn = _dqn(es, env_id, policy=policy)
    es_to_dqn(es, dqn)
    _same_first_evaluation(es, dqn, env_id, n_episodes=2 if env_id == BREAKOUT else 3)


# ----------------------------------------------------------------------------- PPO exactness


def test_ppo_mujoco_deterministic_actions_identical(cheetah_es: ESAlgo) -> None:
    es = cheetah_es
    ppo = _ppo(es, CHEETAH)
    critic_before = {
        k: v.clone()
        for k, v in ppo.policy.state_dict().items()
        if k.startswith(("value_net.", "mlp_extractor.value_net."))
    }
    vec_normalize = es_to_ppo(es, ppo, log_std_init=-1.0)

    assert isinstance(vec_normalize, VecNormalize) and ppo.get_env() is vec_normalize
    assert not vec_normalize.training
    assert th.equal(ppo.policy.log_std.detach(), th.full((6,), -1.0))
    for key, value in critic_before.items():  # the critic stays freshly initialised
        assert th.equal(ppo.policy.state_dict()[key], value)

    obs = _test_obs(es, CHEETAH, n_real=400)
    es_actions, _ = es.predict(obs, deterministic=True)
    ppo_actions, _ = ppo.predict(vec_normalize.normalize_obs(obs), deterministic=True)
    assert ppo_actions.shape == (N_OBS, 6)
    np.testing.assert_array_equal(ppo_actions, es_actions)
    assert np.abs(es_actions).max() == 1.0  # some actions hit the bounds: clipping compared too
    with th.no_grad():  # the unclipped Gaussian mean is the ES output
        mean = ppo.policy.get_distribution(
            ppo.policy.obs_to_tensor(vec_normalize.normalize_obs(obs))[0]
        ).distribution.mean
    assert th.equal(mean, _es_outputs(es, obs))


def test_ppo_mujoco_first_evaluation_scores_like_es(cheetah_es: ESAlgo) -> None:
    ppo = _ppo(cheetah_es, CHEETAH)
    es_to_ppo(cheetah_es, ppo)
    _same_first_evaluation(cheetah_es, ppo, CHEETAH, n_episodes=2)


def test_ppo_log_std_defaults_to_the_ppo_setting(cheetah_es: ESAlgo) -> None:
    ppo = _ppo(cheetah_es, CHEETAH, policy_kwargs={"log_std_init": -0.5})
    with th.no_grad():
        ppo.policy.log_std.fill_(3.0)
    es_to_ppo(cheetah_es, ppo)
    assert th.equal(ppo.policy.log_std.detach(), th.full((6,), -0.5))
    with pytest.raises(ConfigError, match="log_std_init"):
        es_to_ppo(cheetah_es, ppo, log_std_init=float("nan"))


def test_ppo_discrete_flappy_and_log_std_rejected_for_discrete(flappy_es: ESAlgo) -> None:
    ppo = _ppo(flappy_es, FLAPPY)
    with pytest.raises(ConfigError, match=r"log_std_init.*Box action spaces"):
        es_to_ppo(flappy_es, ppo, log_std_init=-1.0)
    vec_normalize = es_to_ppo(flappy_es, ppo)
    obs = _test_obs(flappy_es, FLAPPY, n_real=200)
    ppo_actions, _ = ppo.predict(vec_normalize.normalize_obs(obs), deterministic=True)
    np.testing.assert_array_equal(ppo_actions, flappy_es.predict(obs)[0])


@pytest.mark.parametrize("share", [True, False], ids=["shared-extractor", "separate-extractor"])
def test_ppo_cnn_actor_transferred_per_share_features_extractor(breakout_cnn_es: ESAlgo, share: bool) -> None:
    es = breakout_cnn_es
    ppo = _ppo(es, BREAKOUT, policy="CnnPolicy", policy_kwargs={"share_features_extractor": share})
    vf_before = {k: v.clone() for k, v in ppo.policy.vf_features_extractor.state_dict().items()}
    assert es_to_ppo(es, ppo) is None

    obs = _test_obs(es, BREAKOUT, n_real=50, n=300)
    np.testing.assert_array_equal(ppo.predict(obs, deterministic=True)[0], es.predict(obs)[0])
    es_features = es.policy.features_extractor.state_dict()
    pi_features = ppo.policy.pi_features_extractor.state_dict()
    assert all(th.equal(pi_features[k], v) for k, v in es_features.items())
    vf_features = ppo.policy.vf_features_extractor.state_dict()
    if share:  # one extractor: the critic starts from the ES features too
        assert ppo.policy.vf_features_extractor is ppo.policy.pi_features_extractor
    else:  # a separate critic extractor keeps its fresh initialisation
        assert all(th.equal(vf_features[k], v) for k, v in vf_before.items())


# ----------------------------------------------------------------------------- policy kwargs


def test_transfer_policy_kwargs(flappy_es: ESAlgo) -> None:
    dqn_kwargs = transfer_policy_kwargs(flappy_es, "DQN")
    assert dqn_kwargs == {
        "net_arch": [64, 64],
        "activation_fn": nn.Tanh,
        "features_extractor_class": FlattenExtractor,
        "features_extractor_kwargs": {},
        "normalize_images": True,
    }
    ppo_kwargs = transfer_policy_kwargs(flappy_es, "PPO", vf_net_arch=[128])
    assert ppo_kwargs["net_arch"] == {"pi": [64, 64], "vf": [128]}
    assert transfer_policy_kwargs(flappy_es, "PPO")["net_arch"] == {"pi": [64, 64], "vf": [64, 64]}
    with pytest.raises(ConfigError, match="algo"):
        transfer_policy_kwargs(flappy_es, "SAC")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="vf_net_arch"):
        transfer_policy_kwargs(flappy_es, "DQN", vf_net_arch=[64])


def test_transfer_policy_kwargs_cnn(breakout_cnn_es: ESAlgo) -> None:
    kwargs = transfer_policy_kwargs(breakout_cnn_es, "DQN")
    assert kwargs["features_extractor_class"] is NatureCNN and kwargs["net_arch"] == []
    assert transfer_policy_kwargs(breakout_cnn_es, "PPO")["net_arch"] == {"pi": [], "vf": []}


# ----------------------------------------------------------------------------- mismatches

_HINT = '; build the DQN with policy_kwargs=transfer_policy_kwargs(es_model, "DQN")'


@pytest.mark.parametrize(
    ("policy_kwargs", "message"),
    [
        (
            {"net_arch": [64, 32], "activation_fn": nn.Tanh},
            "layer q_net.2 (Linear) has weight shape (32, 64) in DQN but (64, 64) in ES" + _HINT,
        ),
        (
            {"net_arch": [64], "activation_fn": nn.Tanh},
            "layer q_net.2 (Linear) has weight shape (2, 64) in DQN but (64, 64) in ES "
            "(DQN's q_net has 2 Linear layers, ES's 3)" + _HINT,
        ),
        (
            {"net_arch": [64, 64, 64], "activation_fn": nn.Tanh},  # fails at the last layer
            "layer q_net.4 (Linear) has weight shape (64, 64) in DQN but (2, 64) in ES",
        ),
        ({"net_arch": [64, 64]}, "layer q_net.1 is ReLU in DQN but Tanh in ES" + _HINT),
        (
            {"net_arch": [64, 64], "activation_fn": nn.LeakyReLU},
            "layer q_net.1 is LeakyReLU in DQN but Tanh in ES",
        ),
    ],
    ids=["width", "fewer-layers", "more-layers", "activation", "activation-2"],
)
def test_dqn_architecture_mismatch_rejected_nothing_copied(
    flappy_es: ESAlgo, policy_kwargs: dict, message: str
) -> None:
    dqn = DQN("MlpPolicy", _make(FLAPPY), policy_kwargs=policy_kwargs, seed=0, **DQN_SMALL)
    env_before, before = dqn.get_env(), _state(dqn)
    with pytest.raises(TransferError, match=re.escape("cannot transfer ES -> DQN: " + message)):
        es_to_dqn(flappy_es, dqn)
    _assert_unchanged(dqn, before)
    assert dqn.get_env() is env_before  # no VecNormalize attached either


def test_ppo_architecture_mismatch_rejected_nothing_copied(flappy_es: ESAlgo) -> None:
    ppo = PPO(
        "MlpPolicy",
        _make(FLAPPY),
        n_steps=64,
        seed=0,
        policy_kwargs={"net_arch": {"pi": [64], "vf": [64]}, "activation_fn": nn.Tanh},
    )
    before = _state(ppo)
    message = (
        "cannot transfer ES -> PPO: layer mlp_extractor.policy_net.2 (Linear with weight shape "
        "(64, 64), bias shape (64,)) is in ES but not in PPO"
    )
    with pytest.raises(TransferError, match=re.escape(message)):
        es_to_ppo(flappy_es, ppo)
    _assert_unchanged(ppo, before)

    relu = PPO("MlpPolicy", _make(FLAPPY), n_steps=64, seed=0)  # SB3 default: Tanh 64x64 -> ok
    es_to_ppo(flappy_es, relu)
    relu = PPO("MlpPolicy", _make(FLAPPY), n_steps=64, seed=0, policy_kwargs={"activation_fn": nn.ReLU})
    with pytest.raises(TransferError, match=r"mlp_extractor\.policy_net\.1 is ReLU in PPO but Tanh"):
        es_to_ppo(flappy_es, relu)


class _ThreeActions(gym.ActionWrapper):
    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.action_space = spaces.Discrete(3)

    def action(self, action: int) -> int:
        return min(int(action), 1)


def test_space_mismatches_rejected(flappy_es: ESAlgo) -> None:
    kwargs = transfer_policy_kwargs(flappy_es, "DQN")
    other_obs = DQN("MlpPolicy", gym.make("CartPole-v1"), policy_kwargs=kwargs, **DQN_SMALL)
    before = _state(other_obs)
    with pytest.raises(TransferError, match=r"observation space is Box\(shape=\(4,\).*\(8,\)"):
        es_to_dqn(flappy_es, other_obs)
    _assert_unchanged(other_obs, before)

    other_actions = DQN("MlpPolicy", _ThreeActions(_make(FLAPPY)), policy_kwargs=kwargs, **DQN_SMALL)
    with pytest.raises(TransferError, match=r"action space is Discrete\(3\) in DQN but Discrete\(2\)"):
        es_to_dqn(flappy_es, other_actions)


def test_dqn_rejects_continuous_es_and_wrong_model_types(cheetah_es: ESAlgo, flappy_es: ESAlgo) -> None:
    dqn = _dqn(flappy_es, FLAPPY)
    with pytest.raises(TransferError, match="DQN needs a Discrete action space"):
        es_to_dqn(cheetah_es, dqn)
    with pytest.raises(TransferError, match="es_to_ppo needs a stable_baselines3 PPO model"):
        es_to_ppo(flappy_es, dqn)  # type: ignore[arg-type]
    with pytest.raises(TransferError, match="expected an es_bench ESAlgo model"):
        es_to_dqn(dqn, dqn)


def test_cnn_mismatches_rejected(breakout_cnn_es: ESAlgo) -> None:
    mlp = DQN("MlpPolicy", _make(BREAKOUT), seed=0, **DQN_SMALL)
    with pytest.raises(
        TransferError, match="features_extractor is FlattenExtractor in DQN but NatureCNN in ES"
    ):
        es_to_dqn(breakout_cnn_es, mlp)
    kwargs = {**transfer_policy_kwargs(breakout_cnn_es, "DQN"), "normalize_images": False}
    raw = DQN("CnnPolicy", _make(BREAKOUT), seed=0, policy_kwargs=kwargs, **DQN_SMALL)
    with pytest.raises(TransferError, match="normalize_images is False in DQN but True in ES"):
        es_to_dqn(breakout_cnn_es, raw)
    kwargs = {**transfer_policy_kwargs(breakout_cnn_es, "DQN"), "features_extractor_kwargs": {}}
    kwargs["features_extractor_kwargs"] = {"features_dim": 256}
    small = DQN("CnnPolicy", _make(BREAKOUT), seed=0, policy_kwargs=kwargs, **DQN_SMALL)
    before = _state(small)
    with pytest.raises(TransferError, match=r"features_extractor\.features_dim is 256 in DQN but 512"):
        es_to_dqn(breakout_cnn_es, small)
    _assert_unchanged(small, before)


def test_failure_while_copying_rolls_back(flappy_es: ESAlgo, monkeypatch: pytest.MonkeyPatch) -> None:
    dqn = _dqn(flappy_es, FLAPPY)
    before = _state(dqn)

    def boom(*args: object, **kwargs: object) -> None:
        raise RuntimeError("disk on fire")

    monkeypatch.setattr(dqn.q_net_target.q_net, "load_state_dict", boom)  # after q_net was copied
    with pytest.raises(RuntimeError, match="disk on fire"):
        es_to_dqn(flappy_es, dqn)
    _assert_unchanged(dqn, before)
    assert not isinstance(dqn.get_env(), VecNormalize)


# ----------------------------------------------------------------------------- obs normalization


def test_normalization_env_handling() -> None:
    es = ESAlgo("MlpPolicy", FLAPPY, seed=0, backend="serial", normalize_observations=False)
    assert es.obs_rms is None
    with pytest.raises(TransferError, match="does not normalise observations"):
        es_vec_normalize(es, _make(FLAPPY))

    normalized_env = VecNormalize(DummyVecEnv([lambda: _make(FLAPPY)]))
    dqn = DQN("MlpPolicy", normalized_env, policy_kwargs=transfer_policy_kwargs(es, "DQN"), **DQN_SMALL)
    before = _state(dqn)
    with pytest.raises(TransferError, match="VecNormalize with norm_obs=True"):
        es_to_dqn(es, dqn)  # checked after the layers, still before copying
    _assert_unchanged(dqn, before)

    plain = DQN("MlpPolicy", _make(FLAPPY), policy_kwargs=transfer_policy_kwargs(es, "DQN"), **DQN_SMALL)
    env_before = plain.get_env()
    assert es_to_dqn(es, plain) is None and plain.get_env() is env_before


def test_existing_vec_normalize_gets_es_stats_and_keeps_reward_settings(cheetah_es: ESAlgo) -> None:
    venv = VecNormalize(DummyVecEnv([lambda: _make(CHEETAH)]), norm_reward=True, clip_obs=5.0)
    ppo = PPO("MlpPolicy", venv, n_steps=64, policy_kwargs=transfer_policy_kwargs(cheetah_es, "PPO"))
    vec_normalize = es_to_ppo(cheetah_es, ppo, update_obs_stats=True)
    assert vec_normalize is venv and ppo.get_env() is venv
    assert vec_normalize.training and vec_normalize.norm_reward  # reward settings kept
    assert vec_normalize.clip_obs == cheetah_es.clip_obs  # obs settings are the ES ones
    assert vec_normalize.obs_rms.count == cheetah_es.obs_rms.count  # continues from ES counts

    count = cheetah_es.obs_rms.count
    ppo.learn(64)  # statistics update in the PPO's copy only
    assert vec_normalize.obs_rms.count > count and cheetah_es.obs_rms.count == count


def test_explicit_env_and_missing_env(flappy_es: ESAlgo) -> None:
    dqn = _dqn(flappy_es, FLAPPY)
    other = DummyVecEnv([lambda: Monitor(_make(FLAPPY))])
    vec_normalize = es_to_dqn(flappy_es, dqn, env=other, update_obs_stats=True)
    assert dqn.get_env() is vec_normalize and vec_normalize.venv is other
    assert vec_normalize.training

    two = DummyVecEnv([lambda: _make(FLAPPY)] * 2)
    before = _state(dqn)
    with pytest.raises(TransferError, match="env has 2 sub-envs but the DQN was built with 1"):
        es_to_dqn(flappy_es, dqn, env=two)
    _assert_unchanged(dqn, before)

    dqn.env = None  # e.g. DQN.load(path) without an env
    with pytest.raises(TransferError, match=r"has no env; pass env="):
        es_to_dqn(flappy_es, dqn)


# ----------------------------------------------------------------------------- DQN fine-tuning


def test_pretrained_dqn_kwargs(flappy_es: ESAlgo) -> None:
    kwargs = pretrained_dqn_kwargs(flappy_es, buffer_size=1_000)
    assert kwargs["exploration_initial_eps"] == kwargs["exploration_final_eps"] == PRETRAINED_DQN_EPS
    assert kwargs["learning_starts"] == 0 and kwargs["buffer_size"] == 1_000
    assert kwargs["policy_kwargs"] == transfer_policy_kwargs(flappy_es, "DQN")
    assert pretrained_dqn_kwargs(flappy_es, exploration_initial_eps=0.2)["exploration_initial_eps"] == 0.2
    with pytest.raises(ConfigError, match="exploration_eps"):
        pretrained_dqn_kwargs(flappy_es, exploration_eps=1.5)

    dqn = DQN("MlpPolicy", FLAPPY, seed=0, **kwargs)
    es_to_dqn(flappy_es, dqn)
    dqn.learn(total_timesteps=64)
    assert dqn.exploration_rate == PRETRAINED_DQN_EPS  # never the 1.0 of a fresh DQN


def test_prefill_replay_buffer_uses_the_pretrained_policy(flappy_es: ESAlgo) -> None:
    dqn = DQN("MlpPolicy", FLAPPY, seed=0, **pretrained_dqn_kwargs(flappy_es, buffer_size=1_000))
    vec_normalize = es_to_dqn(flappy_es, dqn)
    assert prefill_replay_buffer(dqn, 300, epsilon=0.0) == 300
    buffer = dqn.replay_buffer
    assert buffer.size() == 300 and dqn.num_timesteps == 0
    raw_obs = buffer.observations[:300, 0]
    # raw observations are stored (SB3 normalises when sampling); actions are the ES actions
    assert np.abs(raw_obs - vec_normalize.normalize_obs(raw_obs)).max() > 0
    np.testing.assert_array_equal(buffer.actions[:300, 0, 0], flappy_es.predict(raw_obs)[0])
    assert buffer.dones[:300].sum() >= 1  # episodes ended and were stored as SB3 stores them

    prefill_replay_buffer(dqn, 200, epsilon=1.0, seed=3)  # uniformly random actions
    assert buffer.size() == 500 and len(np.unique(buffer.actions[300:500])) == 2
    dqn.learn(total_timesteps=32)  # learning starts at once on the prefilled buffer
    assert buffer.size() == 532
    with pytest.raises(ConfigError, match="n_steps"):
        prefill_replay_buffer(dqn, 0)
    with pytest.raises(ConfigError, match="epsilon"):
        prefill_replay_buffer(dqn, 10, epsilon=2.0)


def test_transferred_dqn_survives_save_and_load(flappy_es: ESAlgo, tmp_path: Path) -> None:
    """Plain SB3 classes and a VecNormalize: both save and load with SB3's own tools."""
    dqn = _dqn(flappy_es, FLAPPY)
    vec_normalize = es_to_dqn(flappy_es, dqn)
    dqn.save(tmp_path / "dqn.zip")
    vec_normalize.save(str(tmp_path / "vecnormalize.pkl"))
    es_path = tmp_path / "es.zip"
    flappy_es.save(es_path)

    loaded_es = ESAlgo.load(es_path)
    loaded = DQN.load(tmp_path / "dqn.zip")
    loaded_norm = VecNormalize.load(str(tmp_path / "vecnormalize.pkl"), DummyVecEnv([lambda: _make(FLAPPY)]))
    assert not loaded_norm.training
    obs = _test_obs(flappy_es, FLAPPY, n_real=200)
    expected = flappy_es.predict(obs)[0]
    np.testing.assert_array_equal(
        loaded.predict(loaded_norm.normalize_obs(obs), deterministic=True)[0], expected
    )
    np.testing.assert_array_equal(loaded_es.predict(obs)[0], expected)
    fresh = _dqn(loaded_es, FLAPPY)  # a reloaded ES model transfers the same way
    fresh_norm = es_to_dqn(loaded_es, fresh)
    np.testing.assert_array_equal(
        fresh.predict(fresh_norm.normalize_obs(obs), deterministic=True)[0], expected
    )
