"""Checks of the target model and its env against the ES model, and the error they raise.

Every check raises :class:`~es_bench.errors.TransferError` (built by :func:`fail`) before anything
is copied; the layer-by-layer comparison is in :mod:`.layers`, the observation normalisation
check in :mod:`.normalization`.
"""

from __future__ import annotations

from typing import Any

from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv

from es_bench.algos.transfer.source import ESParts
from es_bench.errors import TransferError, bad_value

#: What :func:`~es_bench.algos.transfer.es_to_dqn` and :func:`~es_bench.algos.transfer.es_to_ppo`
#: can copy: ``"exact"`` (the whole ES function) or ``"paper"`` (what the paper's code did).
TRANSFER_MODES: tuple[str, ...] = ("exact", "paper")


def _fix_hint(algo: str) -> str:
    return f'build the {algo} with policy_kwargs=transfer_policy_kwargs(es_model, "{algo}")'


def fail(algo: str, what: str, hint: str | None = None) -> TransferError:
    """The TransferError for ``what`` in ES -> ``algo``, with ``hint`` (default: rebuild the model)."""
    return TransferError(f"cannot transfer ES -> {algo}: {what}; {hint or _fix_hint(algo)}")


def space_str(space: spaces.Space) -> str:
    """A space for an error message (a Box by shape and dtype, not by its bounds)."""
    if isinstance(space, spaces.Box):
        return f"Box(shape={space.shape}, dtype={space.dtype})"
    return str(space)


def check_mode(mode: object) -> str:
    """Return ``mode`` if it is one of :data:`TRANSFER_MODES`, else raise a ConfigError naming them."""
    if not isinstance(mode, str) or mode not in TRANSFER_MODES:
        raise bad_value("mode", mode, f"use one of {', '.join(repr(m) for m in TRANSFER_MODES)}")
    return mode


def check_target(algo: str, model: Any, cls: type[BaseAlgorithm], fn: str) -> None:
    """Raise unless ``model`` (the argument of ``fn``) is an SB3 ``cls`` model."""
    if not isinstance(model, cls):
        raise TransferError(
            f"{fn} needs a stable_baselines3 {algo} model, got {type(model).__name__}; build one "
            f'with {algo}(..., policy_kwargs=transfer_policy_kwargs(es_model, "{algo}"))'
        )


def check_spaces(algo: str, model: BaseAlgorithm, es: ESParts) -> None:
    """Raise unless ``model`` has the ES observation and action spaces (and ``algo`` supports them)."""
    if not isinstance(es.action_space, (spaces.Discrete, spaces.Box)):
        raise fail(
            algo,
            f"ES action space {es.action_space} is not supported (Discrete or Box only)",
            "use an env with a Discrete or Box action space",
        )
    if algo == "DQN" and not isinstance(es.action_space, spaces.Discrete):
        raise fail(
            algo,
            f"DQN needs a Discrete action space but the ES model acts in {space_str(es.action_space)}",
            "use es_to_ppo for continuous actions",
        )
    env_hint = f"build the {algo} on the same env (and wrappers) the ES model was trained on"
    obs_space, es_obs = model.observation_space, es.observation_space
    if type(obs_space) is not type(es_obs) or getattr(obs_space, "shape", None) != getattr(
        es_obs, "shape", None
    ):
        raise fail(
            algo,
            f"observation space is {space_str(obs_space)} in {algo} but {space_str(es_obs)} in ES",
            env_hint,
        )
    if obs_space != es_obs:
        raise fail(
            algo,
            f"observation space is {obs_space} in {algo} but {es_obs} in ES "
            "(same shape, different dtype or bounds)",
            env_hint,
        )
    if model.action_space != es.action_space:
        raise fail(
            algo,
            f"action space is {model.action_space} in {algo} but {es.action_space} in ES",
            env_hint,
        )


def check_normalize_images(algo: str, target_flag: bool, es: ESParts) -> None:
    """Raise if image observations would be scaled by one model but not the other."""
    if is_image_space(es.observation_space) and target_flag != es.normalize_images:
        raise fail(algo, f"normalize_images is {target_flag} in {algo} but {es.normalize_images} in ES")


def resolve_env(algo: str, model: BaseAlgorithm, env: GymEnv | None) -> VecEnv | None:
    """The VecEnv the target model will train on (``env`` if given), checked against the model."""
    if env is None:
        return model.get_env()
    venv = BaseAlgorithm._wrap_env(env, verbose=0)
    if venv.observation_space != model.observation_space or venv.action_space != model.action_space:
        raise fail(
            algo,
            f"env has observation space {venv.observation_space} and action space "
            f"{venv.action_space} but the {algo} was built for {model.observation_space} and "
            f"{model.action_space}",
            f"pass an env with the {algo}'s spaces",
        )
    if venv.num_envs != model.n_envs:
        raise fail(
            algo,
            f"env has {venv.num_envs} sub-envs but the {algo} was built with {model.n_envs}",
            f"pass an env with {model.n_envs} sub-envs or rebuild the {algo} on it",
        )
    return venv


__all__ = [
    "TRANSFER_MODES",
    "check_mode",
    "check_normalize_images",
    "check_spaces",
    "check_target",
    "fail",
    "resolve_env",
    "space_str",
]
