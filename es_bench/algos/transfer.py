"""Exact weight transfer from an :class:`~es_bench.algos.ESAlgo` policy into SB3 DQN and PPO.

The paper's own code copied only the hidden layers (leaving a random output head), never synced
DQN's target network and gave PPO's actor a different activation than ES trained with. Here the
transfer is a copy of the *whole* function the ES policy computes, so a freshly transferred model
acts exactly like the ES policy:

* :func:`es_to_dqn` copies the ES features extractor and MLP into ``dqn.q_net`` **and**
  ``dqn.q_net_target``; the greedy DQN action (argmax of the Q-values) is the ES action.
* :func:`es_to_ppo` copies them into PPO's actor (``pi_features_extractor``,
  ``mlp_extractor.policy_net`` and ``action_net``) and sets ``log_std``; the critic
  (``mlp_extractor.value_net``, ``value_net`` and a separate ``vf_features_extractor``) keeps its
  fresh initialisation; the deterministic PPO action is the ES action.
* :func:`transfer_policy_kwargs` returns the ``policy_kwargs`` that build a DQN or PPO with the
  ES architecture, so nobody hand-matches layer sizes.

Observation normalisation. ES keeps running observation statistics (``es_model.obs_rms``) and
feeds ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` to its network. DQN and
PPO get the very same transform from an SB3 :class:`~stable_baselines3.common.vec_env.VecNormalize`
wrapped around their training env, with the ES statistics, ``epsilon`` and ``clip_obs``
(:func:`es_vec_normalize`). This is exact, clipping included (folding the affine map into the
first Linear layer would not be), it is the mechanism SB3 users already save and load
(``VecNormalize.save``), and SB3's replay buffer stores raw observations and normalises them
when sampling, so DQN stays consistent even when the statistics keep updating. The statistics are
frozen by default (``update_obs_stats=False``), which keeps the transferred function fixed;
``update_obs_stats=True`` lets them continue from the ES counts. Evaluation envs must be wrapped
the same way: ``es_vec_normalize(es_model, eval_env)`` (frozen), or SB3's
``sync_envs_normalization`` when the statistics are updating (``EvalCallback`` does this itself).

Fine-tuning DQN. A fresh SB3 DQN acts uniformly at random for ``learning_starts`` steps and then
with ``exploration_initial_eps=1.0``, so a pretrained policy would not drive a single action early
on. :func:`pretrained_dqn_kwargs` gives constructor arguments with a small constant epsilon and
``learning_starts=0``; :func:`prefill_replay_buffer` fills the replay buffer with transitions of
the pretrained (epsilon-greedy) policy instead of SB3's random warm-up. See
``docs/pretraining.md``.

Every check runs before anything is copied: a mismatch raises
:class:`~es_bench.errors.TransferError` naming the first mismatching layer with both shapes, and
the target model (and its env) are left untouched.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import DQN, PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_normalize
from torch import nn

from es_bench.errors import TransferError, bad_value

if TYPE_CHECKING:
    from es_bench.algos.es_algo import ESAlgo

__all__ = [
    "PRETRAINED_DQN_EPS",
    "es_to_dqn",
    "es_to_ppo",
    "es_vec_normalize",
    "prefill_replay_buffer",
    "pretrained_dqn_kwargs",
    "transfer_policy_kwargs",
]

AlgoName = Literal["DQN", "PPO"]
_ALGOS: tuple[str, ...] = ("DQN", "PPO")

#: Exploration rate :func:`pretrained_dqn_kwargs` uses from the first step on: SB3's default
#: ``exploration_final_eps``, i.e. where a fresh DQN ends its exploration phase.
PRETRAINED_DQN_EPS = 0.05


# --------------------------------------------------------------------------------------------
# What the ES model exposes
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _ESParts:
    """The pieces of an ES model that a transfer needs (one place that reads ESAlgo)."""

    features_extractor: nn.Module
    net: nn.Sequential
    observation_space: spaces.Space
    action_space: spaces.Space
    normalize_images: bool
    features_extractor_kwargs: dict[str, Any]
    activation_fn: type[nn.Module] | None
    obs_rms: RunningMeanStd | None
    clip_obs: float
    obs_norm_epsilon: float


def _es_parts(es_model: Any) -> _ESParts:
    """Read the transferable parts of an ESAlgo model, with a clear error for anything else."""
    policy = getattr(es_model, "policy", None)
    net = getattr(policy, "net", None)
    features_extractor = getattr(policy, "features_extractor", None)
    if not isinstance(net, nn.Sequential) or not isinstance(features_extractor, nn.Module):
        raise TransferError(
            f"cannot transfer from {type(es_model).__name__}: expected an es_bench ESAlgo model "
            "whose policy has .features_extractor and .net (nn.Sequential); pass the ESAlgo model"
        )
    layers = list(net)
    if not layers or not isinstance(layers[-1], nn.Linear):
        raise TransferError(
            "cannot transfer from ES: the last layer of es_model.policy.net must be nn.Linear, "
            f"got {type(layers[-1]).__name__ if layers else 'an empty net'}"
        )
    activation_fn = getattr(policy, "activation_fn", None)
    if activation_fn is None:
        activations = [m for m in layers if not isinstance(m, nn.Linear)]
        activation_fn = type(activations[0]) if activations else None
    obs_rms = _es_obs_rms(es_model)
    return _ESParts(
        features_extractor=features_extractor,
        net=net,
        observation_space=policy.observation_space,
        action_space=policy.action_space,
        normalize_images=bool(getattr(policy, "normalize_images", True)),
        features_extractor_kwargs=dict(getattr(policy, "features_extractor_kwargs", None) or {}),
        activation_fn=activation_fn,
        obs_rms=obs_rms,
        clip_obs=float(getattr(es_model, "clip_obs", 10.0)),
        obs_norm_epsilon=float(getattr(es_model, "obs_norm_epsilon", 1e-8)),
    )


def _es_obs_rms(es_model: Any) -> RunningMeanStd | None:
    """The ES observation statistics, or None when the ES model does not normalise."""
    if not getattr(es_model, "normalize_observations", True):
        return None
    obs_rms = getattr(es_model, "obs_rms", None)
    if obs_rms is None:
        return None
    if not isinstance(obs_rms, RunningMeanStd):
        raise TransferError(
            f"cannot transfer from ES: es_model.obs_rms is a {type(obs_rms).__name__}, expected "
            "stable_baselines3's RunningMeanStd"
        )
    return obs_rms


# --------------------------------------------------------------------------------------------
# Validation helpers
# --------------------------------------------------------------------------------------------


def _fix_hint(algo: str) -> str:
    return f'build the {algo} with policy_kwargs=transfer_policy_kwargs(es_model, "{algo}")'


def _fail(algo: str, what: str, hint: str | None = None) -> TransferError:
    return TransferError(f"cannot transfer ES -> {algo}: {what}; {hint or _fix_hint(algo)}")


def _shapes(module: nn.Module) -> dict[str, tuple[int, ...]]:
    return {key: tuple(value.shape) for key, value in module.state_dict().items()}


def _layer_mismatch(algo: str, name: str, target: nn.Module | None, source: nn.Module | None) -> str | None:
    """Describe how ``target`` (in DQN/PPO) differs from ``source`` (in ES), or None if equal."""
    if target is None and source is None:
        return None
    if target is None or source is None:
        present, where, missing = (source, "ES", algo) if target is None else (target, algo, "ES")
        assert present is not None
        shapes = ", ".join(f"{k} shape {s}" for k, s in _shapes(present).items())
        detail = f" with {shapes}" if shapes else ""
        return f"layer {name} ({type(present).__name__}{detail}) is in {where} but not in {missing}"
    if type(target) is not type(source):
        return f"layer {name} is {type(target).__name__} in {algo} but {type(source).__name__} in ES"
    kind = type(target).__name__
    target_shapes, source_shapes = _shapes(target), _shapes(source)
    if set(target_shapes) != set(source_shapes):
        return (
            f"layer {name} ({kind}) has parameters {sorted(target_shapes)} in {algo} but "
            f"{sorted(source_shapes)} in ES"
        )
    for key, shape in target_shapes.items():
        if shape != source_shapes[key]:
            return f"layer {name} ({kind}) has {key} shape {shape} in {algo} but {source_shapes[key]} in ES"
    if not target_shapes and repr(target) != repr(source):  # activations with arguments
        return f"layer {name} is {target!r} in {algo} but {source!r} in ES"
    return None


def _compare_layer(algo: str, name: str, target: nn.Module | None, source: nn.Module | None) -> None:
    """Raise a TransferError unless ``target`` (in DQN/PPO) and ``source`` (in ES) match."""
    what = _layer_mismatch(algo, name, target, source)
    if what is not None:
        raise _fail(algo, what)


def _leaves(module: nn.Module) -> list[tuple[str, nn.Module]]:
    """Modules without children, in registration order (the layers a copy has to match)."""
    return [(n, m) for n, m in module.named_modules() if not list(m.children())]


def _compare_layer_lists(
    algo: str, prefix: str, targets: list[tuple[str, nn.Module]], sources: list[nn.Module]
) -> None:
    """Compare layers pairwise in order; a missing layer is named ``<prefix>.<index>``."""
    n_target = sum(isinstance(m, nn.Linear) for _, m in targets)
    n_source = sum(isinstance(m, nn.Linear) for m in sources)
    for i in range(max(len(targets), len(sources))):
        name, target = targets[i] if i < len(targets) else (f"{prefix}.{i}", None)
        what = _layer_mismatch(algo, name, target, sources[i] if i < len(sources) else None)
        if what is not None:
            if n_target != n_source:
                plural = "s" if n_target != 1 else ""
                what += f" ({algo}'s {prefix} has {n_target} Linear layer{plural}, ES's {n_source})"
            raise _fail(algo, what)


def _compare_features_extractor(algo: str, prefix: str, target: nn.Module, source: nn.Module) -> None:
    if type(target) is not type(source):
        raise _fail(
            algo,
            f"{prefix} is {type(target).__name__} in {algo} but {type(source).__name__} in ES",
        )
    target_dim = getattr(target, "features_dim", None)
    source_dim = getattr(source, "features_dim", None)
    if target_dim != source_dim:
        raise _fail(algo, f"{prefix}.features_dim is {target_dim} in {algo} but {source_dim} in ES")
    target_leaves, source_leaves = _leaves(target), _leaves(source)
    if target_leaves == [("", target)]:  # an extractor without sub-layers (FlattenExtractor)
        target_leaves, source_leaves = [], []
    _compare_layer_lists(
        algo,
        prefix,
        [(f"{prefix}.{name}", module) for name, module in target_leaves],
        [module for _, module in source_leaves],
    )
    # buffers or parameters registered directly on the extractor itself
    _compare_shapes_dict(algo, prefix, type(target).__name__, target, source)


def _compare_shapes_dict(algo: str, name: str, kind: str, target: nn.Module, source: nn.Module) -> None:
    target_shapes, source_shapes = _shapes(target), _shapes(source)
    for key in sorted(set(target_shapes) | set(source_shapes)):
        if target_shapes.get(key) != source_shapes.get(key):
            raise _fail(
                algo,
                f"layer {name} ({kind}) has {key} shape {target_shapes.get(key)} in {algo} but "
                f"{source_shapes.get(key)} in ES",
            )


def _space_str(space: spaces.Space) -> str:
    if isinstance(space, spaces.Box):
        return f"Box(shape={space.shape}, dtype={space.dtype})"
    return str(space)


def _check_spaces(algo: str, model: BaseAlgorithm, es: _ESParts) -> None:
    if not isinstance(es.action_space, (spaces.Discrete, spaces.Box)):
        raise _fail(
            algo,
            f"ES action space {es.action_space} is not supported (Discrete or Box only)",
            "use an env with a Discrete or Box action space",
        )
    if algo == "DQN" and not isinstance(es.action_space, spaces.Discrete):
        raise _fail(
            algo,
            f"DQN needs a Discrete action space but the ES model acts in {_space_str(es.action_space)}",
            "use es_to_ppo for continuous actions",
        )
    env_hint = f"build the {algo} on the same env (and wrappers) the ES model was trained on"
    obs_space, es_obs = model.observation_space, es.observation_space
    if type(obs_space) is not type(es_obs) or getattr(obs_space, "shape", None) != getattr(
        es_obs, "shape", None
    ):
        raise _fail(
            algo,
            f"observation space is {_space_str(obs_space)} in {algo} but {_space_str(es_obs)} in ES",
            env_hint,
        )
    if obs_space != es_obs:
        raise _fail(
            algo,
            f"observation space is {obs_space} in {algo} but {es_obs} in ES "
            "(same shape, different dtype or bounds)",
            env_hint,
        )
    if model.action_space != es.action_space:
        raise _fail(
            algo,
            f"action space is {model.action_space} in {algo} but {es.action_space} in ES",
            env_hint,
        )


def _check_normalize_images(algo: str, target_flag: bool, es: _ESParts) -> None:
    if is_image_space(es.observation_space) and target_flag != es.normalize_images:
        raise _fail(algo, f"normalize_images is {target_flag} in {algo} but {es.normalize_images} in ES")


def _resolve_env(algo: str, model: BaseAlgorithm, env: GymEnv | None) -> VecEnv | None:
    """The VecEnv the target model will train on (``env`` if given), checked against the model."""
    if env is None:
        return model.get_env()
    venv = BaseAlgorithm._wrap_env(env, verbose=0)
    if venv.observation_space != model.observation_space or venv.action_space != model.action_space:
        raise _fail(
            algo,
            f"env has observation space {venv.observation_space} and action space "
            f"{venv.action_space} but the {algo} was built for {model.observation_space} and "
            f"{model.action_space}",
            f"pass an env with the {algo}'s spaces",
        )
    if venv.num_envs != model.n_envs:
        raise _fail(
            algo,
            f"env has {venv.num_envs} sub-envs but the {algo} was built with {model.n_envs}",
            f"pass an env with {model.n_envs} sub-envs or rebuild the {algo} on it",
        )
    return venv


def _check_obs_normalization(algo: str, es: _ESParts, venv: VecEnv | None) -> None:
    """Check that the target's env can carry (or does not contradict) the ES normalisation."""
    existing = unwrap_vec_normalize(venv) if venv is not None else None
    if es.obs_rms is None:
        if existing is not None and existing.norm_obs:
            raise _fail(
                algo,
                f"the ES model does not normalise observations but the {algo}'s env is a "
                "VecNormalize with norm_obs=True, so the transferred function would differ",
                "build the VecNormalize with norm_obs=False (or train ES with obs normalisation)",
            )
        return
    if venv is None:
        raise _fail(
            algo,
            f"the ES model normalises observations, so the {algo} needs a VecNormalize with its "
            f"statistics, but the {algo} has no env",
            f"pass env=... (the {algo}'s training env) or build the {algo} with an env",
        )
    if not isinstance(venv.observation_space, spaces.Box) or is_image_space(venv.observation_space):
        raise _fail(
            algo,
            f"the ES model normalises observations but the {algo}'s env has "
            f"{_space_str(venv.observation_space)} observations, which VecNormalize cannot carry",
            "train ES without obs normalisation on image or non-Box observations",
        )
    obs_shape = existing.observation_space.shape if existing is not None else venv.observation_space.shape
    if tuple(es.obs_rms.mean.shape) != tuple(obs_shape):
        raise _fail(
            algo,
            f"ES obs statistics have shape {tuple(es.obs_rms.mean.shape)} but the {algo}'s env "
            f"observations have shape {tuple(obs_shape)}",
            "wrap the env exactly as the ES model's env was wrapped",
        )


