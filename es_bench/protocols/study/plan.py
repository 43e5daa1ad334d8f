"""Expand a protocol into runs: entries x grid points x seeds, each with a stable id.

A :class:`RunSpec` is everything one run needs, in plain picklable values, so that it can be
sent to a worker process. Its ``run_id`` is a hash of :meth:`RunSpec.config` (the resolved
configuration: env, algorithm, hyperparameters after the grid, pretraining, seed, budget,
evaluation), so the same protocol always gives the same ids and a rerun can tell which runs
are already done.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Any

from es_bench.errors import ConfigError, EsBenchError
from es_bench.protocols.study.algorithm_names import canonical_name
from es_bench.protocols.study.schema import AlgorithmEntry, Protocol

#: Grid keys that address something other than ``hyperparams`` (dotted paths into the entry).
GRID_ROOTS = ("hyperparams", "policy_kwargs", "env_kwargs", "n_envs", "pretrain", "policy")
ID_LENGTH = 12
#: RunSpec fields that are not part of a run's identity (not hashed into its id).
_NOT_IDENTITY = (
    "run_id", "label", "grid_index", "grid_point", "thresholds", "save_models", "trivial_return",
    "tensorboard",
)


@dataclass(frozen=True)
class PretrainSpec:
    """The ES phase of a pretrained run (resolved from the source entry)."""

    source: str
    algo: str
    policy: str
    hyperparams: dict[str, Any]
    policy_kwargs: dict[str, Any]
    env_kwargs: dict[str, Any]
    timesteps: int | None
    seconds: float | None
    transfer: dict[str, Any]
    fine_tune_defaults: bool
    prefill_steps: int
    counts_toward_budget: bool
    prefill_epsilon: float | None = None


@dataclass(frozen=True)
class RunSpec:
    """One run, fully resolved.

    Attributes:
        run_id: Hash of :meth:`config`.
        label: Human-readable name, e.g. ``"es[sigma=0.1] seed=0"``.
        entry: The algorithm entry's name.
        seed: The run's seed.
        grid_index: Index of the grid point in the entry's grid (0 without a grid).
        grid_point: The grid values of this run, by grid key.
        env_id: Gymnasium id.
        env_kwargs: ``gym.make`` kwargs of the training env.
        eval_env_kwargs: ``gym.make`` kwargs of the evaluation env.
        algo: Algorithm name.
        policy: Policy name.
        hyperparams: Constructor keyword arguments (YAML values, not yet resolved).
        policy_kwargs: Policy keyword arguments (YAML values).
        n_envs: Number of training envs (SB3 VecEnv).
        vec_normalize: VecNormalize kwargs, or None.
        pretrain: The ES phase, or None.
        budget_timesteps: Env-step budget (None: only seconds).
        budget_seconds: Training-seconds budget (None: only steps).
        eval: The evaluation schedule (``EvalSchedule.config()``: without the unset geometric keys).
        thresholds: ``(fraction, threshold return)`` pairs.
        save_models: Save the final model in the run directory.
        trivial_return: The env's trivial-policy return (recorded beside each threshold, so
            the tables can mark thresholds a trivial policy already reaches), or None.
        tensorboard: Write SB3 TensorBoard event files under ``RUN_DIR/tensorboard/<run_id>/``
            (``executor.tensorboard``; not part of the run's identity).
        trial: For a run of a ``search:`` trial, ``{"number": n, "search": hash}`` (the hash of
            the search without its trial count, :func:`search_hash`); None otherwise (and then
            left out of the configuration, so the ids of every other run stay as they were).
    """

    run_id: str
    label: str
    entry: str
    seed: int
    grid_index: int
    grid_point: dict[str, Any]
    env_id: str
    env_kwargs: dict[str, Any]
    eval_env_kwargs: dict[str, Any]
    algo: str
    policy: str
    hyperparams: dict[str, Any]
    policy_kwargs: dict[str, Any]
    n_envs: int
    vec_normalize: dict[str, Any] | None
    pretrain: PretrainSpec | None
    budget_timesteps: int | None
    budget_seconds: float | None
    eval: dict[str, Any]
    thresholds: tuple[tuple[float, float], ...] = field(default=())
    save_models: bool = False
    trivial_return: float | None = None
    tensorboard: bool = False
    trial: dict[str, Any] | None = None

    def config(self) -> dict[str, Any]:
        """The resolved configuration that identifies the run (hashed into ``run_id``)."""
        d = {f.name: plain_copy(getattr(self, f.name)) for f in fields(self) if f.name not in _NOT_IDENTITY}
        if d["trial"] is None:
            del d["trial"]  # not a search trial: the ids of protocols written before searches stay
        if d["pretrain"] is not None and d["pretrain"]["prefill_epsilon"] is None:
            d["pretrain"].pop("prefill_epsilon")  # unset: the ids of protocols written before it stay
        return d


_SCALARS = (str, int, float, bool, type(None))


def plain_copy(value: Any) -> Any:
    """A deep copy of YAML-like data, dataclasses turned into dicts: what ``dataclasses.asdict`` makes.

    Several times quicker than ``copy.deepcopy``/``asdict`` on the dicts, lists and scalars a
    protocol holds (a 10,000-run expansion copies every run's configuration).
    """
    if type(value) in _SCALARS:
        return value
    if isinstance(value, dict):
        return {plain_copy(k): plain_copy(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain_copy(v) for v in value]
    if isinstance(value, tuple):
        return tuple(plain_copy(v) for v in value)
    if is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain_copy(getattr(value, f.name)) for f in fields(value)}
    return copy.deepcopy(value)


def _canonical_json(data: Any) -> str:
    return json.dumps(data, sort_keys=True, separators=(",", ":"), default=repr)


def stable_hash(data: Any, length: int = ID_LENGTH) -> str:
    """Short sha256 of the canonical JSON of ``data``."""
    return hashlib.sha256(_canonical_json(data).encode()).hexdigest()[:length]


def seed_hashes(config: dict[str, Any], seeds: list[int], length: int = ID_LENGTH) -> list[str]:
    """``stable_hash({**config, "seed": s})`` for each seed, the JSON written once for all of them.

    The JSON of a seed's configuration is that of the others with another integer at ``"seed"``,
    so it is written once with a marker there and the marker replaced per seed (a configuration
    that holds the marker text elsewhere is hashed one by one).
    """
    text = _canonical_json({**config, "seed": _SEED_MARK})
    quoted = json.dumps(_SEED_MARK)
    if text.count(quoted) != 1:
        return [stable_hash({**config, "seed": seed}, length) for seed in seeds]
    head, tail = text.split(quoted)
    return [hashlib.sha256(f"{head}{int(seed)}{tail}".encode()).hexdigest()[:length] for seed in seeds]


_SEED_MARK = "\x00es_bench seed\x00"


def grid_path(key: str) -> tuple[str, ...]:
    """The dotted path a grid key addresses in its entry (plain names are hyperparameters)."""
    parts = tuple(key.split("."))
    if parts[0] in GRID_ROOTS:
        return parts
    return ("hyperparams", *parts)


def apply_grid_point(entry: dict[str, Any], point: dict[str, Any]) -> dict[str, Any]:
    """Return an entry (as a dict) with grid values set at their paths, and without its grid.

    The mappings along each path are copied and the rest is shared with ``entry``, which is
    never changed: a grid point costs the length of its paths, not the size of its entry.

    Raises:
        ConfigError: If a path runs through a value that is not a mapping (``policy.x``).
    """
    out = {key: value for key, value in entry.items() if key != "grid"}
    for key, value in point.items():
        path = grid_path(key)
        node = out
        for part in path[:-1]:
            child = node.get(part)
            if child is not None and not isinstance(child, dict):
                raise ConfigError(
                    f"grid key {key!r} goes through {part!r}, which holds {child!r}, not a mapping; "
                    f"name one value (e.g. {part} itself, or hyperparams.<name>)"
                )
            node[part] = child = {} if child is None else dict(child)
            node = child
        node[path[-1]] = value
    return out


def count_runs(protocol: Protocol) -> dict[str, int]:
    """Runs per entry (grid points x seeds), from the lengths alone: no run or grid point is built.

    A protocol over :data:`~es_bench.protocols.study.schema.MAX_RUNS` in all is refused when it
    is loaded (:func:`es_bench.protocols.study.checks.check_run_count`).
    """
    entries = protocol.algorithms.items()
    return {name: _points(entry) * len(entry_seeds(protocol, entry)) for name, entry in entries}


def _points(entry: AlgorithmEntry) -> int:
    """An entry's configurations: its grid points, or its search's trials."""
    if entry.search is not None:
        return entry.search.trials
    return math.prod(len(values) for values in entry.grid.values())


def entry_seeds(protocol: Protocol, entry: AlgorithmEntry) -> list[int]:
    """The seeds an entry's configurations run on: a search's own ``seeds``, else the protocol's."""
    if entry.search is not None and entry.search.seeds is not None:
        return entry.search.seeds
    return protocol.seeds


def count_values(data: Any) -> int:
    """The number of values (scalars, lists, mappings) in YAML-like data."""
    if isinstance(data, dict):
        return 1 + sum(count_values(v) for v in data.values())
    if isinstance(data, list | tuple):
        return 1 + sum(count_values(v) for v in data)
    return 1


def count_point_values(protocol: Protocol) -> dict[str, int]:
    """Per entry, the values its grid points' configurations hold: grid points x the entry's values."""
    out = {}
    for name, entry in protocol.algorithms.items():
        out[name] = _points(entry) * count_values(entry.model_dump(by_alias=True, exclude={"grid", "search"}))
    return out


def grid_points(entry: AlgorithmEntry) -> list[dict[str, Any]]:
    """The cartesian product of an entry's grid, in YAML key order ([{}] without a grid)."""
    if not entry.grid:
        return [{}]
    keys = list(entry.grid)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*entry.grid.values())]


