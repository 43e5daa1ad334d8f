"""Every setting that shapes learning in a protocol entry, and where its value came from.

A protocol names only some constructor arguments of an algorithm; the rest are the library's
defaults, silently. :func:`entry_settings` lists them all, in the constructor's order: every
``__init__`` parameter of the algorithm class, the policy keyword arguments that shape the
network (:data:`POLICY_KWARGS`), and the entry keys of the protocol that change what is learned
(``policy``, ``n_envs``, ``vec_normalize.*``, ``pretrain.*`` with the transfer options). Each
:class:`Setting` says whether the protocol gave it (``source="protocol"``), a grid varies it
(``"grid"``), it is a default (``"default"``, ``origin`` naming whose: ``"SB3 default"``,
``"es_bench default"``, ``"es_bench fine-tune default"``), or the pretraining derives it from the
ES entry (``"derived"``: a pretrained model's network is the ES network).

Left out: arguments that do not change what is learned (:data:`NOT_LEARNING`: logging, device,
seed, and ESAlgo's execution settings such as ``backend``, which give the same results), and the
ES phase of a pretrained entry, which is its source entry's listing with the
``pretrain.hyperparams`` overrides (listed).

``es-bench validate`` prints the listing per entry and ``es-bench run`` stores it in the run
directory (:func:`settings_json`, beside the resolved protocol; it is not part of any run id).
Effective values of policy defaults (SB3's ``net_arch=None`` means ``[64, 64]`` for an MLP, ``[]``
after NatureCNN) are read from a policy built on small stand-in spaces.
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from es_bench.protocols.study import algorithm_names as algos
from es_bench.protocols.study.plan import grid_path
from es_bench.protocols.study.schema import AlgorithmEntry, Protocol

#: Constructor parameters that do not change what is learned (not listed).
NOT_LEARNING = frozenset(
    {
        "self",
        "policy",
        "env",
        "policy_kwargs",
        "seed",
        "verbose",
        "tensorboard_log",
        "device",
        "_init_setup_model",
        "stats_window_size",
        # ESAlgo's execution settings: every backend gives the same results for a seed
        "backend",
        "n_workers",
        "backend_kwargs",
        "vectorization_mode",
        "batched_forward",
    }
)

#: Policy keyword arguments listed (the network's shape).
POLICY_KWARGS = ("net_arch", "activation_fn")

#: What a library is called in the listing, by top-level package.
_LIBRARIES = {"stable_baselines3": "SB3", "sb3_contrib": "sb3-contrib", "es_bench": "es_bench"}

_TRANSFER = "es_bench.algos.transfer"
_TRANSFER_FUNCTIONS = {"DQN": "es_to_dqn", "PPO": "es_to_ppo"}
_ES_ALGO = "ESAlgo"
_PROTOCOL_DEFAULT = "es_bench default"
_FINE_TUNE_DEFAULT = "es_bench fine-tune default"


@dataclass(frozen=True)
class Setting:
    """One setting of an entry.

    Attributes:
        name: The setting's path under the entry, as a grid key spells it: ``gamma``,
            ``policy_kwargs.net_arch``, ``n_envs``, ``pretrain.transfer.mode``.
        value: Its value as plain data (classes by name: ``"Tanh"``); for a grid, the list of
            values.
        source: ``"protocol"``, ``"grid"``, ``"default"`` or ``"derived"``.
        origin: Who supplied a default or derived value (``"SB3 default"``,
            ``"from ES entry 'es'"``); empty for protocol and grid values.
    """

    name: str
    value: Any
    source: str
    origin: str = ""

    @property
    def is_default(self) -> bool:
        """Whether the value is a library default the protocol did not state."""
        return self.source == "default"

    def describe(self) -> str:
        """``name=value``, marked when not given: ``gamma=0.99 (SB3 default)``."""
        text = f"{self.name}={format_value(self.value)}"
        if self.source == "protocol":
            return text
        return f"{text} ({'grid' if self.source == 'grid' else self.origin})"

    def to_json(self) -> dict[str, Any]:
        """The setting as a JSON-ready dict."""
        return {"name": self.name, "value": self.value, "source": self.source, "origin": self.origin}


def plain(value: Any) -> Any:
    """``value`` as JSON-ready data: classes and functions by name, tuples as lists."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if inspect.isclass(value) or inspect.isfunction(value):
        module = getattr(value, "__module__", "")
        if module.startswith(("torch.nn", "torch.optim")):
            return value.__name__
        return f"{module}:{value.__qualname__}"
    return repr(value)


