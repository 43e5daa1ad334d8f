"""Checks of a protocol that need the outside world, each failing with a one-line ProtocolError.

The schema (:mod:`es_bench.protocols.study.schema`) checks shapes and values; this module checks
that the protocol expands to at most ``MAX_RUNS`` runs (counted, not built), that the env id is
registered, that every algorithm exists and takes the given hyperparameters and policy, that
grid keys address real fields, that a pretrain source exists and is an ES entry whose network
can transfer, that budgets are consistent, that the threshold has a reference, and finally
that each entry's model can be built on its env (:func:`check_models`, untrained), so that
what would fail every run fails here with the run's own message.
"""

from __future__ import annotations

import contextlib
import difflib
import importlib
import inspect
import itertools
import math
import os
import re
import sys
import warnings
from collections.abc import Iterator
from typing import Any

from pydantic import ValidationError

from es_bench.errors import ConfigError, EsBenchError
from es_bench.protocols.study import algorithm_names as algos
from es_bench.protocols.study.model_build import (
    EnvBuildError,
    build_model,
    model_kwargs,
    pretrained_kwargs,
)
from es_bench.protocols.study.plan import (
    GRID_ROOTS,
    apply_grid_point,
    count_point_values,
    count_runs,
    grid_path,
)
from es_bench.protocols.study.schema import MAX_RUN_VALUES, MAX_RUNS, AlgorithmEntry, Protocol
from es_bench.protocols.study.source import LoadedProtocol

#: Algorithms an ES network can be transferred into, and the function in es_bench.algos.transfer.
TRANSFER_TARGETS = {"DQN": "es_to_dqn", "PPO": "es_to_ppo"}
ES_ALGO = "ESAlgo"


def check_protocol(loaded: LoadedProtocol, *, build: bool = True) -> None:
    """Run every check; raise the first problem.

    Args:
        loaded: The protocol.
        build: Finish with :func:`check_models` (each entry's model built on its env).

    Raises:
        ProtocolError: One line naming the file, the field and the fix.
    """
    p = loaded.protocol
    check_env(loaded)
    check_threshold(loaded)
    check_tensorboard(loaded)
    for name, entry in p.algorithms.items():
        check_entry(loaded, name, entry)
        if entry.search is not None:
            check_search(loaded, name, entry)
    for name, entry in p.algorithms.items():
        if entry.pretrain is not None:
            check_pretrain(loaded, name, entry)
    if build:
        check_models(loaded)


def check_tensorboard(loaded: LoadedProtocol) -> None:
    """``executor.tensorboard: true`` needs the optional package ``tensorboard``."""
    from importlib.util import find_spec

    if loaded.protocol.executor.tensorboard and find_spec("tensorboard") is None:
        raise loaded.error(
            ("executor", "tensorboard"),
            "tensorboard: true needs the optional package 'tensorboard', which is not installed; "
            "install it with: pip install 'es-bench[tensorboard]', or remove the key",
        )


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
    from es_bench.protocols.study.envs import make_id

    try:
        reference_scores(make_id(p.env.id))  # es_bench's env's, as resolve_thresholds takes them
    except EsBenchError:
        raise loaded.error(
            ("threshold", "reference"),
            f"es_bench has no reference scores for {p.env.id!r}; give them explicitly, e.g. "
            "reference: {random: 0.0, optimal: 100.0}",
        ) from None


def _resolve(loaded: LoadedProtocol, loc: tuple, name: str) -> type:
    """The entry's algorithm class, refused before anything is called unless it is one."""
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
            except ConfigError as exc:  # a grid key through a value that is not a mapping
                raise loaded.error((*base, "grid", key), str(exc)) from None
            except ValidationError as exc:  # a bad grid value
                first = exc.errors(include_url=False)[0]["msg"]
                raise loaded.error((*base, "grid", key), f"value {value!r} is invalid: {first}") from None
            _check_fields(loaded, (*base, "grid"), cls, point_entry, grid_key=key)