def _check_target(algo: str, model: Any, cls: type[BaseAlgorithm], fn: str) -> None:
    if not isinstance(model, cls):
        raise TransferError(
            f"{fn} needs a stable_baselines3 {algo} model, got {type(model).__name__}; build one "
            f'with {algo}(..., policy_kwargs=transfer_policy_kwargs(es_model, "{algo}"))'
        )


# --------------------------------------------------------------------------------------------
# Observation normalisation
# --------------------------------------------------------------------------------------------


def _apply_es_stats(vec_normalize: VecNormalize, es: _ESParts, training: bool) -> None:
    assert es.obs_rms is not None
    vec_normalize.obs_rms = copy.deepcopy(es.obs_rms)
    vec_normalize.clip_obs = es.clip_obs
    vec_normalize.epsilon = es.obs_norm_epsilon
    vec_normalize.norm_obs = True
    vec_normalize.training = training


def _attach_vec_normalize(es: _ESParts, venv: VecEnv, training: bool) -> tuple[VecNormalize, VecEnv]:
    """Put the ES statistics into ``venv``'s VecNormalize (wrapping one if needed).

    Returns:
        The VecNormalize and the outermost env to train on (``venv`` itself when it already
        contained a VecNormalize, else the new wrapper).
    """
    existing = unwrap_vec_normalize(venv)
    if existing is not None:
        _apply_es_stats(existing, es, training)
        return existing, venv
    vec_normalize = VecNormalize(
        venv,
        training=training,
        norm_obs=True,
        norm_reward=False,
        clip_obs=es.clip_obs,
        epsilon=es.obs_norm_epsilon,
    )
    _apply_es_stats(vec_normalize, es, training)
    return vec_normalize, vec_normalize