def format_value(value: Any) -> str:
    """A value as the listing prints it (strings bare, the rest as Python literals)."""
    if isinstance(value, str):
        return value
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {format_value(v)}" for k, v in value.items()) + "}"
    if isinstance(value, list):
        return "[" + ", ".join(format_value(v) for v in value) + "]"
    return repr(value)


def library_default(obj: Any) -> str:
    """``"SB3 default"``, ``"es_bench default"``, ... for a class or function."""
    top = (getattr(obj, "__module__", "") or "").split(".")[0]
    return f"{_LIBRARIES.get(top, top or 'library')} default"


def constructor_defaults(cls: type) -> list[tuple[str, Any]]:
    """The learning parameters of ``cls.__init__`` with their defaults, in signature order.

    Parameters in :data:`NOT_LEARNING`, ``*args``/``**kwargs`` and parameters without a default
    are left out.
    """
    out = []
    for p in inspect.signature(cls.__init__).parameters.values():
        if p.name in NOT_LEARNING or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        if p.default is not inspect.Parameter.empty:
            out.append((p.name, p.default))
    return out


def _policy_class(cls: type, policy: str) -> type | None:
    aliases = getattr(cls, "policy_aliases", None) or {}
    policy_cls = aliases.get(policy)
    return policy_cls if inspect.isclass(policy_cls) else None


_BUILT: dict[tuple[type, str], dict[str, Any]] = {}


class _NoOptimizer:
    """Stands in for the optimizer of a policy built only to read its settings."""

    def __init__(self, params: Any, **kwargs: Any) -> None:
        del params, kwargs


def policy_defaults(cls: type, policy: str, policy_kwargs: dict[str, Any] | None = None) -> dict[str, Any]:
    """The values the policy uses for :data:`POLICY_KWARGS` when they are not given.

    The policy class is built on stand-in spaces (a 4-float Box, or 4 x 84 x 84 uint8 images
    for a NatureCNN extractor; a Discrete or else a Box action space) with the given
    ``policy_kwargs`` other than :data:`POLICY_KWARGS`, and its attributes are read, so
    ``net_arch=None`` shows as what the policy builds. The global torch RNG is left as it was.
    When the policy cannot be built that way, the ``__init__`` defaults are returned.

    Args:
        cls: The algorithm class.
        policy: The policy name (``MlpPolicy``, ``CnnPolicy``).
        policy_kwargs: The entry's policy kwargs (YAML values).

    Returns:
        ``{name: value}`` for the names of :data:`POLICY_KWARGS` the policy has.
    """
    policy_cls = _policy_class(cls, policy)
    if policy_cls is None:
        return {}
    params = inspect.signature(policy_cls.__init__).parameters
    signature = {n: params[n].default for n in POLICY_KWARGS if n in params}
    extra = {k: v for k, v in (policy_kwargs or {}).items() if k not in POLICY_KWARGS}
    key = (policy_cls, repr(sorted(extra.items())))
    if key not in _BUILT:
        _BUILT[key] = {**signature, **_built_values(policy_cls, params, extra)}
    return dict(_BUILT[key])


def _built_values(policy_cls: type, params: Any, extra: dict[str, Any]) -> dict[str, Any]:
    try:
        import numpy as np
        import torch
        from gymnasium import spaces

        kwargs = algos.resolve_kwargs(extra)
        default_extractor = getattr(params.get("features_extractor_class"), "default", None)
        extractor = kwargs.get("features_extractor_class", default_extractor)
        image = inspect.isclass(extractor) and any(c.__name__ == "NatureCNN" for c in extractor.__mro__)
        obs = spaces.Box(0, 255, (4, 84, 84), np.uint8) if image else spaces.Box(-1.0, 1.0, (4,), np.float32)
    except Exception:  # no stand-in spaces: fall back to the signature
        return {}
    if "optimizer_class" in params:  # a real torch optimizer imports torch._dynamo (seconds)
        kwargs["optimizer_class"] = _NoOptimizer
        kwargs.pop("optimizer_kwargs", None)
    for action in (spaces.Discrete(2), spaces.Box(-1.0, 1.0, (1,), np.float32)):
        try:
            with torch.random.fork_rng(devices=[]):
                built = policy_cls(obs, action, lambda _: 0.0, **kwargs)
        except Exception:  # this policy needs other spaces: try the next
            continue
        return {n: getattr(built, n) for n in POLICY_KWARGS if hasattr(built, n)}
    return {}