def check_search(loaded: LoadedProtocol, name: str, entry: AlgorithmEntry) -> None:
    """A ``search:``: keys that address real fields, valid bounds and choices, a known fraction.

    Each bound and choice is applied to the entry like a grid value and checked as one; the
    objective's ``fraction`` must be one of the protocol's threshold fractions.
    """
    search = entry.search
    assert search is not None
    base = ("algorithms", name, "search")
    cls = _resolve(loaded, ("algorithms", name, "algo"), entry.algo)
    dumped = entry.model_dump(by_alias=True, exclude={"search"})
    seen: dict[tuple[str, ...], str] = {}
    for key, param in search.params.items():
        loc = (*base, "params", key)
        path = grid_path(key)
        if path in seen:
            raise loaded.error(loc, f"{key!r} names the same value as {seen[path]!r}; keep one of them")
        seen[path] = key
        if path[0] == "pretrain" and entry.pretrain is None:
            raise loaded.error(loc, "this entry has no pretrain; remove the key or add pretrain")
        if len(path) == 1 and path[0] in GRID_ROOTS:
            raise loaded.error(
                loc, f"search keys name one value, e.g. {path[0]}.<name>; {key!r} is a whole section"
            )
        values = param.choices if param.choices is not None else [param.low, param.high]
        for value in values:
            try:
                point_entry = AlgorithmEntry.model_validate(apply_grid_point(dumped, {key: value}))
            except ConfigError as exc:  # a key through a value that is not a mapping
                raise loaded.error(loc, str(exc).replace("grid key", "search key")) from None
            except ValidationError as exc:  # a bad value
                first = exc.errors(include_url=False)[0]["msg"]
                raise loaded.error(loc, f"value {value!r} is invalid: {first}") from None
            _check_fields(loaded, (*base, "params"), cls, point_entry, grid_key=key)
    fractions = loaded.protocol.threshold.fractions
    if search.fraction is not None and not any(math.isclose(search.fraction, f) for f in fractions):
        raise loaded.error(
            (*base, "fraction"),
            f"fraction {search.fraction:g} is not one of the protocol's threshold fractions "
            f"({', '.join(f'{f:g}' for f in fractions)}); pick one of them or add it to threshold.fractions",
        )


def _check_fields(
    loaded: LoadedProtocol,
    base: tuple,
    cls: type,
    entry: AlgorithmEntry,
    grid_key: str | None = None,
) -> None:
    """Policy name, hyperparameter names and the class names under ``*_fn`` / ``*_class`` keys.

    Names are resolved to what their key expects (see ``algorithm_names.KEY_KINDS``) and never
    called here.
    """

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
    try:
        algos.resolve_kwargs(pre.hyperparams)  # names under *_fn / *_class keys: checked, not called
    except EsBenchError as exc:
        raise loaded.error((*loc, "hyperparams"), str(exc)) from None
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


# ---------------------------------------------------------------------------------- run count


def check_run_count(loaded: LoadedProtocol) -> None:
    """The protocol must expand to at most MAX_RUNS runs (counted from the lengths, nothing built).

    And its grid points' configurations, all together, to at most MAX_RUN_VALUES values (each
    grid point copies and hashes its entry: a long grid over an entry holding a long list
    would otherwise keep the expansion busy for minutes).

    Raises:
        ProtocolError: Naming the count, the entries that make it and the limit.
    """
    p = loaded.protocol
    counts = count_runs(p)
    total = sum(counts.values())
    if total <= MAX_RUNS:
        _check_point_values(loaded)
        return
    biggest = max(counts, key=counts.__getitem__)
    loc: tuple = ("algorithms", biggest, "grid") if p.algorithms[biggest].grid else ("seeds",)
    if p.algorithms[biggest].search is not None:
        loc = ("algorithms", biggest, "search", "trials")
    parts = [f"{name} {n:,}" for name, n in sorted(counts.items(), key=lambda kv: -kv[1])[:3]]
    more = ", ..." if len(counts) > 3 else ""
    searches = ", or a search's trials x its seeds" if any(e.search for e in p.algorithms.values()) else ""
    raise loaded.error(
        loc,
        f"the protocol expands to {total:,} runs ({', '.join(parts)}{more}: grid points x "
        f"{len(p.seeds):,} seeds per entry{searches}), over the limit of {MAX_RUNS:,} runs (MAX_RUNS); "
        "shrink the grids or the seeds, or split the study into several protocols",
    )


def _check_point_values(loaded: LoadedProtocol) -> None:
    """The grid points' configurations together must hold at most MAX_RUN_VALUES values."""
    values = count_point_values(loaded.protocol)
    total = sum(values.values())
    if total <= MAX_RUN_VALUES:
        return
    name = max(values, key=values.__getitem__)
    entry = loaded.protocol.algorithms[name]
    points = math.prod(len(v) for v in entry.grid.values())
    raise loaded.error(
        ("algorithms", name, "grid"),
        f"the grid points' configurations hold {total:,} values ({name}: {points:,} grid points x "
        f"{values[name] // points:,} values of the entry), over the limit of {MAX_RUN_VALUES:,} "
        "(MAX_RUN_VALUES); shorten the grid or the entry's lists, or split the study",
    )