def _reference(protocol: Protocol) -> tuple[float, float, float | None]:
    """``(random, optimal, trivial)`` of the protocol's threshold reference.

    Raises:
        ConfigError: If ``reference: env`` and the env has no reference scores.
    """
    ref = protocol.threshold.reference
    if ref is not None:
        return ref.random, ref.optimal, ref.trivial
    from es_bench.envs import reference_scores
    from es_bench.protocols.study.envs import make_id

    scores = reference_scores(make_id(protocol.env.id))  # es_bench's env's, not another package's
    trivial = scores.trivial if math.isfinite(scores.trivial) else None
    return scores.random, scores.optimal, trivial


def threshold_value(definition: str, fraction: float, random: float, optimal: float) -> float:
    """The threshold return of one fraction under a definition.

    Args:
        definition: ``"random_offset"`` (``random + fraction * (optimal - random)``) or
            ``"paper"`` (``fraction * optimal``, the paper's "X% of the optimal reward").
        fraction: The level, in (0, 1].
        random: The random-policy return.
        optimal: The optimal return.

    Returns:
        The return a run must reach.
    """
    if definition == "paper":
        return fraction * optimal
    return random + fraction * (optimal - random)


def resolve_thresholds(protocol: Protocol) -> tuple[tuple[float, float], ...]:
    """The protocol's thresholds as ``(fraction, return)`` pairs, by its ``threshold.definition``.

    Raises:
        ConfigError: If ``reference: env`` and the env has no reference scores, or if
            ``definition: paper`` meets an optimal return that is not positive.
    """
    random, optimal, _ = _reference(protocol)
    definition = protocol.threshold.definition
    if definition == "paper" and not optimal > 0:
        raise ConfigError(
            f"definition: paper takes fraction x optimal, which needs a positive optimal return, "
            f"got optimal {optimal:g}; use definition: random_offset for this env"
        )
    return tuple(
        (f, threshold_value(definition, f, random, optimal)) for f in protocol.threshold.fractions
    )