def list_settings(
    cls: type,
    hyperparams: dict[str, Any],
    policy: str = "MlpPolicy",
    policy_kwargs: dict[str, Any] | None = None,
    *,
    defaults: dict[str, tuple[Any, str]] | None = None,
    derived_policy_kwargs: dict[str, tuple[Any, str]] | None = None,
) -> list[Setting]:
    """The learning settings of ``cls(policy, env, **hyperparams, policy_kwargs=...)``.

    Args:
        cls: The algorithm class.
        hyperparams: The constructor arguments given (YAML values).
        policy: The policy name.
        policy_kwargs: The policy kwargs given (YAML values).
        defaults: Defaults that replace the class's own, ``{name: (value, origin)}`` (the
            fine-tuning defaults of a pretrained DQN).
        derived_policy_kwargs: Policy kwargs set by someone other than the protocol when not
            given, ``{name: (value, origin)}`` (a pretrained model's network).

    Returns:
        Constructor arguments in signature order (then given names the signature does not
        list, for classes taking ``**kwargs``), then the policy kwargs.
    """
    given_policy_kwargs = policy_kwargs or {}
    defaults = defaults or {}
    derived = derived_policy_kwargs or {}
    out: list[Setting] = []
    known = set(inspect.signature(cls.__init__).parameters)
    for name, default in constructor_defaults(cls):
        if name in hyperparams:
            out.append(Setting(name, plain(hyperparams[name]), "protocol"))
        elif name in defaults:
            value, origin = defaults[name]
            out.append(Setting(name, plain(value), "default", origin))
        else:
            out.append(Setting(name, plain(default), "default", library_default(cls)))
    out += [Setting(k, plain(v), "protocol") for k, v in hyperparams.items() if k not in known]
    policy_cls = _policy_class(cls, policy)
    built = policy_defaults(cls, policy, given_policy_kwargs)
    for name in POLICY_KWARGS:
        key = f"policy_kwargs.{name}"
        if name in given_policy_kwargs:
            out.append(Setting(key, plain(given_policy_kwargs[name]), "protocol"))
        elif name in derived:
            value, origin = derived[name]
            out.append(Setting(key, plain(value), "derived", origin))
        elif name in built:
            out.append(Setting(key, plain(built[name]), "default", library_default(policy_cls)))
    return out


def _field(model: Any, name: str, path: str) -> Setting:
    value = getattr(model, name)
    if name in model.model_fields_set:
        return Setting(path, plain(value), "protocol")
    return Setting(path, plain(value), "default", _PROTOCOL_DEFAULT)


def _transfer_function(algo: str) -> Callable[..., Any] | None:
    name = _TRANSFER_FUNCTIONS.get(algo)
    if name is None:
        return None
    try:
        return getattr(importlib.import_module(_TRANSFER), name, None)
    except ImportError:
        return None


def _transfer_defaults() -> dict[str, tuple[Any, str]]:
    try:
        fine_tune = importlib.import_module(_TRANSFER).fine_tune_dqn_defaults
    except (ImportError, AttributeError):
        return {}
    return {k: (v, _FINE_TUNE_DEFAULT) for k, v in fine_tune().items()}


def _es_network(protocol: Protocol, source: str, target: str) -> dict[str, tuple[Any, str]]:
    """The policy kwargs a pretrained ``target`` gets from the ES entry ``source``."""
    src = protocol.algorithms[source]
    es_cls = algos.resolve_algorithm(src.algo)
    values = {**policy_defaults(es_cls, src.policy, src.policy_kwargs), **src.policy_kwargs}
    origin = f"from ES entry {source!r}"
    out: dict[str, tuple[Any, str]] = {}
    if "net_arch" in values:
        hidden = values["net_arch"]
        out["net_arch"] = ({"pi": hidden, "vf": hidden} if target == "PPO" else hidden, origin)
    if "activation_fn" in values:
        out["activation_fn"] = (values["activation_fn"], origin)
    return out