def es_vec_normalize(es_model: ESAlgo, env: GymEnv, *, training: bool = False) -> VecNormalize:
    """Give an env the observation normalisation of an ES model, exactly.

    The returned :class:`~stable_baselines3.common.vec_env.VecNormalize` computes
    ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` with a copy of
    ``es_model.obs_rms`` and the ES model's ``obs_norm_epsilon`` and ``clip_obs``; rewards are
    not normalised. Use it for evaluation envs of transferred models, or for a training env that
    :func:`es_to_dqn`/:func:`es_to_ppo` did not see. If ``env`` already contains a VecNormalize,
    that wrapper gets the ES statistics (its reward settings are kept) and is returned.

    Args:
        es_model: A (trained) ESAlgo model that normalises observations.
        env: A Gymnasium env or SB3 VecEnv with the ES model's observation space.
        training: Whether the statistics keep updating from the env's observations
            (``False``: frozen at the ES values, so the transferred function stays fixed).

    Returns:
        The VecNormalize carrying the ES statistics.

    Raises:
        TransferError: The ES model does not normalise observations, or the shapes differ.
    """
    es = _es_parts(es_model)
    if es.obs_rms is None:
        raise TransferError(
            "es_vec_normalize: the ES model does not normalise observations; use the env as it is"
        )
    venv = BaseAlgorithm._wrap_env(env, verbose=0)
    obs_shape = tuple(venv.observation_space.shape or ())
    if tuple(es.obs_rms.mean.shape) != obs_shape:
        raise TransferError(
            "es_vec_normalize: ES obs statistics have shape "
            f"{tuple(es.obs_rms.mean.shape)} but the env's observations have shape {obs_shape}; "
            "wrap the env as the ES model's env was wrapped"
        )
    vec_normalize, _ = _attach_vec_normalize(es, venv, training)
    return vec_normalize