def resolve_trivial(protocol: Protocol) -> float | None:
    """The trivial-policy return the thresholds are compared with (None when unknown).

    It comes from the explicit ``reference: {..., trivial: T}``, or from the env's reference
    scores (``ReferenceScores.trivial``: never flap, stand still, zero action, random Breakout).
    """
    try:
        return _reference(protocol)[2]
    except EsBenchError:
        return None


def _label(entry_name: str, point: dict[str, Any], seed: int) -> str:
    if not point:
        return f"{entry_name} seed={seed}"
    inner = ",".join(f"{k}={v}" for k, v in point.items())
    return f"{entry_name}[{inner}] seed={seed}"


def expand(protocol: Protocol, thresholds: tuple[tuple[float, float], ...] = ()) -> list[RunSpec]:
    """Expand a protocol into its runs, in protocol order (entry, grid point, seed).

    Args:
        protocol: A validated (and checked) protocol.
        thresholds: Resolved thresholds (see :func:`resolve_thresholds`), copied into each run.

    Returns:
        One RunSpec per (entry, grid point, seed).
    """
    runs: list[RunSpec] = []
    trivial = resolve_trivial(protocol) if thresholds else None
    for name, entry in protocol.algorithms.items():
        if entry.search is not None:
            continue  # its runs are its search's trials, made one at a time (see trial_runs)
        base = entry.model_dump(by_alias=True)
        for gi, point in enumerate(grid_points(entry)):
            resolved = AlgorithmEntry.model_validate(apply_grid_point(base, point))
            template = _point_spec(protocol, name, gi, point, resolved, thresholds, trivial)
            # the configurations of a point's runs differ in the seed alone: made once, hashed per seed
            ids = seed_hashes(template.config(), protocol.seeds)
            label = resolved.label or name
            runs.extend(
                _seeded(template, seed, _label(label, point, seed), run_id)
                for seed, run_id in zip(protocol.seeds, ids, strict=True)
            )
    return runs


