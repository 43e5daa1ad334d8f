"""Algorithm names in protocols -> classes: ESAlgo, Stable-Baselines3 and sb3-contrib.

``algo: ESAlgo`` is :class:`es_bench.algos.ESAlgo`; ``DQN``, ``PPO``, ``A2C``, ``SAC``, ``TD3``,
``DDPG`` come from Stable-Baselines3; ``ARS``, ``TRPO``, ``QRDQN``, ``TQC``, ``CrossQ``,
``MaskablePPO``, ``RecurrentPPO`` from sb3-contrib; ``package.module:Class`` names any other
SB3-compatible class. Imports are lazy so that validating a protocol stays quick.

Also here: turning YAML values into what the constructors want (``activation_fn: Tanh`` ->
``torch.nn.Tanh``), and checking hyperparameter names against the constructor's signature.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
from typing import Any

from es_bench.errors import ConfigError

_SB3 = ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3")
_CONTRIB = ("ARS", "CrossQ", "MaskablePPO", "QRDQN", "RecurrentPPO", "TQC", "TRPO")

#: Algorithm name -> "module:attribute".
ALGORITHMS: dict[str, str] = {
    "ESAlgo": "es_bench.algos:ESAlgo",
    **{name: f"stable_baselines3:{name}" for name in _SB3},
    **{name: f"sb3_contrib:{name}" for name in _CONTRIB},
}

#: Constructor arguments the runner sets itself (the protocol has its own keys for them).
RESERVED = {
    "policy": "set the entry's `policy` key instead",
    "env": "the runner builds the env from `env` (and the entry's `n_envs`, `env_kwargs`)",
    "seed": "seeds come from the protocol's top-level `seeds`",
    "policy_kwargs": "use the entry's `policy_kwargs` key",
    "verbose": "the runner shows its own progress",
    "tensorboard_log": "results go to the run directory's store",
    "_init_setup_model": "internal to SB3",
}

_TORCH_NAMESPACES = ("torch.nn", "torch.optim")


def algorithm_names() -> list[str]:
    """Every algorithm name a protocol may use (besides ``module:Class``)."""
    return sorted(ALGORITHMS)


def canonical_name(name: str) -> str:
    """Return the canonical spelling of ``name`` (``"dqn"`` -> ``"DQN"``).

    Raises:
        ConfigError: If the name is unknown, with a did-you-mean suggestion.
    """
    if name in ALGORITHMS or ":" in name:
        return name
    lower = {k.lower(): k for k in ALGORITHMS}
    if name.lower() in lower:
        return lower[name.lower()]
    close = difflib.get_close_matches(name.lower(), list(lower), n=1, cutoff=0.5)
    hint = f"did you mean {lower[close[0]]!r}? " if close else ""
    raise ConfigError(
        f"unknown algorithm {name!r}; {hint}known: {', '.join(algorithm_names())} (or `package.module:Class`)"
    )


def resolve_algorithm(name: str) -> type:
    """Import and return the algorithm class for a protocol name.

    Raises:
        ConfigError: If the name is unknown or its package cannot be imported.
    """
    name = canonical_name(name)
    target = ALGORITHMS.get(name, name)
    module_name, _, attr = target.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(
            f"algorithm {name!r} needs module {module_name!r}, which cannot be imported ({exc}); "
            "install it or pick another algorithm"
        ) from None
    cls = getattr(module, attr, None)
    if cls is None:
        raise ConfigError(
            f"algorithm {name!r}: module {module_name!r} has no attribute {attr!r}; "
            "check the spelling (package.module:Class) or pick another algorithm"
        )
    return cls


def constructor_parameters(cls: type) -> tuple[set[str], bool]:
    """The keyword parameters of ``cls.__init__`` and whether it takes ``**kwargs``."""
    sig = inspect.signature(cls.__init__)
    names = {p.name for p in sig.parameters.values() if p.name != "self"}
    var_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in sig.parameters.values())
    return names, var_kw


def check_hyperparams(cls: type, hyperparams: dict[str, Any]) -> list[tuple[str, str]]:
    """Check hyperparameter names against the constructor of ``cls``.

    Returns:
        ``(key, problem)`` pairs, empty when all names are accepted.
    """
    names, var_kw = constructor_parameters(cls)
    problems = []
    for key in hyperparams:
        if key in RESERVED:
            problems.append((key, f"{key!r} is not a hyperparameter here; {RESERVED[key]}"))
        elif key not in names and not var_kw:
            allowed = sorted(n for n in names if n not in RESERVED and not n.startswith("_"))
            close = difflib.get_close_matches(key, allowed, n=1, cutoff=0.6)
            hint = f"did you mean {close[0]!r}?" if close else f"accepted: {', '.join(allowed)}"
            problems.append((key, f"unknown hyperparameter of {cls.__name__}; {hint}"))
    return problems


def check_policy(cls: type, policy: str) -> str | None:
    """Return a problem message if ``policy`` is not one of the class's policy aliases."""
    aliases = getattr(cls, "policy_aliases", None)
    if not aliases or policy in aliases:
        return None
    close = difflib.get_close_matches(policy, list(aliases), n=1)
    hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(sorted(aliases))}"
    return f"unknown policy {policy!r} for {cls.__name__}; {hint}"


def resolve_value(key: str, value: Any) -> Any:
    """Turn YAML values into constructor values.

    Strings under keys ending in ``_fn`` or ``_class`` name a ``torch.nn`` / ``torch.optim``
    attribute (``activation_fn: Tanh``, ``optimizer_class: Adam``) or ``module:attr``. Nested
    mappings are resolved recursively. Other values pass through unchanged.

    Raises:
        ConfigError: If such a name cannot be found.
    """
    if isinstance(value, dict):
        return {k: resolve_value(k, v) for k, v in value.items()}
    if isinstance(value, str) and (key.endswith("_fn") or key.endswith("_class")):
        return _import_name(key, value)
    return value


def resolve_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Apply :func:`resolve_value` to every item of a mapping."""
    return {k: resolve_value(k, v) for k, v in kwargs.items()}


def _import_name(key: str, name: str) -> Any:
    if ":" in name:
        module_name, _, attr = name.partition(":")
        try:
            return getattr(importlib.import_module(module_name), attr)
        except (ImportError, AttributeError):
            raise ConfigError(f"{key}: cannot import {name!r}; check the spelling") from None
    for ns in _TORCH_NAMESPACES:
        module = importlib.import_module(ns)
        if hasattr(module, name):
            return getattr(module, name)
    module = importlib.import_module("torch.nn")
    options = [n for n in dir(module) if n[:1].isupper()]
    close = difflib.get_close_matches(name, options, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise ConfigError(
        f"{key}: {name!r} is not in torch.nn or torch.optim; {hint}or give `package.module:attr`"
    )
