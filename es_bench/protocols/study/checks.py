"""Checks of a protocol that need the outside world, each failing with a one-line ProtocolError.

The schema (:mod:`es_bench.protocols.study.schema`) checks shapes and values; this module checks
that the env id is registered, that every algorithm exists and takes the given
hyperparameters and policy, that grid keys address real fields, that a pretrain source exists
and is an ES entry whose network can transfer, that budgets are consistent, and that the
threshold has a reference.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
from typing import Any

from pydantic import ValidationError

from es_bench.errors import EsBenchError
from es_bench.protocols.study import algorithm_names as algos
from es_bench.protocols.study.plan import GRID_ROOTS, apply_grid_point, grid_path
from es_bench.protocols.study.schema import AlgorithmEntry
from es_bench.protocols.study.source import LoadedProtocol

#: Algorithms an ES network can be transferred into, and the function in es_bench.algos.transfer.
TRANSFER_TARGETS = {"DQN": "es_to_dqn", "PPO": "es_to_ppo"}
ES_ALGO = "ESAlgo"


def check_protocol(loaded: LoadedProtocol) -> None:
    """Run every check; raise the first problem.

    Raises:
        ProtocolError: One line naming the file, the field and the fix.
    """
    p = loaded.protocol
    check_env(loaded)
    check_threshold(loaded)
    for name, entry in p.algorithms.items():
        check_entry(loaded, name, entry)
    for name, entry in p.algorithms.items():
        if entry.pretrain is not None:
            check_pretrain(loaded, name, entry)


def ensure_env_registered(env_id: str) -> None:
    """Import what registers ``env_id`` (es_bench, and ale_py for ``ALE/`` ids)."""
    import es_bench  # noqa: F401  (registers the es_bench envs)

    if env_id.startswith("ALE/"):
        try:
            import ale_py
            import gymnasium as gym

            gym.register_envs(ale_py)
        except ImportError:
            pass


def check_env(loaded: LoadedProtocol) -> None:
    """The env id must be registered with Gymnasium."""
    import gymnasium as gym

    env_id = loaded.protocol.env.id
    ensure_env_registered(env_id)
    try:
        gym.spec(env_id)
    except gym.error.Error:
        close = difflib.get_close_matches(env_id, list(gym.registry), n=1, cutoff=0.6)
        hint = f"did you mean {close[0]!r}?" if close else "see `es-bench envs` for es_bench's envs"
        raise loaded.error(("env", "id"), f"unknown env id {env_id!r}; {hint}") from None


def check_threshold(loaded: LoadedProtocol) -> None:
    """With ``reference: env``, the env must have reference scores."""
    p = loaded.protocol
    if p.threshold.reference is not None:
        return
    from es_bench.envs import reference_scores

    try:
        reference_scores(p.env.id)
    except EsBenchError:
        raise loaded.error(
            ("threshold", "reference"),
            f"es_bench has no reference scores for {p.env.id!r}; give them explicitly, e.g. "
            "reference: {random: 0.0, optimal: 100.0}",
        ) from None


def _resolve(loaded: LoadedProtocol, loc: tuple, name: str) -> type:
    try:
        return algos.resolve_algorithm(name)
    except EsBenchError as exc:
        raise loaded.error(loc, str(exc)) from None


def check_entry(loaded: LoadedProtocol, name: str, entry: AlgorithmEntry) -> None:
    """Algorithm, policy, hyperparameters, policy kwargs and grid of one entry."""
    base = ("algorithms", name)
    cls = _resolve(loaded, (*base, "algo"), entry.algo)
    entry.algo = algos.canonical_name(entry.algo)  # "dqn" -> "DQN": one spelling in run ids
    _check_fields(loaded, base, cls, entry)
    if entry.algo == ES_ALGO and entry.n_envs != 1:
        raise loaded.error(
            (*base, "n_envs"),
            "ESAlgo evaluates its population in its own vector env; remove n_envs "
            "(use hyperparams.n_workers / backend for parallelism)",
        )
    if entry.vec_normalize is not None and entry.algo == ES_ALGO:
        raise loaded.error(
            (*base, "vec_normalize"),
            "ESAlgo keeps its own observation statistics; remove vec_normalize",
        )
    for key, values in entry.grid.items():
        path = grid_path(key)
        if path[0] == "pretrain" and entry.pretrain is None:
            raise loaded.error(
                (*base, "grid", key), "this entry has no pretrain; remove the key or add pretrain"
            )
        if len(path) == 1 and path[0] in GRID_ROOTS and path[0] not in {"n_envs", "policy"}:
            raise loaded.error(
                (*base, "grid", key),
                f"grid keys name one value, e.g. {path[0]}.<name>; {key!r} is a whole section",
            )
        dumped = entry.model_dump(by_alias=True)
        for value in values:
            try:
                point_entry = AlgorithmEntry.model_validate(apply_grid_point(dumped, {key: value}))
            except ValidationError as exc:  # a bad grid value
                first = exc.errors(include_url=False)[0]["msg"]
                raise loaded.error((*base, "grid", key), f"value {value!r} is invalid: {first}") from None
            _check_fields(loaded, (*base, "grid"), cls, point_entry, grid_key=key)


def _check_fields(
    loaded: LoadedProtocol,
    base: tuple,
    cls: type,
    entry: AlgorithmEntry,
    grid_key: str | None = None,
) -> None:
    def where(*loc: Any) -> tuple:
        return (*base, grid_key) if grid_key is not None else (*base, *loc)

    problem = algos.check_policy(cls, entry.policy)
    if problem:
        raise loaded.error(where("policy"), problem)
    for key, problem in algos.check_hyperparams(cls, entry.hyperparams):
        raise loaded.error(where("hyperparams", key), problem)
    for key in ("policy_kwargs", "hyperparams"):
        try:
            algos.resolve_kwargs(getattr(entry, key))
        except EsBenchError as exc:
            raise loaded.error(where(key), str(exc)) from None


def check_pretrain(loaded: LoadedProtocol, name: str, entry: AlgorithmEntry) -> None:
    """The pretrain source must be an ES entry without its own pretrain; budgets must fit."""
    p = loaded.protocol
    pre = entry.pretrain
    assert pre is not None
    loc = ("algorithms", name, "pretrain")
    if pre.source not in p.algorithms:
        others = [k for k in p.algorithms if k != name]
        close = difflib.get_close_matches(pre.source, others, n=1)
        hint = f"did you mean {close[0]!r}?" if close else f"entries: {', '.join(others)}"
        raise loaded.error((*loc, "from"), f"no algorithm entry named {pre.source!r}; {hint}")
    if pre.source == name:
        raise loaded.error((*loc, "from"), "an entry cannot pretrain from itself; name an ES entry")
    src = p.algorithms[pre.source]
    if src.algo != ES_ALGO:
        raise loaded.error(
            (*loc, "from"),
            f"pretraining starts from an ESAlgo entry, but {pre.source!r} is {src.algo}; "
            "name an ESAlgo entry",
        )
    if src.pretrain is not None:
        raise loaded.error((*loc, "from"), f"{pre.source!r} is itself pretrained; chains are not supported")
    target = entry.algo
    if target not in TRANSFER_TARGETS:
        raise loaded.error(
            ("algorithms", name, "algo"),
            f"ES pretraining can transfer into {', '.join(TRANSFER_TARGETS)}, not {target}; "
            "change algo or remove pretrain",
        )
    if pre.prefill_steps and target != "DQN":
        raise loaded.error(
            (*loc, "prefill_steps"), f"prefill_steps fills a DQN replay buffer; {target} has none"
        )
    if pre.prefill_epsilon is not None and not pre.prefill_steps:
        raise loaded.error(
            (*loc, "prefill_epsilon"),
            "prefill_epsilon is the exploration of the replay-buffer prefill; set prefill_steps too "
            "(e.g. prefill_steps: 10000) or remove prefill_epsilon",
        )
    es_cls = _resolve(loaded, ("algorithms", pre.source, "algo"), src.algo)
    for key, problem in algos.check_hyperparams(es_cls, pre.hyperparams):
        raise loaded.error((*loc, "hyperparams", key), problem)
    _check_transfer_kwargs(loaded, loc, TRANSFER_TARGETS[target], pre.transfer)
    budget = entry.budget or p.budget
    if pre.counts_toward_budget:
        if pre.timesteps is not None and budget.timesteps is not None:
            if pre.timesteps >= budget.timesteps:
                raise loaded.error(
                    (*loc, "timesteps"),
                    f"the ES phase ({pre.timesteps} steps) uses the whole budget "
                    f"({budget.timesteps} steps) it counts toward; lower it, raise the budget or "
                    "set counts_toward_budget: false",
                )
        if pre.seconds is not None and budget.seconds is not None:
            if pre.seconds >= budget.seconds:
                raise loaded.error(
                    (*loc, "seconds"),
                    f"the ES phase ({pre.seconds} s) uses the whole budget ({budget.seconds} s) "
                    "it counts toward; lower it, raise the budget or set counts_toward_budget: false",
                )


def _check_transfer_kwargs(
    loaded: LoadedProtocol, loc: tuple, func_name: str, kwargs: dict[str, Any]
) -> None:
    try:
        transfer = importlib.import_module("es_bench.algos.transfer")
    except ImportError:
        raise loaded.error(
            loc, "es_bench.algos.transfer is not available in this install; remove pretrain"
        ) from None
    func = getattr(transfer, func_name, None)
    if func is None:
        raise loaded.error(loc, f"es_bench.algos.transfer has no {func_name}; remove pretrain")
    if not kwargs:
        return
    params = inspect.signature(func).parameters
    accepted = [n for n in list(params)[2:]]
    for key in kwargs:
        if key not in params or key in list(params)[:2]:
            close = difflib.get_close_matches(key, accepted, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"accepted: {', '.join(accepted) or 'none'}"
            raise loaded.error((*loc, "transfer", key), f"not an option of {func_name}; {hint}")
    modes = tuple(getattr(transfer, "TRANSFER_MODES", ()))
    if "mode" in kwargs and kwargs["mode"] not in modes:
        raise loaded.error(
            (*loc, "transfer", "mode"),
            f"unknown transfer mode {kwargs['mode']!r}; use one of {', '.join(repr(m) for m in modes)} "
            "(exact: the whole ES network; paper: what the paper's code copied)",
        )
