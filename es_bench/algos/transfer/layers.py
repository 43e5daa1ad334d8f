"""Layer matching and copying: compare DQN/PPO layers with the ES layers, copy with rollback.

The comparisons name the first mismatching layer with both shapes (as a
:class:`~es_bench.errors.TransferError`); :func:`copy_with_rollback` restores the target if a copy
fails half-way.
"""

from __future__ import annotations

from collections.abc import Callable

import torch as th
from torch import nn

from es_bench.algos.transfer.checks import fail


def _shapes(module: nn.Module) -> dict[str, tuple[int, ...]]:
    return {key: tuple(value.shape) for key, value in module.state_dict().items()}


def layer_mismatch(algo: str, name: str, target: nn.Module | None, source: nn.Module | None) -> str | None:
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


def compare_layer(algo: str, name: str, target: nn.Module | None, source: nn.Module | None) -> None:
    """Raise a TransferError unless ``target`` (in DQN/PPO) and ``source`` (in ES) match."""
    what = layer_mismatch(algo, name, target, source)
    if what is not None:
        raise fail(algo, what)


def _leaves(module: nn.Module) -> list[tuple[str, nn.Module]]:
    """Modules without children, in registration order (the layers a copy has to match)."""
    return [(n, m) for n, m in module.named_modules() if not list(m.children())]


def _is_activation(module: nn.Module | None) -> bool:
    """A parameter-free layer between Linear layers (Tanh, ReLU, SiLU, ...)."""
    return module is not None and not isinstance(module, nn.Linear) and not module.state_dict()


def compare_layer_lists(
    algo: str,
    prefix: str,
    targets: list[tuple[str, nn.Module]],
    sources: list[nn.Module],
    *,
    activations_may_differ: bool = False,
) -> None:
    """Compare layers pairwise in order; a missing layer is named ``<prefix>.<index>``.

    With ``activations_may_differ``, two parameter-free layers at the same position match
    whatever their type (the paper's code put ES weights into a PPO actor with another activation).
    """
    n_target = sum(isinstance(m, nn.Linear) for _, m in targets)
    n_source = sum(isinstance(m, nn.Linear) for m in sources)
    for i in range(max(len(targets), len(sources))):
        name, target = targets[i] if i < len(targets) else (f"{prefix}.{i}", None)
        source = sources[i] if i < len(sources) else None
        if activations_may_differ and _is_activation(target) and _is_activation(source):
            continue
        what = layer_mismatch(algo, name, target, source)
        if what is not None:
            if n_target != n_source:
                plural = "s" if n_target != 1 else ""
                what += f" ({algo}'s {prefix} has {n_target} Linear layer{plural}, ES's {n_source})"
            raise fail(algo, what)


def compare_features_extractor(algo: str, prefix: str, target: nn.Module, source: nn.Module) -> None:
    """Raise unless the ``algo`` features extractor ``target`` matches the ES one, layer by layer."""
    if type(target) is not type(source):
        raise fail(
            algo,
            f"{prefix} is {type(target).__name__} in {algo} but {type(source).__name__} in ES",
        )
    target_dim = getattr(target, "features_dim", None)
    source_dim = getattr(source, "features_dim", None)
    if target_dim != source_dim:
        raise fail(algo, f"{prefix}.features_dim is {target_dim} in {algo} but {source_dim} in ES")
    target_leaves, source_leaves = _leaves(target), _leaves(source)
    if target_leaves == [("", target)]:  # an extractor without sub-layers (FlattenExtractor)
        target_leaves, source_leaves = [], []
    compare_layer_lists(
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
            raise fail(
                algo,
                f"layer {name} ({kind}) has {key} shape {target_shapes.get(key)} in {algo} but "
                f"{source_shapes.get(key)} in ES",
            )


def copy_with_rollback(target: nn.Module, copy_fn: Callable[[], None]) -> None:
    """Run ``copy_fn``; if anything fails half-way, restore ``target``'s state and re-raise."""
    backup = {key: value.detach().clone() for key, value in target.state_dict().items()}
    try:
        with th.no_grad():
            copy_fn()
    except BaseException:
        target.load_state_dict(backup)
        raise


def copy_layers(targets: list[nn.Module], sources: list[nn.Module]) -> None:
    """Load each source layer's weights into the target layer at the same position."""
    assert len(targets) == len(sources)
    for target, source in zip(targets, sources, strict=True):
        target.load_state_dict(source.state_dict())


def reset_optimizer(optimizer: th.optim.Optimizer) -> None:
    """Drop optimizer moments that belonged to the overwritten weights."""
    optimizer.state.clear()


__all__ = [
    "compare_features_extractor",
    "compare_layer",
    "compare_layer_lists",
    "copy_layers",
    "copy_with_rollback",
    "layer_mismatch",
    "reset_optimizer",
]
