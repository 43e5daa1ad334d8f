"""Where candidates are evaluated: ``ESAlgo(backend=...)`` names one of the backends registered here.

* ``"serial"``: :class:`SerialBackend`, in the calling process
  (:mod:`es_bench.algos.backend_base`, with the :class:`Backend` contract);
* ``"processes"``: :class:`ProcessBackend`, local worker processes with optimiser replicas
  (:mod:`es_bench.algos.process_backend`);
* ``"ray"``: :class:`~es_bench.algos.ray_backend.RayBackend`, Ray actors on one machine or a
  cluster (:mod:`es_bench.algos.ray_backend`; importing it does not import Ray).

Every backend gives bit-for-bit the same results for the same seed. New backends subclass
:class:`Backend` and call :func:`register_backend`. :func:`make_backend` builds one for a model
(``"auto"`` resolved, ``backend_kwargs`` passed on) and :func:`check_backend_kwargs` validates
``backend_kwargs`` when the model is built.
"""

from __future__ import annotations

from typing import Any

from es_bench.algos.backend_base import (
    Backend,
    Generation,
    SerialBackend,
    WorkerSetup,
    available_cores,
    build_rollouts,
    needs_torch,
)
from es_bench.algos.batched import make_forward
from es_bench.algos.process_backend import ProcessBackend, SharedNoise
from es_bench.algos.ray_backend import RayBackend
from es_bench.algos.rollouts import VecEnvRollouts
from es_bench.algos.strategy import AskTellStrategy
from es_bench.errors import bad_value

#: What ``backend="auto"`` chooses from (processes for envs stepped in Python when several cores
#: are available; serial for native vector envs and SB3 VecEnvs).
AUTO_BACKENDS = ("serial", "processes")

_BACKENDS: dict[str, type[Backend]] = {
    "serial": SerialBackend,
    "processes": ProcessBackend,
    "ray": RayBackend,
}


def register_backend(name: str, cls: type[Backend]) -> None:
    """Make a backend class available as ``ESAlgo(backend=name)``.

    The class is constructed as ``cls(strategy, setup, n_workers, **backend_kwargs)`` like
    :class:`ProcessBackend`, after ``cls.check_options(backend_kwargs)``.
    """
    _BACKENDS[name] = cls


def backend_names() -> tuple[str, ...]:
    """Names accepted by ``ESAlgo(backend=...)`` (besides ``"auto"``)."""
    return tuple(_BACKENDS)


def backend_class(name: str) -> type[Backend]:
    """Look up a registered backend class."""
    if name not in _BACKENDS:
        raise bad_value("backend", name, f"use 'auto' or one of {', '.join(_BACKENDS)}")
    return _BACKENDS[name]


def resolve_backend(name: str, setup: WorkerSetup, n_workers: int | None) -> str:
    """The backend ``name`` stands for (``"auto"`` resolved for ``setup``'s env)."""
    if name != "auto":
        return name
    recipe = setup.recipe
    if recipe is None or recipe.vectorization_mode == "vector_entry_point":
        return "serial"
    workers = available_cores() if n_workers is None else n_workers
    return "processes" if workers > 1 else "serial"


def check_backend_kwargs(name: str, options: Any) -> None:
    """Check ``ESAlgo(backend_kwargs=...)`` for backend ``name`` (``"auto"``: for each it may choose).

    Raises:
        ConfigError: Naming the first bad option (or value) and the valid option names.
    """
    if not isinstance(options, dict) or not all(isinstance(key, str) for key in options):
        raise bad_value("backend_kwargs", options, "use a dict of option names to values, or None")
    if name != "auto":
        backend_class(name).check_options(options)
        return
    classes = [backend_class(auto) for auto in AUTO_BACKENDS]
    valid = sorted({option for cls in classes for option in cls.options})
    for key in options:
        if key not in valid:
            raise bad_value("backend_kwargs", key, f"backend 'auto' takes {', '.join(valid)}")
    for cls in classes:
        cls.check_options({key: value for key, value in options.items() if key in cls.options})


def make_backend(
    name: str,
    strategy: AskTellStrategy,
    setup: WorkerSetup,
    n_workers: int | None = None,
    options: dict[str, Any] | None = None,
    venv: Any = None,
) -> Backend:
    """Build backend ``name`` (``"auto"`` allowed) for ``strategy``.

    Args:
        name: A registered backend name or ``"auto"``.
        strategy: The master strategy.
        setup: The worker setup; ``setup.recipe`` is ``None`` for an SB3 ``VecEnv`` (``venv``),
            which only the serial backend can evaluate.
        n_workers: Number of workers (``None``: all cores).
        options: ``backend_kwargs``; with ``"auto"`` only those of the chosen backend are passed.
        venv: The SB3 ``VecEnv`` when ``setup.recipe`` is ``None``.
    """
    name = resolve_backend(name, setup, n_workers)
    if setup.recipe is None:
        if name != "serial":
            raise bad_value(
                "backend",
                name,
                "an SB3 VecEnv (or an env without a re-creatable spec) can only be evaluated "
                "in-process: use backend='serial', or pass the env id to use worker processes",
            )
        forward = make_forward(setup.forward_spec, setup.forward_kind, setup.device)
        rollouts = VecEnvRollouts(venv, forward, setup.settings, setup.population_size)
        return SerialBackend(strategy, rollouts=rollouts)
    cls = backend_class(name)
    kwargs = {key: value for key, value in (options or {}).items() if key in cls.options}
    return cls(strategy, setup, n_workers, **kwargs)


__all__ = [
    "AUTO_BACKENDS",
    "Backend",
    "Generation",
    "ProcessBackend",
    "RayBackend",
    "SerialBackend",
    "SharedNoise",
    "WorkerSetup",
    "available_cores",
    "backend_class",
    "backend_names",
    "build_rollouts",
    "check_backend_kwargs",
    "make_backend",
    "needs_torch",
    "register_backend",
    "resolve_backend",
]