# ---------------------------------------------------------------------------------- model builds

MAX_MODEL_BUILDS = 16
"""The most models :func:`check_models` builds for one protocol: every entry's first grid point
first, then one per further grid value while the count lasts; values past it are checked by the
schema and the other checks only."""

MAX_BUILD_ENVS = 8
"""The most training sub-envs a checked model is built with (``min(n_envs, MAX_BUILD_ENVS)``)."""

MAX_NET_PARAMETERS = 50_000_000
"""The largest MLP ``net_arch`` (about ``sum(w_i * w_i+1)`` weights) built in a check: a bigger
net takes gigabytes before the first step; no protocol of this benchmark comes near it."""


def check_models(loaded: LoadedProtocol) -> None:
    """Build every entry's model on its env, with its hyperparameters, untrained, then discard it.

    This is what each run does first (:func:`~es_bench.protocols.study.model_build.build_model`,
    which runs call too), so
    bad values (``sigma: -0.1``, ``population_size: 0``), unknown env kwargs and a missing
    optional engine fail here, with the message the run would record, instead of in every
    run. The evaluation env is made once (one sub-env); models are built on at most
    :data:`MAX_BUILD_ENVS` training sub-envs, for every entry's first grid point, then for one
    grid value at a time (each in the first point), :data:`MAX_MODEL_BUILDS` builds in all
    (further grid values are checked by the schema and the name checks only); an ES model is
    built once per distinct configuration (an ES entry and the ES phase of the entries
    pretrained from it share it). C libraries' own printing (ALE's banner, MuJoCo's notes) is
    silenced meanwhile, and so are Python warnings: they belong to the runs.

    Raises:
        ProtocolError: One line: where, what failed and the error a run would record.
    """
    p = loaded.protocol
    points = [(name, _first(entry), None) for name, entry in p.algorithms.items()]
    points += [(name, point, key) for name, entry in p.algorithms.items() for key, point in _variants(entry)]
    es_models: dict[str, Any] = {}
    with warnings.catch_warnings(), _quiet_engines():
        warnings.simplefilter("ignore")  # SB3's and Gymnasium's advice belongs to the runs
        try:
            _check_eval_env(loaded)
            for name, point, key in points[:MAX_MODEL_BUILDS]:
                _check_build(loaded, name, point, key, es_models)
        finally:
            for model in es_models.values():
                _discard(model)


@contextlib.contextmanager
def _quiet_engines() -> Iterator[None]:
    """Send what C code prints on stdout/stderr (ALE's banner, MuJoCo's notes) to /dev/null meanwhile."""
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
    except OSError:  # nowhere to send it: let it through
        yield
        return
    saved = []
    try:
        for fd in (1, 2):
            try:
                saved.append((fd, os.dup(fd)))
                os.dup2(devnull, fd)
            except OSError:  # no such descriptor (e.g. a daemon): nothing to quiet
                pass
        yield
    finally:
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)
        os.close(devnull)


def _first(entry: AlgorithmEntry) -> dict[str, Any]:
    """An entry's first grid point (``{}`` without a grid)."""
    return {key: values[0] for key, values in entry.grid.items()}


def _variants(entry: AlgorithmEntry) -> list[tuple[str, dict[str, Any]]]:
    """``(grid key, point)``: the first grid point with one key set to each of its other values."""
    first = _first(entry)
    return [(key, {**first, key: value}) for key, values in entry.grid.items() for value in values[1:]]


def _run_message(exc: BaseException) -> str:
    """The one-line error a failed run records (``execute_run``: ``Type: message``)."""
    return " ".join(f"{type(exc).__name__}: {exc}".split())


def _env_problem(env_id: str, kwargs: dict[str, Any], exc: BaseException) -> str:
    if not kwargs:
        return (
            f"{env_id} cannot be made, so every run would fail: {_run_message(exc)}; install what "
            "the env needs or pick another env"
        )
    return (
        f"{env_id} cannot be made with these kwargs, so every run would fail: {_run_message(exc)}; "
        "fix or remove the kwargs (or install what the env needs)"
    )


