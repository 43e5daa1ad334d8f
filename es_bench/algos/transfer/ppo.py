"""The PPO side: copy the ES network into PPO's actor; the critic keeps its fresh initialisation."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecNormalize
from torch import nn

from es_bench.algos.transfer.checks import (
    check_mode,
    check_normalize_images,
    check_spaces,
    check_target,
    fail,
    resolve_env,
)
from es_bench.algos.transfer.layers import (
    compare_features_extractor,
    compare_layer,
    compare_layer_lists,
    copy_with_rollback,
    reset_optimizer,
)
from es_bench.algos.transfer.normalization import check_obs_normalization, finish_env
from es_bench.algos.transfer.source import es_parts
from es_bench.errors import bad_value

if TYPE_CHECKING:
    from es_bench.algos.es_algo import ESAlgo


def es_to_ppo(
    es_model: ESAlgo,
    ppo_model: PPO,
    *,
    log_std_init: float | None = None,
    env: GymEnv | None = None,
    update_obs_stats: bool = False,
    mode: str = "exact",
) -> VecNormalize | None:
    """Copy the ES network into PPO's actor; the critic stays freshly initialised.

    Mapping: the ES features extractor goes to ``policy.pi_features_extractor``; the hidden
    Linear layers and activations of the ES MLP to ``mlp_extractor.policy_net``; its last Linear
    layer to ``action_net``. With ``share_features_extractor=True`` (SB3's default) the actor
    and critic share one extractor, so for CNN policies the critic starts from the ES features
    too (its ``mlp_extractor.value_net`` and ``value_net`` stay fresh); with
    ``share_features_extractor=False`` the critic's ``vf_features_extractor`` stays fresh. For
    MLP policies the extractor is a parameter-free ``FlattenExtractor`` either way.

    Afterwards the deterministic action ``ppo.predict(obs, deterministic=True)`` equals
    ``es_model.predict(obs, deterministic=True)``: the Gaussian mean is the ES output (both
    clipped to the action bounds), or for Discrete actions the logits are the ES outputs (argmax
    equal; the stochastic policy is their softmax, at whatever scale ES learned). ES has no
    action noise, so the Gaussian's ``log_std`` is set to ``log_std_init``. Observation
    normalisation is carried as in :func:`es_to_dqn`; PPO reads it from the VecNormalize of its
    env. The optimizer's moments are cleared.

    ``mode="paper"`` is what the paper's original code did for PPO: the same copy (the whole
    actor, hidden layers and action head, and the observation statistics; the critic fresh), but
    the PPO actor may use another activation function than the ES network (the paper's code
    trained ES with one activation and built PPO's actor with another): activation layers at the
    same positions match whatever their type, Linear layers must still match in shape. With the
    same activation it is the exact transfer; with another, the PPO actions differ from the ES
    actions. (The original code did not leave PPO's action head fresh, so neither does this.)

    Args:
        es_model: The ESAlgo model to copy from (Discrete or Box action space).
        ppo_model: A PPO built with ``policy_kwargs=transfer_policy_kwargs(es_model, "PPO")``
            on the ES model's env (``use_sde`` with ``squash_output=True`` is not exact and is
            rejected).
        log_std_init: Box actions only: the value every entry of ``policy.log_std`` is set to
            (the initial exploration std is ``exp(log_std_init)``). Default: the PPO policy's
            own ``log_std_init`` (SB3 default 0.0, std 1.0). Values around -1 keep the first
            PPO rollouts closer to the ES policy.
        env: The env PPO will train on; default: ``ppo_model.get_env()``. Needed only when the
            ES model normalises observations.
        update_obs_stats: Whether the VecNormalize keeps updating the statistics during PPO
            training (starting from the ES counts, as PPO with VecNormalize usually does).
            ``False`` (default) freezes them at the ES values so the transferred function stays
            exactly the ES function.
        mode: ``"exact"`` (activations must match: the same function) or ``"paper"`` (the actor's
            activation may differ from the ES one, as in the paper's code).

    Returns:
        The VecNormalize carrying the ES statistics, or None if the ES model does not normalise
        observations.

    Raises:
        TransferError: Architecture, activation, observation/action space or env mismatch; the
            message names the first mismatching layer with both shapes. Nothing is copied then.
        ConfigError: ``log_std_init`` is not finite or is given for a Discrete action space, or
            ``mode`` is not ``"exact"`` or ``"paper"``.
    """
    check_mode(mode)
    check_target("PPO", ppo_model, PPO, "es_to_ppo")
    es = es_parts(es_model)
    policy = ppo_model.policy
    check_spaces("PPO", ppo_model, es)
    if isinstance(es.action_space, spaces.Box):
        if log_std_init is None:
            log_std_init = float(policy.log_std_init)
        if not math.isfinite(log_std_init):
            raise bad_value("log_std_init", log_std_init, "use a finite float such as 0.0 or -1.0")
        if policy.dist_kwargs and policy.dist_kwargs.get("squash_output"):
            raise fail(
                "PPO",
                "the PPO squashes its actions with tanh (use_sde=True, squash_output=True) but ES "
                "clips them, so the actions would differ",
                "build the PPO with squash_output=False",
            )
    elif log_std_init is not None:
        raise bad_value("log_std_init", log_std_init, "it only applies to Box action spaces; leave it out")
    check_normalize_images("PPO", policy.normalize_images, es)
    compare_features_extractor(
        "PPO", "pi_features_extractor", policy.pi_features_extractor, es.features_extractor
    )
    es_layers = list(es.net)
    policy_net = policy.mlp_extractor.policy_net
    compare_layer_lists(
        "PPO",
        "mlp_extractor.policy_net",
        [(f"mlp_extractor.policy_net.{n}", m) for n, m in policy_net.named_children()],
        es_layers[:-1],
        activations_may_differ=mode == "paper",
    )
    compare_layer("PPO", "action_net", policy.action_net, es_layers[-1])
    venv = resolve_env("PPO", ppo_model, env)
    check_obs_normalization("PPO", es, venv)

    features_state = es.features_extractor.state_dict()
    hidden_state = nn.Sequential(*es_layers[:-1]).state_dict()
    head_state = es_layers[-1].state_dict()

    def copy_all() -> None:
        policy.pi_features_extractor.load_state_dict(features_state)
        policy.mlp_extractor.policy_net.load_state_dict(hidden_state)
        policy.action_net.load_state_dict(head_state)
        if log_std_init is not None and isinstance(getattr(policy, "log_std", None), th.Tensor):
            policy.log_std.fill_(log_std_init)

    copy_with_rollback(policy, copy_all)
    reset_optimizer(policy.optimizer)
    return finish_env(ppo_model, es, venv, update_obs_stats)


__all__ = ["es_to_ppo"]