def _finish_env(
    model: BaseAlgorithm, es: _ESParts, venv: VecEnv | None, update_obs_stats: bool
) -> VecNormalize | None:
    """After the weights are copied: give the model's env the ES normalisation (if any)."""
    if es.obs_rms is None:
        if venv is not None and venv is not model.get_env():
            model.set_env(venv)
        return None
    assert venv is not None
    vec_normalize, outer = _attach_vec_normalize(es, venv, update_obs_stats)
    if outer is not model.get_env():
        model.set_env(outer)
    else:  # same env object, stats changed in place: keep SB3's alias in sync
        model._vec_normalize_env = vec_normalize
    return vec_normalize


# --------------------------------------------------------------------------------------------
# Copying with rollback
# --------------------------------------------------------------------------------------------


def _copy_with_rollback(target: nn.Module, copy_fn: Callable[[], None]) -> None:
    """Run ``copy_fn``; if anything fails half-way, restore ``target``'s state and re-raise."""
    backup = {key: value.detach().clone() for key, value in target.state_dict().items()}
    try:
        with th.no_grad():
            copy_fn()
    except BaseException:
        target.load_state_dict(backup)
        raise


def _reset_optimizer(optimizer: th.optim.Optimizer) -> None:
    """Drop optimizer moments that belonged to the overwritten weights."""
    optimizer.state.clear()


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def transfer_policy_kwargs(
    es_model: ESAlgo, algo: AlgoName, *, vf_net_arch: list[int] | None = None
) -> dict[str, Any]:
    """The ``policy_kwargs`` that make a DQN or PPO transfer-compatible with an ES model.

    The result reproduces the ES network: the hidden layer widths (``net_arch``; for PPO
    ``dict(pi=..., vf=...)``), ``activation_fn``, ``features_extractor_class`` and
    ``features_extractor_kwargs`` (e.g. ``NatureCNN`` with ``features_dim=512``) and
    ``normalize_images``. Build the model on the ES model's env, e.g.
    ``DQN("MlpPolicy", env, policy_kwargs=transfer_policy_kwargs(es_model, "DQN"))``
    (``"CnnPolicy"`` works the same: the features extractor comes from these kwargs).

    Args:
        es_model: The ESAlgo model to transfer from.
        algo: ``"DQN"`` or ``"PPO"``.
        vf_net_arch: PPO only: hidden widths of the critic (not transferred). Defaults to the
            actor's widths, as SB3 does.

    Returns:
        A new dict to pass as ``policy_kwargs``; add other keys (e.g. PPO's ``log_std_init``,
        ``share_features_extractor``) as you like.

    Raises:
        ConfigError: ``algo`` is not ``"DQN"`` or ``"PPO"``, or ``vf_net_arch`` is given for DQN.
        TransferError: ``es_model`` is not an ESAlgo model.
    """
    if algo not in _ALGOS:
        raise bad_value("algo", algo, 'use "DQN" or "PPO"')
    if vf_net_arch is not None and algo != "PPO":
        raise bad_value("vf_net_arch", vf_net_arch, "it only applies to PPO; leave it out for DQN")
    es = _es_parts(es_model)
    hidden = [int(m.out_features) for m in list(es.net)[:-1] if isinstance(m, nn.Linear)]
    kwargs: dict[str, Any] = {
        "net_arch": hidden,
        "features_extractor_class": type(es.features_extractor),
        "features_extractor_kwargs": dict(es.features_extractor_kwargs),
        "normalize_images": es.normalize_images,
    }
    if es.activation_fn is not None:
        kwargs["activation_fn"] = es.activation_fn
    if algo == "PPO":
        vf = list(hidden) if vf_net_arch is None else [int(w) for w in vf_net_arch]
        kwargs["net_arch"] = {"pi": hidden, "vf": vf}
    return kwargs


