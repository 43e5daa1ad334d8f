"""Algorithm names in protocols -> classes: ESAlgo, Stable-Baselines3 and sb3-contrib.

``algo: ESAlgo`` is :class:`es_bench.algos.ESAlgo`; ``DQN``, ``PPO``, ``A2C``, ``SAC``, ``TD3``,
``DDPG`` come from Stable-Baselines3; ``ARS``, ``TRPO``, ``QRDQN``, ``TQC``, ``CrossQ``,
``MaskablePPO``, ``RecurrentPPO`` from sb3-contrib; ``package.module:Class`` names any other
SB3-compatible class. Imports are lazy so that validating a protocol stays quick.

Also here: turning YAML values into what the constructors want (``activation_fn: Tanh`` ->
``torch.nn.Tanh``), and checking hyperparameter names against the constructor's signature.

Trust model (docs/security.md): a name resolves only to what its key expects, checked before
anything is called: ``algo`` to a concrete subclass of SB3's ``BaseAlgorithm``, ``policy`` to
one of that class's policy names, ``activation_fn`` (and any ``*_fn``) to a ``torch.nn.Module``
subclass, ``optimizer_class``, ``features_extractor_class``, ``replay_buffer_class`` and
``rollout_buffer_class`` to subclasses of their SB3/torch bases (:data:`KEY_KINDS`). Resolving
``package.module:Class`` imports ``package.module``, as Hydra's ``_target_`` does; es_bench's own
names import only es_bench, SB3 (sb3-contrib for its names) and torch.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import re
import types
from dataclasses import dataclass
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



class NameProblem(ConfigError):
    """A name under a ``*_fn`` / ``*_class`` key that does not resolve to what the key expects.

    Attributes:
        keys: The key path inside the mapping given to :func:`resolve_kwargs` (nested mappings
            add their keys), so a protocol check can point at the exact YAML line.
        problem: What is wrong and how to fix it, without the key path.
    """

    def __init__(self, keys: tuple[str, ...], problem: str) -> None:
        self.keys = keys
        self.problem = problem
        super().__init__(f"{'.'.join(map(str, keys))}: {problem}")


@dataclass(frozen=True)
class Kind:
    """What a key's name must resolve to.

    Attributes:
        base: ``"module:Class"`` of the base class the resolved class must inherit from.
        what: The expectation in words, for messages.
        namespaces: Modules searched for a bare name (``Tanh``), in order.
    """

    base: str
    what: str
    namespaces: tuple[str, ...] = ()


ALGORITHM_KIND = Kind(
    "stable_baselines3.common.base_class:BaseAlgorithm",
    "a Stable-Baselines3 algorithm class (a concrete BaseAlgorithm subclass such as ESAlgo, DQN, PPO)",
)
_TORCH = ("torch.nn", "torch.optim")
_NN_MODULE = Kind("torch.nn:Module", "a torch.nn.Module subclass (e.g. Tanh, ReLU)", _TORCH)

#: Keys whose string values name classes, and what each must be (any other ``*_fn`` key: an
#: ``nn.Module`` subclass; any other ``*_class`` key is refused).
KEY_KINDS: dict[str, Kind] = {
    "activation_fn": _NN_MODULE,
    "optimizer_class": Kind(
        "torch.optim:Optimizer", "a torch.optim.Optimizer subclass (e.g. Adam, RMSprop)", _TORCH
    ),
    "features_extractor_class": Kind(
        "stable_baselines3.common.torch_layers:BaseFeaturesExtractor",
        "an SB3 BaseFeaturesExtractor subclass (e.g. NatureCNN, FlattenExtractor)",
        ("stable_baselines3.common.torch_layers",),
    ),
    "replay_buffer_class": Kind(
        "stable_baselines3.common.buffers:ReplayBuffer",
        "an SB3 ReplayBuffer subclass (e.g. ReplayBuffer, DictReplayBuffer, HerReplayBuffer)",
        ("stable_baselines3.common.buffers", "stable_baselines3.her.her_replay_buffer"),
    ),
    "rollout_buffer_class": Kind(
        "stable_baselines3.common.buffers:RolloutBuffer",
        "an SB3 RolloutBuffer subclass (e.g. RolloutBuffer, DictRolloutBuffer)",
        ("stable_baselines3.common.buffers",),
    ),
}

_ROUTINES = (
    types.FunctionType,
    types.BuiltinFunctionType,
    types.MethodType,
    types.MethodDescriptorType,
    types.WrapperDescriptorType,
    types.MethodWrapperType,
    types.ClassMethodDescriptorType,
)
_TYPE_NAME = type.__dict__["__name__"]  # read a class's name without its metaclass's help
_TYPE_FLAGS = type.__dict__["__flags__"]
_TYPE_MRO = type.__dict__["__mro__"]
_TYPE_DICT = type.__dict__["__dict__"]
_IDENTIFIER_PATH = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(?:\.[A-Za-z_][A-Za-z0-9_]*)*")
_TARGET_FORM = (
    "`package.module:Class` (dotted Python identifiers, no spaces, no leading dots, no `__` parts)"
)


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
    """Import and return the algorithm class for a protocol name, checked before it is used.

    The class must be a concrete subclass of SB3's ``BaseAlgorithm``: anything else
    (``os:system``, ``torch.hub:load``, ``torch.nn:Linear``) is refused without being called.

    Raises:
        ConfigError: If the name is malformed or unknown, its module cannot be imported, or it is
            not an algorithm class.
    """
    if not isinstance(name, str):
        raise ConfigError(f"an algorithm name is a string, got {type(name).__name__}; e.g. algo: DQN")
    name = canonical_name(name)
    obj = import_target(name if ":" in name else ALGORITHMS[name])
    problem = kind_problem(obj, ALGORITHM_KIND)
    if problem is None and _TYPE_FLAGS.__get__(obj) & inspect.TPFLAGS_IS_ABSTRACT:
        problem = "an abstract class"
    if problem is not None:
        raise ConfigError(f"{name!r} is {problem}; `algo` expects {ALGORITHM_KIND.what}")
    return obj


def import_target(target: str) -> Any:
    """Import ``package.module`` and return its attribute ``Class`` (dotted) for ``package.module:Class``.

    Only the module is imported and only attributes are read: nothing is called. The form is
    checked first (dotted identifiers, no ``__`` parts, so no ``..relative`` imports and no
    ``__builtins__`` / ``__class__`` walks). The module's attribute is read as usual (a lazy
    module's ``__getattr__`` may import a submodule); attributes of that attribute
    (``Outer.Inner``) are looked up in the class namespaces along its MRO, so no descriptor,
    ``__getattr__`` or metaclass ``__getattribute__`` runs.

    Raises:
        ConfigError: If the form is wrong, the module cannot be imported or has no such attribute.
    """
    module_name, _, attr = target.partition(":")
    parts = [*module_name.split("."), *attr.split(".")]
    well_formed = all(_IDENTIFIER_PATH.fullmatch(s) for s in (module_name, attr))
    if not well_formed or any(part.startswith("__") for part in parts):
        raise ConfigError(f"{target!r} is not a class name; use {_TARGET_FORM}, e.g. stable_baselines3:DQN")
    module = _import_module(target, module_name)
    first, *rest = attr.split(".")
    try:
        obj = getattr(module, first)
        for part in rest:
            obj = _class_attribute(obj, part)
    except Exception:  # AttributeError, or a module-level __getattr__ failing
        raise ConfigError(
            f"{target!r}: module {module_name!r} has no attribute {attr!r}; check the spelling"
        ) from None
    return obj


def _class_attribute(obj: Any, name: str) -> Any:
    """``obj.name`` for a class ``obj``, read from the namespaces of its MRO (nothing runs)."""
    if not issubclass(type(obj), type):
        raise AttributeError(name)
    for klass in _TYPE_MRO.__get__(obj):
        namespace = _TYPE_DICT.__get__(klass)
        if name in namespace:
            return namespace[name]
    raise AttributeError(name)


def _import_module(target: str, module_name: str) -> Any:
    try:
        return importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(
            f"{target!r} needs module {module_name!r}, which cannot be imported ({_one_line(exc)}); "
            "install it or check the spelling"
        ) from None
    except (Exception, SystemExit) as exc:  # the module itself fails when imported
        raise ConfigError(
            f"{target!r}: importing module {module_name!r} failed ({type(exc).__name__}: "
            f"{_one_line(exc)}); fix that module or name another class"
        ) from None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def kind_problem(obj: Any, kind: Kind) -> str | None:
    """Say what ``obj`` is when it is not a subclass of ``kind.base`` (None when it is).

    Real inheritance only: ``type.__subclasscheck__`` reads the class's MRO and runs no
    ``__subclasscheck__`` / ``__subclasshook__`` of the classes involved; what ``obj`` is comes
    from ``type(obj)``, so no ``__class__`` / ``__getattribute__`` of it runs either.
    """
    base = import_target(kind.base)
    t = type(obj)
    if issubclass(t, type):
        inherits = type.__subclasscheck__(base, obj)
        return None if inherits else f"a class that does not inherit from {base.__name__}"
    if issubclass(t, types.ModuleType):
        return "a module"
    if issubclass(t, _ROUTINES):
        return "a function"
    return f"a value of type {_TYPE_NAME.__get__(t)}"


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


def check_policy(cls: type, policy: Any) -> str | None:
    """Return a problem message unless ``policy`` is one of the class's policy names.

    The runner passes the name to the class, which maps it to its policy class; that class must
    be an SB3 ``BasePolicy`` subclass.
    """
    aliases = getattr(cls, "policy_aliases", None) or {}
    if not isinstance(policy, str):
        return f"a policy is named by a string, got {type(policy).__name__}; e.g. policy: MlpPolicy"
    if policy not in aliases:
        if not aliases:
            return f"{cls.__name__} names no policies (empty policy_aliases); `policy` is passed by name"
        close = difflib.get_close_matches(policy, list(aliases), n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(sorted(aliases))}"
        return f"unknown policy {policy!r} for {cls.__name__}; {hint}"
    policy_kind = Kind("stable_baselines3.common.policies:BasePolicy", "an SB3 BasePolicy subclass")
    problem = kind_problem(aliases[policy], policy_kind)
    if problem is not None:
        return f"{cls.__name__}.policy_aliases[{policy!r}] is {problem}; a policy is {policy_kind.what}"
    return None


def resolve_value(key: str, value: Any, keys: tuple[str, ...] = ()) -> Any:
    """Turn YAML values into constructor values.

    Strings under keys ending in ``_fn`` or ``_class`` name a class of the kind the key expects
    (:data:`KEY_KINDS`): a bare name is looked up in that kind's modules (``activation_fn: Tanh``
    in ``torch.nn``, ``optimizer_class: Adam`` in ``torch.optim``), ``package.module:Class``
    imports ``package.module``. The class is checked against the key's base class and never
    called here. ``None`` (the SB3 default) passes. Nested mappings are resolved recursively;
    other values pass through unchanged.

    Args:
        key: The key of ``value``.
        value: The YAML value.
        keys: The path of the enclosing mappings (for messages).

    Raises:
        NameProblem: If such a name cannot be found or is not of the expected kind.
    """
    path = (*keys, key)
    if isinstance(value, dict):
        return {k: resolve_value(k, v, path) for k, v in value.items()}
    if not isinstance(key, str) or not (key.endswith("_fn") or key.endswith("_class")) or value is None:
        return value
    kind = _kind_of(key, path)
    if isinstance(value, str):
        obj = _resolve_name(value, kind, path)
        what = repr(value)
    elif isinstance(value, type):  # a class given from Python
        obj, what = value, value.__qualname__
    else:
        raise NameProblem(path, f"expects {kind.what} named by a string, got {type(value).__name__}")
    problem = kind_problem(obj, kind)
    if problem is not None:
        raise NameProblem(path, f"{what} is {problem}; {key} expects {kind.what}")
    return obj


def resolve_kwargs(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Apply :func:`resolve_value` to every item of a mapping."""
    return {k: resolve_value(k, v) for k, v in kwargs.items()}


