"""``mode="paper"`` of the ES -> DQN/PPO transfer: what the paper's original code copied.

DQN: the hidden layers go into ``q_net``; the output layer keeps the DQN's own initialisation
(from its seed) and ``q_net_target`` is not synced. PPO: the actor is copied whole (as the
original code did), but its activation may differ from the ES one. The protocol key
``pretrain.transfer.mode`` reaches these functions and is checked by ``es-bench validate``.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import DQN, PPO
from support.protocol_helpers import ES_BASE, write
from torch import nn

import es_bench  # noqa: F401  (registers the envs)
from es_bench.algos import ESAlgo
from es_bench.algos.transfer import (
    TRANSFER_MODES,
    es_to_dqn,
    es_to_ppo,
    fine_tune_dqn_defaults,
    pretrained_dqn_kwargs,
    transfer_policy_kwargs,
)
from es_bench.cli import main
from es_bench.errors import ConfigError, TransferError

FLAPPY = "FlappyBird-v0"
BREAKOUT = "es_bench/Breakout-v0"


def _random_obs(env_id: str, n: int, seed: int) -> np.ndarray:
    env = gym.make(env_id)
    env.action_space.seed(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    while len(out) < n:
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            obs, _ = env.reset()
        out.append(obs)
    env.close()
    return np.stack(out)


def _es(env_id: str = FLAPPY, policy: str = "MlpPolicy", seed: int = 3) -> ESAlgo:
    """An ES model with its own seed (so its weights differ from any DQN's) and real obs statistics."""
    kwargs = {"net_arch": [64, 64], "activation_fn": nn.Tanh} if policy == "MlpPolicy" else {}
    es = ESAlgo(policy, gym.make(env_id), seed=seed, backend="serial", policy_kwargs=kwargs)
    if es.obs_rms is not None:
        es.obs_rms.update(_random_obs(env_id, 200, seed).astype(np.float64))
    return es


@pytest.fixture(scope="module")
def flappy_es() -> ESAlgo:
    return _es()


def _dqn(es: ESAlgo, env_id: str = FLAPPY, policy: str = "MlpPolicy", seed: int = 0) -> DQN:
    return DQN(
        policy,
        gym.make(env_id),
        seed=seed,
        buffer_size=1_000,
        learning_starts=0,
        policy_kwargs=transfer_policy_kwargs(es, "DQN"),
    )


def _ppo(es: ESAlgo, seed: int = 0, **policy_kwargs: object) -> PPO:
    kwargs = {**transfer_policy_kwargs(es, "PPO"), **policy_kwargs}
    return PPO("MlpPolicy", gym.make(FLAPPY), seed=seed, n_steps=64, batch_size=32, policy_kwargs=kwargs)


def _state(module: nn.Module) -> dict[str, th.Tensor]:
    return {k: v.detach().clone() for k, v in module.state_dict().items()}


def _equal(a: dict[str, th.Tensor], b: dict[str, th.Tensor]) -> bool:
    return a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)


def _linears(module: nn.Module) -> list[nn.Linear]:
    return [m for m in module.modules() if isinstance(m, nn.Linear)]


# ------------------------------------------------------------------------------------------ DQN


def test_dqn_paper_mode_copies_hidden_layers_only_and_leaves_the_target(flappy_es: ESAlgo) -> None:
    fresh = _dqn(flappy_es)  # the same DQN (same seed), never transferred
    dqn = _dqn(flappy_es)
    es_layers = _linears(flappy_es.policy.net)

    vec_normalize = es_to_dqn(flappy_es, dqn, mode="paper")

    q_layers = _linears(dqn.q_net.q_net)
    assert len(q_layers) == len(es_layers) == 3
    for q_layer, es_layer in zip(q_layers[:-1], es_layers[:-1], strict=True):  # hidden: the ES ones
        assert _equal(_state(q_layer), _state(es_layer))
    head, fresh_head = q_layers[-1], _linears(fresh.q_net.q_net)[-1]
    assert _equal(_state(head), _state(fresh_head))  # the DQN's own init, from its seed
    assert not th.equal(head.weight, es_layers[-1].weight)
    # target net not synced: still the fresh network the DQN was built with
    assert _equal(_state(dqn.q_net_target), _state(fresh.q_net_target))
    assert not th.equal(_linears(dqn.q_net_target)[0].weight, es_layers[0].weight)
    # the observation statistics travel as in exact mode
    assert vec_normalize is not None and not vec_normalize.training
    np.testing.assert_array_equal(vec_normalize.obs_rms.mean, flappy_es.obs_rms.mean)
    np.testing.assert_array_equal(vec_normalize.obs_rms.var, flappy_es.obs_rms.var)


def test_dqn_exact_mode_syncs_the_target_and_copies_the_head(flappy_es: ESAlgo) -> None:
    dqn = _dqn(flappy_es)
    es_to_dqn(flappy_es, dqn)  # mode="exact" is the default
    assert _equal(_state(dqn.q_net_target), _state(dqn.q_net))
    assert _equal(_state(dqn.q_net.q_net), _state(flappy_es.policy.net))


def test_dqn_paper_mode_is_deterministic(flappy_es: ESAlgo) -> None:
    states = []
    for _ in range(2):
        dqn = _dqn(flappy_es, seed=5)
        es_to_dqn(flappy_es, dqn, mode="paper")
        states.append(_state(dqn.policy))
    assert _equal(*states)
    other_seed = _dqn(flappy_es, seed=6)
    es_to_dqn(flappy_es, other_seed, mode="paper")
    head = "q_net.q_net.4.weight"
    assert not th.equal(states[0][head], other_seed.policy.state_dict()[head])  # head from the seed