def es_to_dqn(
    es_model: ESAlgo,
    dqn_model: DQN,
    *,
    env: GymEnv | None = None,
    update_obs_stats: bool = False,
) -> VecNormalize | None:
    """Copy the whole ES network into ``dqn.q_net`` and ``dqn.q_net_target``.

    The ES features extractor goes to ``q_net.features_extractor`` and the ES MLP (created by
    SB3's ``create_mlp``, output layer included) to ``q_net.q_net``; the target network gets the
    same weights, so TD targets start from the pretrained network too. Afterwards the greedy
    action ``dqn.predict(obs, deterministic=True)`` equals ``es_model.predict(obs,
    deterministic=True)`` on every observation the DQN sees (the ES outputs become the initial
    Q-values; their scale is whatever ES learned). The optimizer's moments are cleared.

    If the ES model normalises observations, the DQN's env is wrapped in a VecNormalize with a
    copy of the ES statistics (an existing VecNormalize in that env gets them instead) and set
    with ``dqn.set_env``; observations the DQN sees are then normalised exactly as ES normalised
    them (so compare ``dqn.predict(vec_normalize.normalize_obs(raw_obs))`` with
    ``es_model.predict(raw_obs)``). Wrap evaluation envs with :func:`es_vec_normalize`.

    Args:
        es_model: The ESAlgo model to copy from (Discrete action space).
        dqn_model: A DQN built with ``policy_kwargs=transfer_policy_kwargs(es_model, "DQN")``
            on the ES model's env.
        env: The env the DQN will train on; default: ``dqn_model.get_env()``. Needed only when
            the ES model normalises observations.
        update_obs_stats: Whether the VecNormalize keeps updating the statistics during DQN
            training (starting from the ES counts). ``False`` freezes them at the ES values.

    Returns:
        The VecNormalize carrying the ES statistics, or None if the ES model does not normalise
        observations.

    Raises:
        TransferError: Architecture, activation, observation/action space or env mismatch; the
            message names the first mismatching layer with both shapes. Nothing is copied then.
    """
    _check_target("DQN", dqn_model, DQN, "es_to_dqn")
    es = _es_parts(es_model)
    _check_spaces("DQN", dqn_model, es)
    q_nets = (dqn_model.q_net, dqn_model.q_net_target)
    for q_net in q_nets:
        _check_normalize_images("DQN", q_net.normalize_images, es)
        _compare_features_extractor(
            "DQN", "features_extractor", q_net.features_extractor, es.features_extractor
        )
        _compare_layer_lists(
            "DQN",
            "q_net",
            [(f"q_net.{n}", m) for n, m in q_net.q_net.named_children()],
            list(es.net),
        )
    venv = _resolve_env("DQN", dqn_model, env)
    _check_obs_normalization("DQN", es, venv)

    features_state = es.features_extractor.state_dict()
    net_state = es.net.state_dict()

    def copy_all() -> None:
        for q_net in q_nets:
            q_net.features_extractor.load_state_dict(features_state)
            q_net.q_net.load_state_dict(net_state)

    _copy_with_rollback(dqn_model.policy, copy_all)
    _reset_optimizer(dqn_model.policy.optimizer)
    return _finish_env(dqn_model, es, venv, update_obs_stats)