def _check_eval_env(loaded: LoadedProtocol) -> None:
    """Make the env (with ``env.kwargs``) and the evaluation env (with ``eval_kwargs``), one sub-env each."""
    import gymnasium as gym

    from es_bench.protocols.study.envs import make_id

    env = loaded.protocol.env
    tries = [(("env", "kwargs") if env.kwargs else ("env", "id"), env.kwargs)]
    if env.eval_kwargs:
        tries.append((("env", "eval_kwargs"), {**env.kwargs, **env.eval_kwargs}))
    for loc, kwargs in tries:
        try:
            gym.make_vec(make_id(env.id), num_envs=1, **kwargs).close()  # as the PolicyEvaluator makes it
        except Exception as exc:  # whatever a run would meet
            raise loaded.error(loc, _env_problem(env.id, kwargs, exc)) from None


class _PretrainBuildError(Exception):
    """Building the ES phase of a pretrained entry failed (``cause`` is what a run would record)."""

    def __init__(self, cause: BaseException) -> None:
        super().__init__(str(cause))
        self.cause = cause


def _check_build(
    loaded: LoadedProtocol,
    name: str,
    point: dict[str, Any],
    grid_key: str | None,
    es_models: dict[str, Any],
) -> None:
    """Build (and discard) one grid point of one entry, as its runs would."""
    entry = loaded.protocol.algorithms[name]
    resolved = AlgorithmEntry.model_validate(apply_grid_point(entry.model_dump(by_alias=True), point))
    where = ("algorithms", name, "grid", grid_key) if grid_key else ("algorithms", name, "policy_kwargs")
    _check_net_size(loaded, where, resolved.policy_kwargs)
    built: list[Any] = []
    try:
        if resolved.pretrain is not None:
            _build_pretrained(loaded.protocol, resolved, es_models, built)
        else:
            _build_entry(loaded.protocol, resolved, _kwargs(resolved), es_models, built)
    except _PretrainBuildError as exc:
        raise _pretrain_error(loaded, name, resolved, exc.cause) from None
    except EnvBuildError as exc:
        loc = _env_loc(loaded, name, resolved, grid_key)
        kwargs = {**loaded.protocol.env.kwargs, **resolved.env_kwargs}
        raise loaded.error(loc, _env_problem(loaded.protocol.env.id, kwargs, exc.cause)) from None
    except Exception as exc:  # whatever a run would meet
        raise _build_error(loaded, name, resolved, point, grid_key, exc) from None
    finally:
        for model in built:
            _discard(model)


def _env_loc(loaded: LoadedProtocol, name: str, entry: AlgorithmEntry, grid_key: str | None) -> tuple:
    if grid_key is not None:
        return ("algorithms", name, "grid", grid_key)
    if entry.env_kwargs:
        return ("algorithms", name, "env_kwargs")
    return ("env", "kwargs") if loaded.protocol.env.kwargs else ("env", "id")


def _build_error(
    loaded: LoadedProtocol,
    name: str,
    resolved: AlgorithmEntry,
    point: dict[str, Any],
    grid_key: str | None,
    exc: BaseException,
) -> Exception:
    message = _run_message(exc)
    base = ("algorithms", name)
    env_id = loaded.protocol.env.id
    what = f"{resolved.algo} cannot be built on {env_id} with these settings, so every run would fail"
    if grid_key is not None:
        what = f"with grid value {grid_key}={_short(point[grid_key])}, {what}"
        return loaded.error((*base, "grid", grid_key), f"{what}: {message}; fix or remove that value")
    return loaded.error(_blamed(base, resolved, point, message), f"{what}: {message}; fix the value")


def _pretrain_error(
    loaded: LoadedProtocol, name: str, entry: AlgorithmEntry, cause: BaseException
) -> Exception:
    pre = entry.pretrain
    assert pre is not None
    message = _run_message(cause)
    loc = ("algorithms", name, "pretrain")
    blamed = _blamed(loc, AlgorithmEntry(algo=ES_ALGO, hyperparams=pre.hyperparams), {}, message)
    return loaded.error(
        blamed,
        f"the ES phase ({pre.source!r}) cannot be built on {loaded.protocol.env.id} with these settings, "
        f"so every run would fail: {message}; fix the value",
    )


