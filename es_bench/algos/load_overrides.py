"""What ``ESAlgo.load(path, **overrides)`` does with each keyword: apply it, or refuse it in one line.

A loaded model continues its run (parameters, optimiser moments, random generators,
observation statistics); an override changes how it continues:

* strategy keys (:attr:`PopulationAlgorithm._strategy_keys`: for ``ESAlgo`` ``sigma``,
  ``population_size``, ``antithetic``, ``fitness_shaping``, ``optimizer``, ``momentum``,
  ``beta1``, ``beta2``, ``weight_decay``) rebuild the strategy from its saved state with the new
  values: the mean, the moments, the step count and the noise generator are kept, except that a
  new ``optimizer`` starts from zero moments;
* every other constructor keyword (``learning_rate``, ``episodes_per_candidate``,
  ``max_episode_steps``, ``clip_obs``, ``backend``, ``n_workers``, ``backend_kwargs``,
  ``vectorization_mode``, ``batched_forward``, ``stats_window_size``, ``tensorboard_log``,
  ``verbose``) replaces the saved value and takes effect in the next ``learn``;
* :data:`REFUSED` keys, keys in :data:`MUST_MATCH` given a different value than the saved one,
  and unknown keys raise a :class:`~es_bench.errors.ConfigError` that says what to do instead.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from es_bench.errors import ConfigError

#: Keywords ``load`` never takes, with what to do instead.
REFUSED: dict[str, str] = {
    "seed": "a loaded model continues its saved random generators; for a new seeded run build "
    "ESAlgo(..., seed=...) and copy the weights with model.set_parameters(loaded.get_parameters())",
    "obs_norm_epsilon": "it is part of the saved observation normalisation; build a new ESAlgo to change it",
}
#: Keywords ``load`` takes only with the saved value, with why.
MUST_MATCH: dict[str, str] = {
    "normalize_observations": "the saved policy was trained on observations normalised that way; "
    "build a new ESAlgo to change it",
    "policy_kwargs": "the saved weights fit the saved network; build a new ESAlgo to change it",
}
#: Constructor arguments that are not overrides (``env`` and ``device`` are ``load``'s own).
_NOT_OVERRIDES = ("self", "policy", "env", "device", "_init_setup_model")


def overridable_keys(cls: type) -> tuple[str, ...]:
    """The constructor keywords of ``cls`` that ``cls.load(path, **overrides)`` accepts."""
    names = inspect.signature(cls.__init__).parameters
    return tuple(n for n in names if n not in _NOT_OVERRIDES and n not in REFUSED)


def check_load_overrides(cls: type, overrides: Mapping[str, Any], saved: Mapping[str, Any]) -> None:
    """Refuse the overrides ``cls.load`` cannot apply (see the module docstring).

    Args:
        cls: The algorithm class being loaded.
        overrides: ``load``'s extra keyword arguments.
        saved: The saved fields (plain values), to compare :data:`MUST_MATCH` keys with.

    Raises:
        ConfigError: Naming the first key that cannot be applied and what to do instead.
    """
    accepted = overridable_keys(cls)
    name = cls.__name__
    for key, value in overrides.items():
        if key in REFUSED:
            raise ConfigError(f"invalid {name}.load override {key}={value!r}: {REFUSED[key]}")
        if key in MUST_MATCH and key in saved and value != saved[key]:
            raise ConfigError(
                f"invalid {name}.load override {key}={value!r}: the model was saved with "
                f"{key}={saved[key]!r}; {MUST_MATCH[key]}"
            )
        if key not in accepted:
            raise ConfigError(
                f"invalid {name}.load keyword: got {key!r}; {name}.load takes env, device, "
                f"custom_objects, print_system_info, force_reset and the overrides {', '.join(accepted)}"
            )


__all__ = ["MUST_MATCH", "REFUSED", "check_load_overrides", "overridable_keys"]