def search_hash(entry: AlgorithmEntry) -> str:
    """Hash of an entry's search without its trial count: a trial's runs carry it in their ids.

    So raising ``trials`` keeps the finished trials, and any other change to the search (space,
    sampler, seed, objective, seeds) starts a new one.
    """
    assert entry.search is not None
    return stable_hash(entry.search.model_dump(exclude={"trials"}))


def _trial_label(name: str, number: int, point: dict[str, Any], seed: int) -> str:
    values = ",".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in point.items())
    return f"{name}[trial={number},{values}] seed={seed}"


def trial_runs(
    protocol: Protocol,
    name: str,
    number: int,
    point: dict[str, Any],
    thresholds: tuple[tuple[float, float], ...] = (),
) -> list[RunSpec]:
    """The runs of one search trial: the entry with the trial's values applied like a grid point.

    Args:
        protocol: A validated (and checked) protocol.
        name: An entry with a ``search:``.
        number: The trial's number (0, 1, ...): its runs' ``grid_index``.
        point: The trial's values, by search key (dotted paths, as grid keys).
        thresholds: Resolved thresholds (see :func:`resolve_thresholds`).

    Returns:
        One RunSpec per seed of the search (:func:`entry_seeds`), in seed order.
    """
    entry = protocol.algorithms[name]
    base = entry.model_dump(by_alias=True, exclude={"search"})
    resolved = AlgorithmEntry.model_validate(apply_grid_point(base, point))
    trivial = resolve_trivial(protocol) if thresholds else None
    template = replace(
        _point_spec(protocol, name, number, point, resolved, thresholds, trivial),
        trial={"number": number, "search": search_hash(entry)},
    )
    seeds = entry_seeds(protocol, entry)
    ids = seed_hashes(template.config(), seeds)
    label = resolved.label or name
    return [
        _seeded(template, seed, _trial_label(label, number, point, seed), run_id)
        for seed, run_id in zip(seeds, ids, strict=True)
    ]


def _seeded(template: RunSpec, seed: int, label: str, run_id: str) -> RunSpec:
    """One seed's run of a grid point, with mappings of its own (as each run always had)."""
    return replace(
        template,
        run_id=run_id,
        seed=seed,
        label=label,
        env_kwargs=dict(template.env_kwargs),
        eval_env_kwargs=dict(template.eval_env_kwargs),
        hyperparams=dict(template.hyperparams),
        policy_kwargs=dict(template.policy_kwargs),
        vec_normalize=None if template.vec_normalize is None else dict(template.vec_normalize),
        eval=dict(template.eval),
    )


