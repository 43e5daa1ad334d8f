"""What a transfer reads from the ES model: :class:`ESParts` and :func:`es_parts`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gymnasium import spaces
from stable_baselines3.common.running_mean_std import RunningMeanStd
from torch import nn

from es_bench.errors import TransferError


@dataclass(frozen=True)
class ESParts:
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


def es_parts(es_model: Any) -> ESParts:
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
    return ESParts(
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


__all__ = ["ESParts", "es_parts"]