def _pretrain_settings(entry: AlgorithmEntry) -> list[Setting]:
    pre = entry.pretrain
    assert pre is not None
    out = [Setting(f"pretrain.hyperparams.{k}", plain(v), "protocol") for k, v in pre.hyperparams.items()]
    names = ["counts_toward_budget"]
    if entry.algo == "DQN":
        names = ["fine_tune_defaults", "prefill_steps", *names]
        if pre.prefill_steps:
            names.insert(2, "prefill_epsilon")
    out += [_field(pre, n, f"pretrain.{n}") for n in names]
    func = _transfer_function(entry.algo)
    if func is not None:
        params = list(inspect.signature(func).parameters.values())[2:]
        for p in params:
            if p.name == "env" or p.default is inspect.Parameter.empty:
                continue
            path = f"pretrain.transfer.{p.name}"
            if p.name in pre.transfer:
                out.append(Setting(path, plain(pre.transfer[p.name]), "protocol"))
            else:
                out.append(Setting(path, plain(p.default), "default", library_default(func)))
    return out


def _mark_grid(settings: list[Setting], entry: AlgorithmEntry) -> list[Setting]:
    out = list(settings)
    for key, values in entry.grid.items():
        path = grid_path(key)
        name = path[-1] if path[0] == "hyperparams" and len(path) == 2 else ".".join(path)
        grid = Setting(name, plain(values), "grid")
        index = next((i for i, s in enumerate(out) if s.name == name), None)
        if index is None:
            out.append(grid)
        else:
            out[index] = grid
    return out


def entry_settings(protocol: Protocol, name: str) -> list[Setting]:
    """Every learning setting of the entry ``name`` of a checked protocol.

    Args:
        protocol: A loaded (and checked) protocol.
        name: The entry's name.

    Returns:
        ``policy``, the constructor arguments and policy kwargs (:func:`list_settings`), then
        ``n_envs`` and ``vec_normalize.*`` (SB3 algorithms) and ``pretrain.*`` (pretrained
        entries); grid keys show their grid values.

    Raises:
        ConfigError: If the entry's algorithm cannot be imported.
    """
    entry = protocol.algorithms[name]
    cls = algos.resolve_algorithm(entry.algo)
    algo = algos.canonical_name(entry.algo)
    defaults: dict[str, tuple[Any, str]] = {}
    derived: dict[str, tuple[Any, str]] = {}
    pre = entry.pretrain
    if pre is not None:
        if algo == "DQN" and pre.fine_tune_defaults:
            defaults = _transfer_defaults()
        if pre.source in protocol.algorithms:
            derived = _es_network(protocol, pre.source, algo)
    out = [_field(entry, "policy", "policy")]
    out += list_settings(
        cls,
        entry.hyperparams,
        entry.policy,
        entry.policy_kwargs,
        defaults=defaults,
        derived_policy_kwargs=derived,
    )
    if algo != _ES_ALGO:
        out.append(_field(entry, "n_envs", "n_envs"))
        if entry.vec_normalize is not None:
            vn = entry.vec_normalize
            out += [_field(vn, n, f"vec_normalize.{n}") for n in type(vn).model_fields]
    if pre is not None:
        out += _pretrain_settings(entry)
    return _mark_grid(out, entry)


def protocol_settings(protocol: Protocol) -> dict[str, list[Setting]]:
    """:func:`entry_settings` of every entry, in protocol order."""
    return {name: entry_settings(protocol, name) for name in protocol.algorithms}


def settings_json(protocol: Protocol) -> dict[str, list[dict[str, Any]]]:
    """:func:`protocol_settings` as JSON-ready data (what ``es-bench run`` stores)."""
    return {name: [s.to_json() for s in settings] for name, settings in protocol_settings(protocol).items()}


def wrap_settings(settings: list[Setting], width: int = 100, indent: str = "    ") -> list[str]:
    """The settings as comma-separated lines of at most ``width`` characters (never splitting one)."""
    lines: list[str] = []
    line = indent
    items = [s.describe() for s in settings]
    for i, item in enumerate(items):
        piece = item + ("," if i < len(items) - 1 else "")
        if line.strip() and len(line) + 1 + len(piece) > width:
            lines.append(line.rstrip())
            line = indent
        line += ("" if not line.strip() else " ") + piece
    if line.strip():
        lines.append(line.rstrip())
    return lines


__all__ = [
    "NOT_LEARNING",
    "POLICY_KWARGS",
    "Setting",
    "constructor_defaults",
    "entry_settings",
    "format_value",
    "library_default",
    "list_settings",
    "plain",
    "policy_defaults",
    "protocol_settings",
    "settings_json",
    "wrap_settings",
]
