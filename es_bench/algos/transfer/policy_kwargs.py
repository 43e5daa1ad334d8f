"""The ``policy_kwargs`` that build a DQN or PPO with the ES architecture."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from torch import nn

from es_bench.algos.transfer.source import es_parts
from es_bench.errors import bad_value

if TYPE_CHECKING:
    from es_bench.algos.es_algo import ESAlgo

AlgoName = Literal["DQN", "PPO"]
_ALGOS: tuple[str, ...] = ("DQN", "PPO")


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
    es = es_parts(es_model)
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


__all__ = ["AlgoName", "transfer_policy_kwargs"]
