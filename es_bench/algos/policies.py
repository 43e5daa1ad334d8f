"""ES policies whose module layout matches SB3 DQN's ``q_net`` and PPO's actor.

:class:`ESPolicy` is a Stable-Baselines3 :class:`~stable_baselines3.common.policies.BasePolicy`
with two parts, built exactly as SB3 builds them:

* ``features_extractor``: ``FlattenExtractor`` (:class:`MlpPolicy`) or
  ``NatureCNN(features_dim=512)`` (:class:`CnnPolicy`; uint8 images are divided by 255 by
  SB3's ``preprocess_obs`` because ``normalize_images=True``);
* ``net``: ``nn.Sequential(*create_mlp(features_dim, action_dim, net_arch, activation_fn))``,
  the layout of ``DQN.q_net.q_net``. For PPO the hidden ``Linear`` layers correspond to
  ``mlp_extractor.policy_net`` and the last ``Linear`` to ``action_net``.

With ``normalize_observations=True`` the policy holds the running observation statistics as
float64 buffers (``obs_mean``, ``obs_var``, ``obs_count``: in ``state_dict()``, ``policy.save``
and ``torch.save(policy)``) and :meth:`ESPolicy.forward` first maps raw observations to
``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)`` (VecNormalize's function, in
float64, then float32), so ``policy.predict(raw_obs)`` is ``ESAlgo.predict(raw_obs)``.
:meth:`ESPolicy.obs_rms` shows the buffers as an SB3 ``RunningMeanStd``.

Actions are ``argmax(net(features))`` for ``Discrete`` spaces and ``net(features)`` (the mean,
reshaped to the action shape and clipped to the bounds by ``BasePolicy.predict``) for ``Box``.

The flat parameter vector used by ES is ``parameters_to_vector(policy.parameters())``: the
features extractor's parameters first (none for ``FlattenExtractor``), then ``net`` layer by
layer, each ``Linear`` as its weight (``out x in``, row-major) followed by its bias.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import (
    BaseFeaturesExtractor,
    FlattenExtractor,
    NatureCNN,
    create_mlp,
)
from stable_baselines3.common.type_aliases import PyTorchObs
from torch import nn

from es_bench.errors import bad_value

DEFAULT_MLP_ARCH = (64, 64)


def check_spaces(observation_space: spaces.Space, action_space: spaces.Space) -> None:
    """Raise a ConfigError unless ES supports the observation and action spaces.

    ES policies accept ``Box`` observations and ``Discrete`` or (finite) ``Box`` actions.
    """
    if not isinstance(observation_space, spaces.Box):
        raise bad_value(
            "observation_space",
            observation_space,
            "ESAlgo supports Box observations only (flatten Dict/Discrete observations with a "
            "wrapper such as gymnasium.wrappers.FlattenObservation)",
        )
    if isinstance(action_space, spaces.Discrete):
        return
    if isinstance(action_space, spaces.Box):
        if not (np.all(np.isfinite(action_space.low)) and np.all(np.isfinite(action_space.high))):
            raise bad_value(
                "action_space", action_space, "Box actions need finite bounds to clip the mean"
            )
        return
    raise bad_value(
        "action_space", action_space, "ESAlgo supports Discrete and Box action spaces only"
    )


def action_dim(action_space: spaces.Space) -> int:
    """Number of network outputs for an action space (``n`` or ``prod(shape)``)."""
    if isinstance(action_space, spaces.Discrete):
        return int(action_space.n)
    return int(get_action_dim(action_space))


class ESPolicy(BasePolicy):
    """Deterministic policy optimised by ES (see the module docstring for the layout).

    Args:
        observation_space: A ``Box`` observation space.
        action_space: A ``Discrete`` or finite ``Box`` action space.
        lr_schedule: Ignored (ES does not train the policy with a torch optimiser); accepted
            so that SB3 tooling that passes it keeps working.
        net_arch: Hidden layer sizes (default ``[64, 64]`` for MLP, ``[]`` after NatureCNN).
        activation_fn: Activation class between hidden layers (default ``nn.Tanh``).
        features_extractor_class: ``FlattenExtractor`` or ``NatureCNN``.
        features_extractor_kwargs: Keyword arguments of the features extractor.
        normalize_images: Divide uint8 images by 255 (as SB3 does).
        normalize_observations: Hold observation statistics and normalise with them.
        clip_obs: Clip bound of normalised observations.
        obs_norm_epsilon: ``epsilon`` added to the variance.
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any = None,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        features_extractor_class: type[BaseFeaturesExtractor] = FlattenExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        normalize_observations: bool = False,
        clip_obs: float = 10.0,
        obs_norm_epsilon: float = 1e-8,
    ) -> None:
        check_spaces(observation_space, action_space)
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            normalize_images=normalize_images,
            squash_output=False,
        )
        if net_arch is None:
            net_arch = [] if issubclass(features_extractor_class, NatureCNN) else list(DEFAULT_MLP_ARCH)
        if not all(isinstance(n, (int, np.integer)) and n > 0 for n in net_arch):
            raise bad_value("net_arch", net_arch, "use a list of positive layer sizes, e.g. [64, 64]")
        if not (isinstance(activation_fn, type) and issubclass(activation_fn, nn.Module)):
            raise bad_value("activation_fn", activation_fn, "use an nn.Module class such as nn.Tanh")
        self.net_arch = [int(n) for n in net_arch]
        self.activation_fn = activation_fn
        self.features_extractor = self.make_features_extractor()
        self.features_dim = self.features_extractor.features_dim
        self.action_dim = action_dim(action_space)
        self.net = nn.Sequential(
            *create_mlp(self.features_dim, self.action_dim, self.net_arch, self.activation_fn)
        )
        self.normalize_observations = bool(normalize_observations)
        self.clip_obs = float(clip_obs)
        self.obs_norm_epsilon = float(obs_norm_epsilon)
        if self.normalize_observations:
            fresh = RunningMeanStd(shape=observation_space.shape)
            self.register_buffer("obs_mean", th.as_tensor(fresh.mean, dtype=th.float64))
            self.register_buffer("obs_var", th.as_tensor(fresh.var, dtype=th.float64))
            self.register_buffer("obs_count", th.tensor(fresh.count, dtype=th.float64))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
            normalize_observations=self.normalize_observations,
            clip_obs=self.clip_obs,
            obs_norm_epsilon=self.obs_norm_epsilon,
        )
        return data

    def forward(self, obs: PyTorchObs) -> th.Tensor:
        """Return the network output (action scores or the action mean) for raw observations, (B, A)."""
        return self.net(self.extract_features(self.normalize_obs_tensor(obs), self.features_extractor))

    # ------------------------------------------------------------------ observation statistics
    @property
    def obs_rms(self) -> ObsStatsView | None:
        """The statistics as a ``RunningMeanStd`` that reads and writes the buffers (None when off)."""
        return ObsStatsView(self) if self.normalize_observations else None

    def set_obs_stats(self, rms: Any) -> None:
        """Copy ``mean``, ``var`` and ``count`` of a ``RunningMeanStd`` into the buffers.

        Raises:
            ConfigError: If normalisation is off, or the shapes do not match the observations.
        """
        if not self.normalize_observations:
            raise bad_value(
                "obs_rms", type(rms).__name__,
                "this policy was built with normalize_observations=False; build it with True",
            )
        mean, var = (np.asarray(getattr(rms, k), dtype=np.float64) for k in ("mean", "var"))
        shape = tuple(self.obs_mean.shape)
        if mean.shape != shape or var.shape != shape:
            raise bad_value(
                "obs_rms", f"statistics of shape {mean.shape}/{var.shape}", f"use shape {shape}"
            )
        with th.no_grad():
            self.obs_mean.copy_(th.as_tensor(mean))
            self.obs_var.copy_(th.as_tensor(var))
            self.obs_count.fill_(float(rms.count))

    def normalize_obs_tensor(self, obs: PyTorchObs) -> PyTorchObs:
        """``clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)`` in float64, as float32."""
        if not self.normalize_observations:
            return obs
        std = th.sqrt(self.obs_var + self.obs_norm_epsilon)
        x = (obs.to(th.float64) - self.obs_mean) / std
        return th.clamp(x, -self.clip_obs, self.clip_obs).to(th.float32)

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """NumPy version of :meth:`normalize_obs_tensor` (the same numbers; ``obs`` when off)."""
        if not self.normalize_observations:
            return obs
        mean, var = _numpy(self.obs_mean), _numpy(self.obs_var)
        return np.clip(
            (obs - mean) / np.sqrt(var + self.obs_norm_epsilon), -self.clip_obs, self.clip_obs
        ).astype(np.float32)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        out = self.forward(observation)
        if isinstance(self.action_space, spaces.Discrete):
            return th.argmax(out, dim=1)
        return out

    # ------------------------------------------------------------------ flat parameters
    @property
    def num_params(self) -> int:
        """Number of scalars in the flat parameter vector."""
        return int(sum(p.numel() for p in self.parameters()))

    def get_flat_params(self) -> np.ndarray:
        """Return ``parameters_to_vector(self.parameters())`` as a float32 NumPy array."""
        with th.no_grad():
            vec = nn.utils.parameters_to_vector(self.parameters())
        return vec.detach().cpu().numpy().astype(np.float32, copy=True)

    def set_flat_params(self, vec: np.ndarray) -> None:
        """Write a flat vector (in :meth:`get_flat_params` order) into the parameters."""
        arr = np.asarray(vec, dtype=np.float32).ravel()
        if arr.size != self.num_params:
            raise bad_value(
                "flat parameters", f"vector of length {arr.size}", f"use length {self.num_params}"
            )
        ref = next(self.parameters())
        with th.no_grad():
            nn.utils.vector_to_parameters(th.as_tensor(arr, device=ref.device), self.parameters())