def es_to_ppo(
    es_model: ESAlgo,
    ppo_model: PPO,
    *,
    log_std_init: float | None = None,
    env: GymEnv | None = None,
    update_obs_stats: bool = False,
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

    Returns:
        The VecNormalize carrying the ES statistics, or None if the ES model does not normalise
        observations.

    Raises:
        TransferError: Architecture, activation, observation/action space or env mismatch; the
            message names the first mismatching layer with both shapes. Nothing is copied then.
        ConfigError: ``log_std_init`` is not finite or is given for a Discrete action space.
    """
    _check_target("PPO", ppo_model, PPO, "es_to_ppo")
    es = _es_parts(es_model)
    policy = ppo_model.policy
    _check_spaces("PPO", ppo_model, es)
    if isinstance(es.action_space, spaces.Box):
        if log_std_init is None:
            log_std_init = float(policy.log_std_init)
        if not math.isfinite(log_std_init):
            raise bad_value("log_std_init", log_std_init, "use a finite float such as 0.0 or -1.0")
        if policy.dist_kwargs and policy.dist_kwargs.get("squash_output"):
            raise _fail(
                "PPO",
                "the PPO squashes its actions with tanh (use_sde=True, squash_output=True) but ES "
                "clips them, so the actions would differ",
                "build the PPO with squash_output=False",
            )
    elif log_std_init is not None:
        raise bad_value("log_std_init", log_std_init, "it only applies to Box action spaces; leave it out")
    _check_normalize_images("PPO", policy.normalize_images, es)
    _compare_features_extractor(
        "PPO", "pi_features_extractor", policy.pi_features_extractor, es.features_extractor
    )
    es_layers = list(es.net)
    policy_net = policy.mlp_extractor.policy_net
    _compare_layer_lists(
        "PPO",
        "mlp_extractor.policy_net",
        [(f"mlp_extractor.policy_net.{n}", m) for n, m in policy_net.named_children()],
        es_layers[:-1],
    )
    _compare_layer("PPO", "action_net", policy.action_net, es_layers[-1])
    venv = _resolve_env("PPO", ppo_model, env)
    _check_obs_normalization("PPO", es, venv)

    features_state = es.features_extractor.state_dict()
    hidden_state = nn.Sequential(*es_layers[:-1]).state_dict()
    head_state = es_layers[-1].state_dict()

    def copy_all() -> None:
        policy.pi_features_extractor.load_state_dict(features_state)
        policy.mlp_extractor.policy_net.load_state_dict(hidden_state)
        policy.action_net.load_state_dict(head_state)
        if log_std_init is not None and isinstance(getattr(policy, "log_std", None), th.Tensor):
            policy.log_std.fill_(log_std_init)

    _copy_with_rollback(policy, copy_all)
    _reset_optimizer(policy.optimizer)
    return _finish_env(ppo_model, es, venv, update_obs_stats)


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
    if not 0.0 <= exploration_eps <= 1.0:
        raise bad_value("exploration_eps", exploration_eps, "use a probability in [0, 1]")
    kwargs: dict[str, Any] = {
        "policy_kwargs": transfer_policy_kwargs(es_model, "DQN"),
        "exploration_initial_eps": exploration_eps,
        "exploration_final_eps": exploration_eps,
        "learning_starts": 0,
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