def _pretrain_spec(protocol: Protocol, resolved: AlgorithmEntry) -> PretrainSpec | None:
    """The ES phase of a pretrained grid point, resolved from its source entry (None without one)."""
    pre = resolved.pretrain
    if pre is None:
        return None
    src = protocol.algorithms[pre.source]
    return PretrainSpec(
        source=pre.source,
        algo=canonical_name(src.algo),
        policy=src.policy,
        hyperparams={**src.hyperparams, **pre.hyperparams},
        policy_kwargs=dict(src.policy_kwargs),
        env_kwargs={**protocol.env.kwargs, **src.env_kwargs},
        timesteps=pre.timesteps,
        seconds=pre.seconds,
        transfer=dict(pre.transfer),
        fine_tune_defaults=pre.fine_tune_defaults,
        prefill_steps=pre.prefill_steps,
        prefill_epsilon=pre.prefill_epsilon,
        counts_toward_budget=pre.counts_toward_budget,
    )


def _point_spec(
    protocol: Protocol,
    name: str,
    grid_index: int,
    point: dict[str, Any],
    resolved: AlgorithmEntry,
    thresholds: tuple[tuple[float, float], ...],
    trivial: float | None,
) -> RunSpec:
    """The run of one grid point without its seed, label and id (set per seed by :func:`expand`)."""
    budget = resolved.budget or protocol.budget
    return RunSpec(
        run_id="",
        label="",
        entry=name,
        seed=-1,
        grid_index=grid_index,
        grid_point=point,
        env_id=protocol.env.id,
        env_kwargs={**protocol.env.kwargs, **resolved.env_kwargs},
        eval_env_kwargs={**protocol.env.kwargs, **protocol.env.eval_kwargs},
        algo=canonical_name(resolved.algo),
        policy=resolved.policy,
        hyperparams=dict(resolved.hyperparams),
        policy_kwargs=dict(resolved.policy_kwargs),
        n_envs=resolved.n_envs,
        vec_normalize=None if resolved.vec_normalize is None else resolved.vec_normalize.model_dump(),
        pretrain=_pretrain_spec(protocol, resolved),
        budget_timesteps=budget.timesteps,
        budget_seconds=budget.seconds,
        eval=protocol.eval.config(),
        thresholds=thresholds,
        save_models=protocol.save_models,
        trivial_return=trivial,
        tensorboard=protocol.executor.tensorboard,
    )


def execution_order(runs: list[RunSpec]) -> list[RunSpec]:
    """Seed-major order, so a partial study already compares every entry on the first seeds."""
    rank: dict[int, int] = {}  # seed -> its place among the seeds, by first appearance
    for r in runs:
        rank.setdefault(r.seed, len(rank))
    return sorted(runs, key=lambda r: rank[r.seed])


def protocol_hash(protocol: Protocol, thresholds: tuple[tuple[float, float], ...]) -> str:
    """Hash of everything that shapes the results (the executor and description excluded).

    Keys added after the first release are left out while they hold their defaults (the
    geometric schedule unset, ``threshold.definition: random_offset``, no explicit
    ``reference.trivial``, no ``pretrain.prefill_epsilon``), so a run directory made before
    them still matches its protocol.
    """
    data = protocol.model_dump(by_alias=True, exclude={"executor", "description"})
    data["eval"] = protocol.eval.config()
    threshold = data["threshold"]
    if threshold["definition"] == "random_offset":
        del threshold["definition"]
    if threshold["reference"] is not None and threshold["reference"]["trivial"] is None:
        del threshold["reference"]["trivial"]
    for entry in data["algorithms"].values():
        if entry.get("pretrain") is not None and entry["pretrain"]["prefill_epsilon"] is None:
            del entry["pretrain"]["prefill_epsilon"]
        if entry.get("search", False) is None:
            del entry["search"]  # no search: the hash of a protocol written before searches stay
    data["resolved_thresholds"] = thresholds
    return stable_hash(data, length=64)