def _blamed(base: tuple, entry: AlgorithmEntry, point: dict[str, Any], message: str) -> tuple:
    """The field a build error names: the first hyperparameter or grid key in the message, else the entry."""
    pre = entry.pretrain.hyperparams if entry.pretrain is not None else {}
    fields = [
        *[((*base, "grid", key), key) for key in point],
        *[((*base, "hyperparams", key), key) for key in entry.hyperparams],
        *[((*base, "pretrain", "hyperparams", key), key) for key in pre],
    ]
    found = []
    for loc, key in fields:
        leaf = key.rsplit(".", 1)[-1]
        match = re.search(rf"(?<![\w.]){re.escape(leaf)}(?!\w)", message)
        if match:
            found.append((match.start(), len(found), loc))
    return min(found)[2] if found else base


def _kwargs(entry: AlgorithmEntry, hyperparams: dict[str, Any] | None = None) -> dict[str, Any]:
    """Constructor kwargs as a run resolves them (``policy_kwargs`` inside when given)."""
    return model_kwargs(entry.hyperparams if hyperparams is None else hyperparams, entry.policy_kwargs)


#: How a check builds a model unlike a run: on the CPU unless the hyperparameters name a device
#: (a check never waits for a GPU), env failures as ``EnvBuildError``, no env left open.
_CHECK_BUILD = dict(default_device="cpu", wrap_env_errors=True, close_on_failure=True)


def _build_entry(
    p: Protocol, entry: AlgorithmEntry, kwargs: dict[str, Any], es_models: dict[str, Any], built: list[Any]
) -> Any:
    """Build one entry's model: ES models kept in ``es_models`` (by configuration), others in ``built``."""
    args = dict(
        algo=entry.algo,
        policy=entry.policy,
        env_id=p.env.id,
        env_kwargs={**p.env.kwargs, **entry.env_kwargs},
        kwargs=kwargs,
        seed=p.seeds[0],
        n_envs=min(entry.n_envs, MAX_BUILD_ENVS),
        vec_normalize=None if entry.vec_normalize is None else entry.vec_normalize.model_dump(),
    )
    if entry.algo != ES_ALGO:
        model = build_model(**args, **_CHECK_BUILD)
        built.append(model)
        return model
    key = repr(sorted(args.items()))
    if key not in es_models:
        es_models[key] = build_model(**args, **_CHECK_BUILD)
    return es_models[key]


def _build_pretrained(
    p: Protocol, entry: AlgorithmEntry, es_models: dict[str, Any], built: list[Any]
) -> None:
    """The ES phase's model, then the target built transfer-compatible and the network copied in."""
    transfer = importlib.import_module("es_bench.algos.transfer")
    pre = entry.pretrain
    assert pre is not None
    src = p.algorithms[pre.source]
    try:
        es = _build_entry(p, src, _kwargs(src, {**src.hyperparams, **pre.hyperparams}), es_models, built)
    except EnvBuildError:
        raise
    except Exception as exc:  # the ES phase: its own message
        raise _PretrainBuildError(exc) from exc
    kwargs = pretrained_kwargs(
        es, entry.algo, entry.hyperparams, entry.policy_kwargs, fine_tune_defaults=pre.fine_tune_defaults
    )
    model = _build_entry(p, entry, kwargs, es_models, built)
    getattr(transfer, TRANSFER_TARGETS[entry.algo])(es, model, **pre.transfer)


def _discard(model: Any) -> None:
    """Close a checked model's env (nothing of it is kept)."""
    env = getattr(model, "env", None)
    if env is not None and hasattr(env, "close"):
        try:
            env.close()
        except Exception:  # a check's leftovers; nothing to report
            pass


def _check_net_size(loaded: LoadedProtocol, loc: tuple, policy_kwargs: dict[str, Any]) -> None:
    """Refuse an MLP ``net_arch`` whose weights alone would take gigabytes (before building it)."""
    arch = policy_kwargs.get("net_arch")
    layers = arch.values() if isinstance(arch, dict) else [arch]
    total = 0
    for widths in layers:
        if isinstance(widths, list) and all(type(w) is int for w in widths):
            total += sum(widths) + sum(a * b for a, b in itertools.pairwise(widths))
    if total > MAX_NET_PARAMETERS:
        raise loaded.error(
            loc,
            f"net_arch {_short(arch)} makes about {total:,} weights, over es_bench's limit of "
            f"{MAX_NET_PARAMETERS:,} (MAX_NET_PARAMETERS, about 200 MB of float32); use narrower layers",
        )


def _short(value: Any, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."
