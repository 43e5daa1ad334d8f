"""What every backend shares: the :class:`Backend` contract, the worker setup, the serial backend.

A backend owns the master strategy (any :class:`~es_bench.algos.strategy.AskTellStrategy`) and
the replicas of it that its workers keep. ``ESAlgo`` asks it for one generation at a time
(:meth:`Backend.generation`): the backend asks the strategy for the generation's seeds,
evaluates every candidate (:meth:`Backend.evaluate`, the part each backend implements), tells
the master the fitness, has every replica apply the same update, and returns the rollouts'
results and the update's statistics (``ESAlgo`` calls the two halves,
:meth:`Backend.evaluate_generation` and :meth:`Backend.update`, with its per-step callbacks
between them). The backend also keeps the replicas in step: it
remembers the master's fingerprint after each update and sends the full state again when the
master changed outside one (``ESAlgo.set_flat_params``, ``set_parameters``, a new strategy).

Every backend gives bit-for-bit the same results for the same seed: a candidate's rollout
depends only on its parameters and episode seeds, slices are joined in candidate order, and
replicas apply exactly the master's update.
"""

from __future__ import annotations

import functools
import inspect
import os
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from es_bench.algos.batched import ForwardSpec, make_forward
from es_bench.algos.lanes import EnvRecipe
from es_bench.algos.rollouts import EvalSettings, EvalTask, LockstepRollouts, PopulationResult, Pulse
from es_bench.algos.strategy import Ask, AskTellStrategy, TellStats
from es_bench.errors import bad_value


def available_cores() -> int:
    """Number of CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class WorkerSetup:
    """Everything a worker needs to build its rollouts (picklable).

    Attributes:
        recipe: How to build the environment lanes (``None``: the model's own SB3 ``VecEnv``,
            evaluated in-process only).
        forward_spec: The policy's batched-forward description.
        forward_kind: ``"auto"``, ``"numpy"`` or ``"torch"``.
        device: Torch device for the torch forward.
        settings: Evaluation settings.
        population_size: Total number of candidates.
    """

    recipe: EnvRecipe | None
    forward_spec: ForwardSpec
    forward_kind: str
    device: str
    settings: EvalSettings
    population_size: int


def needs_torch(setup: WorkerSetup) -> bool:
    """Whether workers of ``setup`` run the PyTorch forward (CNNs, ``"torch"``, non-CPU devices)."""
    kind = setup.forward_kind
    on_cpu = setup.device.split(":")[0] == "cpu"
    return setup.forward_spec.has_conv or kind == "torch" or (kind == "auto" and not on_cpu)


def build_rollouts(setup: WorkerSetup, indices: np.ndarray) -> LockstepRollouts:
    """Build the lockstep rollouts of the candidates ``indices`` (a contiguous slice)."""
    lanes = setup.recipe.make_lanes(len(indices) * setup.settings.episodes_per_candidate)
    forward = make_forward(setup.forward_spec, setup.forward_kind, setup.device)
    return LockstepRollouts(
        lanes, forward, setup.settings, len(indices), int(indices[0]), setup.population_size
    )


@dataclass(frozen=True)
class Evaluated:
    """A generation asked and evaluated but not yet told (:meth:`Backend.evaluate_generation`).

    Attributes:
        ask: The generation's seeds.
        result: The candidates' rollouts, in order.
        eval_seconds: Wall time of the evaluation (replica sync and ask included).
    """

    ask: Ask
    result: PopulationResult
    eval_seconds: float


@dataclass(frozen=True)
class Generation:
    """One generation as :meth:`Backend.generation` ran it.

    Attributes:
        ask: The generation's seeds.
        result: The candidates' rollouts (returns, lengths, observation moments), in order.
        stats: The master's update statistics.
        eval_seconds: Wall time of the evaluation (replica sync and ask included).
        update_seconds: Wall time of the updates of master and replicas.
    """

    ask: Ask
    result: PopulationResult
    stats: TellStats
    eval_seconds: float
    update_seconds: float


class Backend(ABC):
    """Runs generations of a strategy: evaluates the candidates, updates master and replicas.

    Subclasses implement :meth:`evaluate`; those whose workers keep replicas set
    ``has_replicas`` and implement :meth:`_push_state` and :meth:`_tell_replicas`. A backend is
    built as ``cls(strategy, setup, n_workers, **options)`` (see :func:`register_backend`), where
    ``options`` are ``ESAlgo``'s ``backend_kwargs``, checked by :meth:`check_options`.

    Args:
        strategy: The master strategy.
        n_workers: Requested number of workers (``None``: all cores).
    """

    name: ClassVar[str] = ""
    has_replicas: ClassVar[bool] = False
    #: Keyword options the constructor takes (``ESAlgo(backend_kwargs=...)``).
    options: ClassVar[tuple[str, ...]] = ()

    def __init__(self, strategy: AskTellStrategy, n_workers: int | None = None) -> None:
        self.strategy = strategy
        self.n_workers = 1
        self._synced_fp: int | None = None  # master fingerprint the replicas hold

    @classmethod
    def check_options(cls, options: Mapping[str, Any]) -> dict[str, Any]:
        """Validate ``backend_kwargs`` for this backend (names, and values where known early).

        Raises:
            ConfigError: Naming the first unknown option and the valid ones.
        """
        for key in options:
            if key not in cls.options:
                valid = ", ".join(cls.options) if cls.options else "no options"
                raise bad_value(
                    "backend_kwargs", key, f"backend {cls.name!r} takes {valid}"
                )
        return dict(options)

    def sync(self, strategy: AskTellStrategy) -> None:
        """Make ``strategy`` the master and send its full state to every replica."""
        self.strategy = strategy
        if self.has_replicas:
            self._push_state(strategy)
            self._synced_fp = strategy.fingerprint()

    def _push_state(self, strategy: AskTellStrategy) -> None:  # noqa: B027
        """Send ``strategy``'s full state to every replica (backends with replicas)."""

    @abstractmethod
    def evaluate(self, ask: Ask, task: EvalTask, pulse: Pulse | None = None) -> PopulationResult:
        """Evaluate every candidate of ``ask`` and return the results in candidate order.

        Args:
            ask: The generation's seeds.
            task: Episode seeds and observation statistics.
            pulse: Receives the env steps of the whole population played so far, while the
                candidates play (each backend says how often).
        """

    def generation(self, task: EvalTask, learning_rate: float, pulse: Pulse | None = None) -> Generation:
        """Ask, evaluate, and update master and replicas with step size ``learning_rate``."""
        return self.update(self.evaluate_generation(task, pulse), learning_rate)

    def evaluate_generation(self, task: EvalTask, pulse: Pulse | None = None) -> Evaluated:
        """The first half of :meth:`generation`: ask and evaluate, without updating anything.

        Between this and :meth:`update` the master and the replicas still hold the parameters
        the candidates were drawn around (``ESAlgo`` runs its per-step callbacks there). An
        evaluated generation that is never updated leaves the replicas in step.
        """
        t0 = time.perf_counter()
        strategy = self.strategy
        if self.has_replicas and strategy.fingerprint() != self._synced_fp:
            self.sync(strategy)  # changed outside an update
        ask = strategy.ask()
        if pulse is not None and _takes_pulse(type(self)):
            result = self.evaluate(ask, task, pulse)
        else:
            result = self.evaluate(ask, task)
        return Evaluated(ask, result, time.perf_counter() - t0)

    def update(self, evaluated: Evaluated, learning_rate: float) -> Generation:
        """The second half of :meth:`generation`: update master and replicas from the fitness."""
        t1 = time.perf_counter()
        ask, result = evaluated.ask, evaluated.result
        strategy = self.strategy
        fitness = result.fitness
        strategy.learning_rate = learning_rate
        stats = self._tell_master(ask, fitness)
        if self.has_replicas:
            self._tell_replicas(ask, np.asarray(fitness, dtype=np.float64), float(learning_rate))
            self._synced_fp = strategy.fingerprint()
        return Generation(ask, result, stats, evaluated.eval_seconds, time.perf_counter() - t1)

    def _tell_master(self, ask: Ask, fitness: np.ndarray) -> TellStats:
        """Update the master (backends that built the noise elsewhere pass it on)."""
        return self.strategy.tell(ask, fitness)

    def _tell_replicas(self, ask: Ask, fitness: np.ndarray, learning_rate: float) -> None:  # noqa: B027
        """Send the fitness vector; every in-step replica applies the master's update."""

    def close(self) -> None:  # noqa: B027
        """Release workers and environments."""


