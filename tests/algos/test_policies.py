import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.torch_layers import FlattenExtractor, NatureCNN
from torch import nn

from es_bench.algos.policies import CnnPolicy, MlpPolicy
from es_bench.errors import ConfigError

FLAPPY_OBS = spaces.Box(-1.0, 1.0, (8,), np.float32)


def linears(seq: nn.Sequential) -> list[tuple[int, int]]:
    return [(m.in_features, m.out_features) for m in seq if isinstance(m, nn.Linear)]


def test_default_mlp_is_the_paper_flappy_net():
    pol = MlpPolicy(FLAPPY_OBS, spaces.Discrete(2))
    assert isinstance(pol.features_extractor, FlattenExtractor)
    assert [type(m) for m in pol.net] == [nn.Linear, nn.Tanh, nn.Linear, nn.Tanh, nn.Linear]
    assert linears(pol.net) == [(8, 64), (64, 64), (64, 2)]


@pytest.mark.parametrize(
    "obs_space, act_space, kwargs, layers",
    [
        (spaces.Box(0, 1, (128,), np.float32), spaces.Discrete(4), {"net_arch": [256, 256]},
         [(128, 256), (256, 256), (256, 4)]),
        (spaces.Box(-np.inf, np.inf, (17,), np.float64), spaces.Box(-1, 1, (6,), np.float32),
         {"net_arch": [32] * 4}, [(17, 32), (32, 32), (32, 32), (32, 32), (32, 6)]),
    ],
)
def test_paper_architectures_are_expressible(obs_space, act_space, kwargs, layers):
    pol = MlpPolicy(obs_space, act_space, **kwargs)
    assert linears(pol.net) == layers


def test_cnn_policy_is_nature_cnn_with_image_scaling():
    pol = CnnPolicy(spaces.Box(0, 255, (4, 84, 84), np.uint8), spaces.Discrete(4))
    assert isinstance(pol.features_extractor, NatureCNN)
    assert pol.features_extractor.features_dim == 512
    assert linears(pol.net) == [(512, 4)]
    assert pol.normalize_images
    obs = np.full((1, 4, 84, 84), 255, np.uint8)
    with th.no_grad():
        a = pol(th.as_tensor(obs))
        b = pol.net(pol.features_extractor(th.ones(1, 4, 84, 84)))
    th.testing.assert_close(a, b)


def test_state_dict_loads_one_to_one_into_dqn_q_net():
    env = gym.make("FlappyBird-v0")
    dqn = DQN("MlpPolicy", env, policy_kwargs={"net_arch": [64, 64], "activation_fn": nn.Tanh})
    pol = MlpPolicy(env.observation_space, env.action_space)
    dqn.q_net.q_net.load_state_dict(pol.net.state_dict())
    obs = np.random.default_rng(0).uniform(-1, 1, (32, 8)).astype(np.float32)
    with th.no_grad():
        q = dqn.q_net(th.as_tensor(obs))
        out = pol(th.as_tensor(obs))
    th.testing.assert_close(q, out, rtol=0, atol=0)


def test_layout_maps_onto_ppo_actor():
    env = gym.make("Pendulum-v1")
    ppo = PPO("MlpPolicy", env, policy_kwargs={"net_arch": [32, 32], "activation_fn": nn.Tanh})
    pol = MlpPolicy(env.observation_space, env.action_space, net_arch=[32, 32])
    es_linears = [m for m in pol.net if isinstance(m, nn.Linear)]
    ppo_hidden = [m for m in ppo.policy.mlp_extractor.policy_net if isinstance(m, nn.Linear)]
    pairs = [*zip(es_linears[:-1], ppo_hidden, strict=True), (es_linears[-1], ppo.policy.action_net)]
    for src, dst in pairs:
        assert src.weight.shape == dst.weight.shape and src.bias.shape == dst.bias.shape


def test_predict_argmax_and_box_clipping():
    pol = MlpPolicy(FLAPPY_OBS, spaces.Discrete(2))
    obs = np.random.default_rng(1).uniform(-1, 1, (10, 8)).astype(np.float32)
    actions, _ = pol.predict(obs)
    with th.no_grad():
        expected = pol(th.as_tensor(obs)).argmax(1).numpy()
    np.testing.assert_array_equal(actions, expected)

    box = spaces.Box(-0.5, 0.5, (2, 3), np.float32)
    pol = MlpPolicy(FLAPPY_OBS, box, net_arch=[8])
    with th.no_grad():
        pol.net[-1].bias.fill_(3.0)  # push the mean far out of bounds
    actions, _ = pol.predict(obs)
    assert actions.shape == (10, 2, 3)
    assert np.all(actions == 0.5)


def test_flat_parameter_order_is_parameters_to_vector():
    pol = MlpPolicy(FLAPPY_OBS, spaces.Discrete(2))
    vec = pol.get_flat_params()
    expected = nn.utils.parameters_to_vector(pol.parameters()).detach().numpy()
    np.testing.assert_array_equal(vec, expected)
    assert vec.dtype == np.float32 and vec.size == pol.num_params == 8 * 64 + 64 + 64 * 64 + 64 + 64 * 2 + 2
    # first block is the first layer's weight, row-major (out x in)
    np.testing.assert_array_equal(vec[: 64 * 8], pol.net[0].weight.detach().numpy().ravel())
    pol.set_flat_params(np.arange(vec.size, dtype=np.float32))
    np.testing.assert_array_equal(pol.get_flat_params(), np.arange(vec.size, dtype=np.float32))
    with pytest.raises(ConfigError, match="use length"):
        pol.set_flat_params(np.zeros(3))


@pytest.mark.parametrize(
    "obs_space, act_space, match",
    [
        (FLAPPY_OBS, spaces.MultiDiscrete([2, 2]), "Discrete and Box action spaces only"),
        (spaces.Discrete(3), spaces.Discrete(2), "Box observations only"),
        (FLAPPY_OBS, spaces.Box(-np.inf, np.inf, (2,)), "finite bounds"),
    ],
)
def test_unsupported_spaces_raise_config_error(obs_space, act_space, match):
    with pytest.raises(ConfigError, match=match):
        MlpPolicy(obs_space, act_space)


def test_bad_policy_kwargs():
    with pytest.raises(ConfigError, match="invalid net_arch"):
        MlpPolicy(FLAPPY_OBS, spaces.Discrete(2), net_arch=[64, 0])
    with pytest.raises(ConfigError, match="invalid activation_fn"):
        MlpPolicy(FLAPPY_OBS, spaces.Discrete(2), activation_fn=th.tanh)