def _numpy(buffer: th.Tensor) -> np.ndarray:
    """A read-only float64 NumPy copy of a statistics buffer."""
    array = buffer.detach().cpu().numpy().copy()
    array.flags.writeable = False
    return array


def _plain_rms(mean: np.ndarray, var: np.ndarray, count: float) -> RunningMeanStd:
    rms = RunningMeanStd(shape=mean.shape)
    rms.mean, rms.var, rms.count = np.array(mean), np.array(var), count
    return rms


class ObsStatsView(RunningMeanStd):
    """An SB3 ``RunningMeanStd`` whose ``mean``, ``var`` and ``count`` are an ESPolicy's buffers.

    Reading gives read-only float64 copies; assigning (as ``update`` and ``update_from_moments``
    do) writes into the buffers. ``copy()``, ``copy.deepcopy`` and pickling give a plain
    ``RunningMeanStd`` detached from the policy.
    """

    def __init__(self, policy: ESPolicy) -> None:  # no super().__init__: the buffers hold the state
        self._policy = policy

    @property
    def mean(self) -> np.ndarray:  # type: ignore[override]
        """The running mean (a read-only float64 copy of ``obs_mean``)."""
        return _numpy(self._policy.obs_mean)

    @mean.setter
    def mean(self, value: np.ndarray) -> None:
        with th.no_grad():
            self._policy.obs_mean.copy_(th.as_tensor(np.asarray(value, dtype=np.float64)))

    @property
    def var(self) -> np.ndarray:  # type: ignore[override]
        """The running variance (a read-only float64 copy of ``obs_var``)."""
        return _numpy(self._policy.obs_var)

    @var.setter
    def var(self, value: np.ndarray) -> None:
        with th.no_grad():
            self._policy.obs_var.copy_(th.as_tensor(np.asarray(value, dtype=np.float64)))

    @property
    def count(self) -> float:  # type: ignore[override]
        """The number of observations absorbed (``obs_count``)."""
        return float(self._policy.obs_count.item())

    @count.setter
    def count(self, value: float) -> None:
        self._policy.obs_count.fill_(float(value))

    def copy(self) -> RunningMeanStd:
        """A plain ``RunningMeanStd`` holding the current statistics."""
        return _plain_rms(self.mean, self.var, self.count)

    def __reduce__(self) -> tuple[Any, ...]:
        return (_plain_rms, (self.mean, self.var, self.count))


class MlpPolicy(ESPolicy):
    """ES policy with ``FlattenExtractor`` and an MLP (default ``[64, 64]``, ``nn.Tanh``)."""


class CnnPolicy(ESPolicy):
    """ES policy with SB3's ``NatureCNN(features_dim=512)`` and (by default) no hidden layers."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any = None,
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.Tanh,
        features_extractor_class: type[BaseFeaturesExtractor] = NatureCNN,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        normalize_observations: bool = False,
        clip_obs: float = 10.0,
        obs_norm_epsilon: float = 1e-8,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            features_extractor_class,
            features_extractor_kwargs,
            normalize_images,
            normalize_observations,
            clip_obs,
            obs_norm_epsilon,
        )


__all__ = ["CnnPolicy", "ESPolicy", "MlpPolicy", "ObsStatsView", "action_dim", "check_spaces"]
