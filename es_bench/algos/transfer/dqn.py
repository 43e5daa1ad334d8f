"""The DQN side: copy the ES network into both Q-networks, and fine-tune it from the first step."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces
from stable_baselines3 import DQN
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecNormalize

from es_bench.algos.transfer.checks import (
    check_mode,
    check_normalize_images,
    check_spaces,
    check_target,
    resolve_env,
)
from es_bench.algos.transfer.layers import (
    compare_features_extractor,
    compare_layer_lists,
    copy_layers,
    copy_with_rollback,
    reset_optimizer,
)
from es_bench.algos.transfer.normalization import check_obs_normalization, finish_env
from es_bench.algos.transfer.policy_kwargs import transfer_policy_kwargs
from es_bench.algos.transfer.source import es_parts
from es_bench.errors import bad_value

if TYPE_CHECKING:
    from es_bench.algos.es_algo import ESAlgo

#: Exploration rate :func:`pretrained_dqn_kwargs` uses from the first step on: SB3's default
#: ``exploration_final_eps``, i.e. where a fresh DQN ends its exploration phase.
PRETRAINED_DQN_EPS = 0.05


def es_to_dqn(
    es_model: ESAlgo,
    dqn_model: DQN,
    *,
    env: GymEnv | None = None,
    update_obs_stats: bool = False,
    mode: str = "exact",
) -> VecNormalize | None:
    """Copy the ES network into the DQN: the whole of it (``mode="exact"``) or as the paper did.

    ``mode="exact"`` (default): the ES features extractor goes to ``q_net.features_extractor``
    and the ES MLP (created by SB3's ``create_mlp``, output layer included) to ``q_net.q_net``;
    the target network gets the same weights, so TD targets start from the pretrained network
    too. Afterwards the greedy action ``dqn.predict(obs, deterministic=True)`` equals
    ``es_model.predict(obs, deterministic=True)`` on every observation the DQN sees (the ES
    outputs become the initial Q-values; their scale is whatever ES learned).

    ``mode="paper"``: what the paper's original code did. Only the hidden layers (the features
    extractor and every layer of the MLP before its last Linear layer) go into ``q_net``; the
    output layer keeps the DQN's own fresh initialisation (drawn from the DQN's seed), and
    ``q_net_target`` is not touched: it keeps the fresh network the DQN was built with until
    its first target update (``target_update_interval``). The greedy actions are then not the
    ES actions. Architecture checks are the same as in exact mode.

    In both modes the optimizer's moments are cleared, and if the ES model normalises
    observations, the DQN's env is wrapped in a VecNormalize with a copy of the ES statistics
    (an existing VecNormalize in that env gets them instead) and set with ``dqn.set_env``;
    observations the DQN sees are then normalised exactly as ES normalised them (so compare
    ``dqn.predict(vec_normalize.normalize_obs(raw_obs))`` with ``es_model.predict(raw_obs)``).
    Wrap evaluation envs with :func:`es_vec_normalize`.

    Args:
        es_model: The ESAlgo model to copy from (Discrete action space).
        dqn_model: A DQN built with ``policy_kwargs=transfer_policy_kwargs(es_model, "DQN")``
            on the ES model's env.
        env: The env the DQN will train on; default: ``dqn_model.get_env()``. Needed only when
            the ES model normalises observations.
        update_obs_stats: Whether the VecNormalize keeps updating the statistics during DQN
            training (starting from the ES counts). ``False`` freezes them at the ES values.
        mode: ``"exact"`` (whole network into ``q_net`` and ``q_net_target``) or ``"paper"``
            (hidden layers into ``q_net`` only, fresh output layer, target net not synced).

    Returns:
        The VecNormalize carrying the ES statistics, or None if the ES model does not normalise
        observations.

    Raises:
        ConfigError: ``mode`` is not ``"exact"`` or ``"paper"``.
        TransferError: Architecture, activation, observation/action space or env mismatch; the
            message names the first mismatching layer with both shapes. Nothing is copied then.
    """
    check_mode(mode)
    check_target("DQN", dqn_model, DQN, "es_to_dqn")
    es = es_parts(es_model)
    check_spaces("DQN", dqn_model, es)
    q_nets = (dqn_model.q_net, dqn_model.q_net_target)
    for q_net in q_nets:
        check_normalize_images("DQN", q_net.normalize_images, es)
        compare_features_extractor(
            "DQN", "features_extractor", q_net.features_extractor, es.features_extractor
        )
        compare_layer_lists(
            "DQN",
            "q_net",
            [(f"q_net.{n}", m) for n, m in q_net.q_net.named_children()],
            list(es.net),
        )
    venv = resolve_env("DQN", dqn_model, env)
    check_obs_normalization("DQN", es, venv)

    features_state = es.features_extractor.state_dict()
    net_state = es.net.state_dict()
    es_hidden = list(es.net)[:-1]

    def copy_all() -> None:
        for q_net in q_nets:
            q_net.features_extractor.load_state_dict(features_state)
            q_net.q_net.load_state_dict(net_state)

    def copy_hidden() -> None:
        q_net = dqn_model.q_net
        q_net.features_extractor.load_state_dict(features_state)
        copy_layers(list(q_net.q_net)[: len(es_hidden)], es_hidden)

    copy_with_rollback(dqn_model.policy, copy_all if mode == "exact" else copy_hidden)
    reset_optimizer(dqn_model.policy.optimizer)
    return finish_env(dqn_model, es, venv, update_obs_stats)


def fine_tune_dqn_defaults(exploration_eps: float = PRETRAINED_DQN_EPS) -> dict[str, Any]:
    """The DQN arguments :func:`pretrained_dqn_kwargs` sets besides ``policy_kwargs``.

    A constant epsilon ``exploration_eps`` (``exploration_initial_eps`` and
    ``exploration_final_eps``) and ``learning_starts=0``, so the pretrained policy drives the
    collected data from the first step.

    Args:
        exploration_eps: The constant exploration rate, in [0, 1].

    Returns:
        A new dict of DQN constructor arguments.

    Raises:
        ConfigError: ``exploration_eps`` is outside [0, 1].
    """
    if not 0.0 <= exploration_eps <= 1.0:
        raise bad_value("exploration_eps", exploration_eps, "use a probability in [0, 1]")
    return {
        "exploration_initial_eps": exploration_eps,
        "exploration_final_eps": exploration_eps,
        "learning_starts": 0,
    }


def pretrained_dqn_kwargs(
    es_model: ESAlgo, *, exploration_eps: float = PRETRAINED_DQN_EPS, **dqn_kwargs: Any
) -> dict[str, Any]:
    """DQN constructor arguments for fine-tuning a transferred ES policy.

    A fresh SB3 DQN ignores its network at first: uniformly random actions for
    ``learning_starts`` steps, then epsilon-greedy from ``exploration_initial_eps=1.0``. For a
    pretrained network that throws the pretraining away in the collected data. These kwargs
    instead act epsilon-greedily with a small constant ``exploration_eps`` from the first step
    (default 0.05, SB3's final epsilon: the pretrained policy is treated as already past the
    exploration phase) and set ``learning_starts=0``; fill the warm-up data with the pretrained
    policy via :func:`prefill_replay_buffer` before ``learn``. ``policy_kwargs`` come from
    :func:`transfer_policy_kwargs`. The network still gets standard Q-learning updates: the ES
    outputs are not Q-values, so a lower ``learning_rate`` than usual keeps the early updates
    from moving the greedy policy quickly.

    Args:
        es_model: The ESAlgo model that will be transferred.
        exploration_eps: Constant epsilon (``exploration_initial_eps`` and
            ``exploration_final_eps``); pass your own schedule keys in ``dqn_kwargs`` to
            override either.
        **dqn_kwargs: Any other DQN arguments; they override the defaults above.

    Returns:
        Keyword arguments for ``DQN(policy, env, **kwargs)``.

    Raises:
        ConfigError: ``exploration_eps`` is outside [0, 1].
    """
    kwargs: dict[str, Any] = {
        **fine_tune_dqn_defaults(exploration_eps),
        "policy_kwargs": transfer_policy_kwargs(es_model, "DQN"),
    }
    kwargs.update(dqn_kwargs)
    return kwargs


def prefill_replay_buffer(
    dqn_model: DQN,
    n_steps: int,
    *,
    epsilon: float | None = None,
    seed: int | None = None,
) -> int:
    """Fill a DQN's replay buffer with transitions of its own (pretrained) epsilon-greedy policy.

    This replaces SB3's random ``learning_starts`` warm-up: call it after :func:`es_to_dqn` and
    before ``learn`` (with ``learning_starts=0``, see :func:`pretrained_dqn_kwargs`). Actions are
    the greedy DQN actions (the ES actions right after a transfer), replaced by a uniformly random
    action with probability ``epsilon``; transitions are stored exactly as SB3's own rollouts
    store them (raw observations under VecNormalize, terminal observations, timeouts). No
    gradient step is taken and ``dqn_model.num_timesteps`` is not advanced: the returned env
    steps are warm-up cost to charge to the run's budget. ``learn()`` keeps the buffer; with
    ``reset_num_timesteps=False`` it also continues the current episodes.

    Args:
        dqn_model: A DQN with an env (after :func:`es_to_dqn`).
        n_steps: Number of transitions to add (rounded up to a multiple of the number of envs).
        epsilon: Probability of a random action. Default: ``dqn_model.exploration_initial_eps``.
        seed: Seed of the epsilon coin flips and random actions (default: the DQN's seed).

    Returns:
        The number of env steps taken (= transitions added).

    Raises:
        ConfigError: Bad ``n_steps`` or ``epsilon``, or the DQN has no env.
    """
    if isinstance(n_steps, bool) or not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise bad_value("n_steps", n_steps, "use an integer >= 1")
    eps = float(dqn_model.exploration_initial_eps if epsilon is None else epsilon)
    if not 0.0 <= eps <= 1.0:
        raise bad_value("epsilon", epsilon, "use a probability in [0, 1]")
    venv = dqn_model.get_env()
    if venv is None:
        raise bad_value("dqn_model", "a DQN without env", "build the DQN with an env or call set_env")
    assert dqn_model.replay_buffer is not None
    rng = np.random.default_rng(dqn_model.seed if seed is None else seed)
    action_space = dqn_model.action_space
    assert isinstance(action_space, spaces.Discrete)
    vec_normalize = dqn_model._vec_normalize_env
    if dqn_model._last_obs is None:
        dqn_model._last_obs = venv.reset()  # type: ignore[assignment]
        if vec_normalize is not None:
            dqn_model._last_original_obs = vec_normalize.get_original_obs()
    n_envs = venv.num_envs
    n_iters = -(-int(n_steps) // n_envs)
    for _ in range(n_iters):
        actions, _ = dqn_model.policy.predict(dqn_model._last_obs, deterministic=True)  # type: ignore[arg-type]
        actions = np.asarray(actions).reshape(n_envs)
        explore = rng.random(n_envs) < eps
        if explore.any():
            random_actions = rng.integers(0, int(action_space.n), size=n_envs) + int(action_space.start)
            actions = np.where(explore, random_actions, actions)
        new_obs, rewards, dones, infos = venv.step(actions)
        dqn_model._store_transition(dqn_model.replay_buffer, actions, new_obs, rewards, dones, infos)
    return n_iters * n_envs


__all__ = [
    "PRETRAINED_DQN_EPS",
    "es_to_dqn",
    "fine_tune_dqn_defaults",
    "prefill_replay_buffer",
    "pretrained_dqn_kwargs",
]