@functools.cache
def _takes_pulse(cls: type[Backend]) -> bool:
    """Whether ``cls.evaluate`` takes a ``pulse`` (a backend written before pulses gets none)."""
    return "pulse" in inspect.signature(cls.evaluate).parameters


class SerialBackend(Backend):
    """Evaluate the whole population in the calling process with one set of rollouts.

    Args:
        strategy: The master strategy.
        setup: How to build the rollouts (ignored when ``rollouts`` is given).
        n_workers: Ignored (one process).
        rollouts: Any object with ``evaluate(params, task) -> PopulationResult`` (and a
            ``pulse`` third argument, which it gets when a callback wants progress) and
            ``close()`` (``ESAlgo`` passes a :class:`~es_bench.algos.rollouts.VecEnvRollouts`
            for an SB3 VecEnv).
    """

    name = "serial"

    def __init__(
        self,
        strategy: AskTellStrategy,
        setup: WorkerSetup | None = None,
        n_workers: int | None = None,
        *,
        rollouts: Any = None,
    ) -> None:
        super().__init__(strategy, 1)
        if rollouts is None:
            if setup is None:
                raise bad_value("setup", None, "pass a WorkerSetup or rollouts=")
            rollouts = build_rollouts(setup, np.arange(setup.population_size))
        self.rollouts = rollouts

    def evaluate(self, ask: Ask, task: EvalTask, pulse: Pulse | None = None) -> PopulationResult:
        """Build all candidates and evaluate them in one batch (``pulse``: from inside the rollouts)."""
        params = self.strategy.candidates(ask)
        if pulse is None:
            return self.rollouts.evaluate(params, task)
        return self.rollouts.evaluate(params, task, pulse)

    def close(self) -> None:
        """Close the rollouts' environments."""
        self.rollouts.close()


__all__ = [
    "Backend",
    "Evaluated",
    "Generation",
    "SerialBackend",
    "WorkerSetup",
    "available_cores",
    "build_rollouts",
    "needs_torch",
]
