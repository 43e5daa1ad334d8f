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
from dataclasses import asdict, dataclass, field
from typing import Any

from es_bench.protocols.study.algorithm_names import canonical_name
from es_bench.protocols.study.schema import AlgorithmEntry, Protocol

#: Grid keys that address something other than ``hyperparams`` (dotted paths into the entry).
GRID_ROOTS = ("hyperparams", "policy_kwargs", "env_kwargs", "n_envs", "pretrain", "policy")
ID_LENGTH = 12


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
        eval: The evaluation schedule (``EvalSchedule.model_dump()``).
        thresholds: ``(fraction, threshold return)`` pairs.
        save_models: Save the final model in the run directory.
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

    def config(self) -> dict[str, Any]:
        """The resolved configuration that identifies the run (hashed into ``run_id``)."""
        d = asdict(self)
        for k in ("run_id", "label", "grid_index", "grid_point", "thresholds", "save_models"):
            d.pop(k)
        return d


def stable_hash(data: Any, length: int = ID_LENGTH) -> str:
    """Short sha256 of the canonical JSON of ``data``."""
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


def grid_path(key: str) -> tuple[str, ...]:
    """The dotted path a grid key addresses in its entry (plain names are hyperparameters)."""
    parts = tuple(key.split("."))
    if parts[0] in GRID_ROOTS:
        return parts
    return ("hyperparams", *parts)


def apply_grid_point(entry: dict[str, Any], point: dict[str, Any]) -> dict[str, Any]:
    """Return a copy of an entry (as a dict) with grid values set at their paths."""
    out = copy.deepcopy(entry)
    for key, value in point.items():
        path = grid_path(key)
        node = out
        for part in path[:-1]:
            if node.get(part) is None:
                node[part] = {}
            node = node[part]
        node[path[-1]] = value
    out.pop("grid", None)
    return out


def grid_points(entry: AlgorithmEntry) -> list[dict[str, Any]]:
    """The cartesian product of an entry's grid, in YAML key order ([{}] without a grid)."""
    if not entry.grid:
        return [{}]
    keys = list(entry.grid)
    return [dict(zip(keys, values, strict=True)) for values in itertools.product(*entry.grid.values())]


def resolve_thresholds(protocol: Protocol) -> tuple[tuple[float, float], ...]:
    """The protocol's thresholds as ``(fraction, return)`` pairs.

    Raises:
        ConfigError: If ``reference: env`` and the env has no reference scores.
    """
    ref = protocol.threshold.reference
    if ref is None:
        from es_bench.envs import reference_scores

        scores = reference_scores(protocol.env.id)
        random, optimal = scores.random, scores.optimal
    else:
        random, optimal = ref.random, ref.optimal
    return tuple((f, random + f * (optimal - random)) for f in protocol.threshold.fractions)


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
    for name, entry in protocol.algorithms.items():
        base = entry.model_dump(by_alias=True)
        for gi, point in enumerate(grid_points(entry)):
            resolved = AlgorithmEntry.model_validate(apply_grid_point(base, point))
            budget = resolved.budget or protocol.budget
            pretrain = None
            if resolved.pretrain is not None:
                src = protocol.algorithms[resolved.pretrain.source]
                pretrain = PretrainSpec(
                    source=resolved.pretrain.source,
                    algo=canonical_name(src.algo),
                    policy=src.policy,
                    hyperparams={**src.hyperparams, **resolved.pretrain.hyperparams},
                    policy_kwargs=dict(src.policy_kwargs),
                    env_kwargs={**protocol.env.kwargs, **src.env_kwargs},
                    timesteps=resolved.pretrain.timesteps,
                    seconds=resolved.pretrain.seconds,
                    transfer=dict(resolved.pretrain.transfer),
                    fine_tune_defaults=resolved.pretrain.fine_tune_defaults,
                    prefill_steps=resolved.pretrain.prefill_steps,
                    counts_toward_budget=resolved.pretrain.counts_toward_budget,
                )
            for seed in protocol.seeds:
                spec = RunSpec(
                    run_id="",
                    label=_label(resolved.label or name, point, seed),
                    entry=name,
                    seed=seed,
                    grid_index=gi,
                    grid_point=point,
                    env_id=protocol.env.id,
                    env_kwargs={**protocol.env.kwargs, **resolved.env_kwargs},
                    eval_env_kwargs={**protocol.env.kwargs, **protocol.env.eval_kwargs},
                    algo=canonical_name(resolved.algo),
                    policy=resolved.policy,
                    hyperparams=dict(resolved.hyperparams),
                    policy_kwargs=dict(resolved.policy_kwargs),
                    n_envs=resolved.n_envs,
                    vec_normalize=None
                    if resolved.vec_normalize is None
                    else resolved.vec_normalize.model_dump(),
                    pretrain=pretrain,
                    budget_timesteps=budget.timesteps,
                    budget_seconds=budget.seconds,
                    eval=protocol.eval.model_dump(),
                    thresholds=thresholds,
                    save_models=protocol.save_models,
                )
                runs.append(_with_id(spec))
    return runs


def _with_id(spec: RunSpec) -> RunSpec:
    from dataclasses import replace

    return replace(spec, run_id=stable_hash(spec.config()))


def execution_order(runs: list[RunSpec]) -> list[RunSpec]:
    """Seed-major order, so a partial study already compares every entry on the first seeds."""
    seeds = sorted({r.seed for r in runs}, key=[r.seed for r in runs].index)
    return sorted(runs, key=lambda r: seeds.index(r.seed))


def protocol_hash(protocol: Protocol, thresholds: tuple[tuple[float, float], ...]) -> str:
    """Hash of everything that shapes the results (the executor and description excluded)."""
    data = protocol.model_dump(by_alias=True, exclude={"executor", "description"})
    data["resolved_thresholds"] = thresholds
    return stable_hash(data, length=64)
