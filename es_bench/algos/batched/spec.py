"""The forward spec: a picklable description of a policy's layers, and its extraction.

A :class:`ForwardSpec` lists the layer operations of a policy with their offsets into the flat
parameter vector of :mod:`es_bench.algos.policies`. It is built once in the driver
(:func:`spec_from_policy`) and sent to worker processes, which unpickle it without PyTorch: this
module imports ``torch`` only inside :func:`spec_from_policy`'s helper.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from es_bench.algos.lanes import is_image_box
from es_bench.errors import bad_value

# activation class name -> (numpy name, kwargs read from the module)
_ACTIVATIONS: dict[str, tuple[str, ...]] = {
    "Tanh": (),
    "ReLU": (),
    "LeakyReLU": ("negative_slope",),
    "ELU": ("alpha",),
    "Sigmoid": (),
    "SiLU": (),
    "Identity": (),
}


@dataclass(frozen=True)
class Linear:
    """A fully connected layer: weight ``(out, in)`` at ``weight_offset``, optional bias."""

    weight_offset: int
    in_features: int
    out_features: int
    bias_offset: int | None


@dataclass(frozen=True)
class Conv2d:
    """A 2-D convolution: weight ``(out, in, k, k)`` at ``weight_offset``, optional bias."""

    weight_offset: int
    in_channels: int
    out_channels: int
    kernel_size: tuple[int, int]
    stride: tuple[int, int]
    padding: tuple[int, int]
    bias_offset: int | None


@dataclass(frozen=True)
class Activation:
    """An elementwise activation by name (see ``_ACTIVATIONS``) with its parameters."""

    name: str
    params: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class Flatten:
    """Flatten everything after the (candidate, episode) axes."""


Op = Linear | Conv2d | Activation | Flatten


@dataclass(frozen=True)
class ForwardSpec:
    """Picklable description of a policy's forward pass.

    Attributes:
        ops: Layer operations in order (features extractor, then ``net``).
        num_params: Length of the flat parameter vector.
        obs_shape: Shape of one observation as the policy sees it.
        scale_images: Divide observations by 255 first (SB3 image preprocessing).
        output_dim: Number of outputs per observation.
        has_conv: Whether the spec contains a convolution (needs :class:`TorchForward`).
    """

    ops: tuple[Op, ...]
    num_params: int
    obs_shape: tuple[int, ...]
    scale_images: bool
    output_dim: int

    @property
    def has_conv(self) -> bool:
        """Whether any layer is a convolution."""
        return any(isinstance(op, Conv2d) for op in self.ops)


def _pair(v: Any) -> tuple[int, int]:
    return (int(v), int(v)) if isinstance(v, int) else (int(v[0]), int(v[1]))


def _ops_of(module: Any, offsets: dict[int, int], ops: list[Op]) -> None:
    """Append the operations of ``module`` (recursing into containers) to ``ops``."""
    # torch is imported here, not at module level: worker processes unpickle ForwardSpec and
    # run the NumPy forward without PyTorch; a policy to describe means torch is loaded anyway.
    from torch import nn

    if isinstance(module, nn.Linear):
        ops.append(
            Linear(
                offsets[id(module.weight)],
                module.in_features,
                module.out_features,
                None if module.bias is None else offsets[id(module.bias)],
            )
        )
    elif isinstance(module, nn.Conv2d):
        if module.groups != 1 or _pair(module.dilation) != (1, 1) or isinstance(module.padding, str):
            raise bad_value("policy", module, "the batched forward supports plain Conv2d only")
        ops.append(
            Conv2d(
                offsets[id(module.weight)],
                module.in_channels,
                module.out_channels,
                _pair(module.kernel_size),
                _pair(module.stride),
                _pair(module.padding),
                None if module.bias is None else offsets[id(module.bias)],
            )
        )
    elif isinstance(module, nn.Flatten):
        ops.append(Flatten())
    elif type(module).__name__ in _ACTIVATIONS and type(module).__module__.startswith("torch.nn"):
        names = _ACTIVATIONS[type(module).__name__]
        ops.append(Activation(type(module).__name__, tuple((n, float(getattr(module, n))) for n in names)))
    elif isinstance(module, nn.Sequential) or type(module).__name__ in {
        "FlattenExtractor",
        "NatureCNN",
    }:
        for child in module.children():
            _ops_of(child, offsets, ops)
    else:
        raise bad_value(
            "policy",
            type(module).__name__,
            "the batched ES forward supports Linear, Conv2d, Flatten, Sequential and "
            f"{', '.join(_ACTIVATIONS)} modules",
        )


def spec_from_policy(policy: Any) -> ForwardSpec:
    """Describe an :class:`~es_bench.algos.policies.ESPolicy` as a :class:`ForwardSpec`.

    Args:
        policy: The policy (``features_extractor`` then ``net``).

    Returns:
        The spec, with offsets matching ``parameters_to_vector(policy.parameters())``.

    Raises:
        ConfigError: If the policy uses modules the batched forward cannot express.
    """
    offsets: dict[int, int] = {}
    pos = 0
    for p in policy.parameters():
        offsets[id(p)] = pos
        pos += p.numel()
    ops: list[Op] = []
    _ops_of(policy.features_extractor, offsets, ops)
    _ops_of(policy.net, offsets, ops)
    space = policy.observation_space
    scale = bool(policy.normalize_images and is_image_box(space))
    return ForwardSpec(tuple(ops), pos, tuple(space.shape), scale, int(policy.action_dim))


__all__ = ["Activation", "Conv2d", "Flatten", "ForwardSpec", "Linear", "Op", "spec_from_policy"]
