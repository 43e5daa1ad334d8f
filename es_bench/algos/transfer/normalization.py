"""ES observation statistics in an SB3 VecNormalize: the check, the wrapper, the env swap.

See :mod:`es_bench.algos.transfer` for why the statistics travel in a VecNormalize rather than
being folded into the first layer.
"""

from __future__ import annotations

import copy
from typing import TYPE_CHECKING

from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_normalize

from es_bench.algos.transfer.checks import fail, space_str
from es_bench.algos.transfer.source import ESParts, es_parts
from es_bench.errors import TransferError

if TYPE_CHECKING:
    from es_bench.algos.es_algo import ESAlgo


def check_obs_normalization(algo: str, es: ESParts, venv: VecEnv | None) -> None:
    """Check that the target's env can carry (or does not contradict) the ES normalisation."""
    existing = unwrap_vec_normalize(venv) if venv is not None else None
    if es.obs_rms is None:
        if existing is not None and existing.norm_obs:
            raise fail(
                algo,
                f"the ES model does not normalise observations but the {algo}'s env is a "
                "VecNormalize with norm_obs=True, so the transferred function would differ",
                "build the VecNormalize with norm_obs=False (or train ES with obs normalisation)",
            )
        return
    if venv is None:
        raise fail(
            algo,
            f"the ES model normalises observations, so the {algo} needs a VecNormalize with its "
            f"statistics, but the {algo} has no env",
            f"pass env=... (the {algo}'s training env) or build the {algo} with an env",
        )
    if not isinstance(venv.observation_space, spaces.Box) or is_image_space(venv.observation_space):
        raise fail(
            algo,
            f"the ES model normalises observations but the {algo}'s env has "
            f"{space_str(venv.observation_space)} observations, which VecNormalize cannot carry",
            "train ES without obs normalisation on image or non-Box observations",
        )
    obs_shape = existing.observation_space.shape if existing is not None else venv.observation_space.shape
    if tuple(es.obs_rms.mean.shape) != tuple(obs_shape):
        raise fail(
            algo,
            f"ES obs statistics have shape {tuple(es.obs_rms.mean.shape)} but the {algo}'s env "
            f"observations have shape {tuple(obs_shape)}",
            "wrap the env exactly as the ES model's env was wrapped",
        )


def _apply_es_stats(vec_normalize: VecNormalize, es: ESParts, training: bool) -> None:
    assert es.obs_rms is not None
    vec_normalize.obs_rms = copy.deepcopy(es.obs_rms)
    vec_normalize.clip_obs = es.clip_obs
    vec_normalize.epsilon = es.obs_norm_epsilon
    vec_normalize.norm_obs = True
    vec_normalize.training = training


def attach_vec_normalize(es: ESParts, venv: VecEnv, training: bool) -> tuple[VecNormalize, VecEnv]:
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
    es = es_parts(es_model)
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
    vec_normalize, _ = attach_vec_normalize(es, venv, training)
    return vec_normalize


def finish_env(
    model: BaseAlgorithm, es: ESParts, venv: VecEnv | None, update_obs_stats: bool
) -> VecNormalize | None:
    """After the weights are copied: give the model's env the ES normalisation (if any)."""
    if es.obs_rms is None:
        if venv is not None and venv is not model.get_env():
            model.set_env(venv)
        return None
    assert venv is not None
    vec_normalize, outer = attach_vec_normalize(es, venv, update_obs_stats)
    if outer is not model.get_env():
        model.set_env(outer)
    else:  # same env object, stats changed in place: keep SB3's alias in sync
        model._vec_normalize_env = vec_normalize
    return vec_normalize


__all__ = ["attach_vec_normalize", "check_obs_normalization", "es_vec_normalize", "finish_env"]