def _kind_of(key: str, path: tuple[str, ...]) -> Kind:
    if key in KEY_KINDS:
        return KEY_KINDS[key]
    if key.endswith("_fn"):
        return _NN_MODULE
    raise NameProblem(
        path,
        f"es_bench does not know which class {key!r} expects, so it resolves no name there; "
        f"keys that take class names: {', '.join(KEY_KINDS)} (and *_fn: a torch.nn.Module subclass)",
    )


def _resolve_name(name: str, kind: Kind, path: tuple[str, ...]) -> Any:
    if ":" in name:
        try:
            return import_target(name)
        except ConfigError as exc:
            raise NameProblem(path, str(exc)) from None
    if not _IDENTIFIER_PATH.fullmatch(name) or "." in name or name.startswith("__"):
        raise NameProblem(path, f"{name!r} is not a class name; give a name such as Tanh or {_TARGET_FORM}")
    for namespace in kind.namespaces:
        module = importlib.import_module(namespace)
        if hasattr(module, name):
            return getattr(module, name)
    modules = [importlib.import_module(ns) for ns in kind.namespaces]
    options = sorted({n for module in modules for n in dir(module) if n[:1].isupper()})
    close = difflib.get_close_matches(name, options, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    where = " or ".join(kind.namespaces) or "es_bench's lookup modules"
    raise NameProblem(path, f"{name!r} is not in {where}; {hint}or give `package.module:Class`")