def test_dqn_paper_mode_cnn_copies_the_nature_cnn() -> None:
    pytest.importorskip("ale_py")
    es = _es(BREAKOUT, "CnnPolicy")
    fresh, dqn = _dqn(es, BREAKOUT, "CnnPolicy"), _dqn(es, BREAKOUT, "CnnPolicy")
    assert es_to_dqn(es, dqn, mode="paper") is None  # images: no obs statistics
    assert _equal(_state(dqn.q_net.features_extractor), _state(es.policy.features_extractor))
    assert _equal(_state(dqn.q_net.q_net), _state(fresh.q_net.q_net))  # NatureCNN + head only
    assert _equal(_state(dqn.q_net_target), _state(fresh.q_net_target))


@pytest.mark.parametrize("func", [es_to_dqn, es_to_ppo], ids=["dqn", "ppo"])
def test_bad_mode_is_a_config_error_and_copies_nothing(flappy_es: ESAlgo, func) -> None:
    model = _dqn(flappy_es) if func is es_to_dqn else _ppo(flappy_es)
    before = _state(model.policy)
    with pytest.raises(ConfigError) as info:
        func(flappy_es, model, mode="hidden")
    assert str(info.value) == "invalid mode: got 'hidden'; use one of 'exact', 'paper'"
    assert _equal(_state(model.policy), before)
    assert TRANSFER_MODES == ("exact", "paper")


def test_fine_tune_dqn_defaults_are_what_pretrained_dqn_kwargs_sets(flappy_es: ESAlgo) -> None:
    assert fine_tune_dqn_defaults() == {
        "exploration_initial_eps": 0.05,
        "exploration_final_eps": 0.05,
        "learning_starts": 0,
    }
    kwargs = pretrained_dqn_kwargs(flappy_es, exploration_eps=0.2, gamma=0.9)
    assert kwargs == {
        **fine_tune_dqn_defaults(0.2),
        "policy_kwargs": transfer_policy_kwargs(flappy_es, "DQN"),
        "gamma": 0.9,
    }
    with pytest.raises(ConfigError, match=r"invalid exploration_eps: got 1\.5"):
        fine_tune_dqn_defaults(1.5)


# ------------------------------------------------------------------------------------------ PPO


def test_ppo_paper_mode_takes_the_actor_with_another_activation(flappy_es: ESAlgo) -> None:
    fresh = _ppo(flappy_es, activation_fn=nn.ReLU)
    ppo = _ppo(flappy_es, activation_fn=nn.ReLU)  # ES trained with Tanh
    with pytest.raises(TransferError, match="is ReLU in PPO but Tanh in ES"):
        es_to_ppo(flappy_es, ppo)
    es_to_ppo(flappy_es, ppo, mode="paper")
    policy, es_layers = ppo.policy, _linears(flappy_es.policy.net)
    actor = [*_linears(policy.mlp_extractor.policy_net), policy.action_net]
    for layer, es_layer in zip(actor, es_layers, strict=True):  # the whole actor, head included
        assert _equal(_state(layer), _state(es_layer))
    activations = [m for m in policy.mlp_extractor.policy_net if not isinstance(m, nn.Linear)]
    assert len(activations) == 2 and all(isinstance(m, nn.ReLU) for m in activations)
    for name in ("value_net", "mlp_extractor.value_net"):  # the critic stays fresh
        assert _equal(_state(policy.get_submodule(name)), _state(fresh.policy.get_submodule(name)))


def test_ppo_paper_mode_with_the_same_activation_is_the_exact_transfer(flappy_es: ESAlgo) -> None:
    exact, paper = _ppo(flappy_es), _ppo(flappy_es)
    es_to_ppo(flappy_es, exact)
    es_to_ppo(flappy_es, paper, mode="paper")
    assert _equal(_state(exact.policy), _state(paper.policy))


def test_ppo_paper_mode_still_checks_layer_shapes(flappy_es: ESAlgo) -> None:
    ppo = _ppo(flappy_es, net_arch={"pi": [64, 32], "vf": [64, 64]})
    before = _state(ppo.policy)
    with pytest.raises(TransferError, match=r"mlp_extractor\.policy_net\.2 \(Linear\) has weight shape"):
        es_to_ppo(flappy_es, ppo, mode="paper")
    assert _equal(_state(ppo.policy), before)


# ------------------------------------------------------------------------------------ protocols

_ES_DQN = "    pretrain: {from: es, timesteps: 1000}\n"


def test_protocol_transfer_mode_paper_validates(tmp_path, capsys) -> None:
    text = ES_BASE.replace(_ES_DQN, "    pretrain: {from: es, timesteps: 1000, transfer: {mode: paper}}\n")
    assert main(["validate", str(write(tmp_path, text))]) == 0
    assert "es_dqn: DQN, pretrained from es" in capsys.readouterr().out


def test_protocol_bad_transfer_mode_names_the_field(tmp_path, capsys) -> None:
    text = ES_BASE.replace(_ES_DQN, "    pretrain: {from: es, timesteps: 1000, transfer: {mode: papr}}\n")
    path = write(tmp_path, text)
    assert main(["validate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    assert err.startswith(f"es-bench: error: {path}:")
    field = "algorithms.es_dqn.pretrain.transfer.mode"
    assert f"{field}: unknown transfer mode 'papr'; use one of 'exact', 'paper'" in err
