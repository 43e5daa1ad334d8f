"""The Ray actor of ``backend="ray"``: environment lanes and a replica of the strategy.

:class:`RayESWorker` is a plain class, wrapped with ``ray.remote`` by the driver
(:mod:`es_bench.algos.ray_backend`) and usable as an ordinary object in tests. An actor
receives the full strategy state once (and again after Ray restarts it), then per generation
the noise seeds with the episode seeds and observation statistics (:meth:`RayESWorker.evaluate`),
and the fitness vector (:meth:`RayESWorker.tell`, which reuses the seeds of the evaluation):
parameters never travel after the first sync, as in Salimans et al. (2017).

For strategies with a noise matrix (``OpenAIES``), an actor builds the rows of the other
slices for its update in a thread once its slice is done, while it would otherwise wait for
the slowest actor and the driver; the rows of its own slice it built for its candidates.

Each evaluation carries the master's fingerprint: a replica that is missing (the actor was
restarted) or out of step raises :class:`StaleReplicaError`, and the driver sends it the full
state and runs the slice again. Replicas do not drift on their own: the update sums the noise
in a fixed order (``es_core._weighted_sum``), so a 1-thread actor and a multi-threaded driver
compute the same bits.

Ray is optional; this module does not import it (only :func:`import_ray` does).
"""

from __future__ import annotations

import os
import threading
from typing import Any

import numpy as np

from es_bench.algos.backend_base import WorkerSetup, build_rollouts, needs_torch
from es_bench.algos.rollouts import EvalTask, LockstepRollouts, PopulationResult
from es_bench.algos.strategy import Ask, AskTellStrategy, SharedNoiseStrategy
from es_bench.errors import EsBenchError, missing_dependency


def import_ray(needed_for: str = "ESAlgo(backend='ray')") -> Any:
    """Import Ray, or raise a one-line :class:`~es_bench.errors.MissingDependencyError` with the install hint.

    Args:
        needed_for: What the user asked for (named in the message).

    Returns:
        The ``ray`` module.
    """
    try:
        import ray  # optional dependency: imported only when a Ray backend is built
    except ImportError:
        raise missing_dependency("ray", "ray", needed_for) from None
    return ray


class StaleReplicaError(EsBenchError):
    """An actor's replica is missing (it was restarted) or out of step; the driver re-syncs it."""


class RayESWorker:
    """A Ray actor: environment lanes per slice size plus a replica of the ES strategy.

    Args:
        setup: The worker setup (env recipe, forward spec, evaluation settings).
    """

    def __init__(self, setup: WorkerSetup) -> None:
        # A fresh actor process imports this module to build the class, and with it es_bench,
        # which registers the es_bench envs.
        if needs_torch(setup):
            import torch  # heavy: only actors that run the PyTorch forward load it

            torch.set_num_threads(1)
        self.setup = setup
        self.strategy: AskTellStrategy | None = None
        self._ask: Ask | None = None  # the generation last evaluated (its tell sends no seeds)
        self._prefetch: threading.Thread | None = None
        self._rollouts: dict[int, LockstepRollouts] = {}

    def pid(self) -> int:
        """The actor's process id (used to probe it and by fault-injection tests)."""
        return os.getpid()

    def sync(self, state: tuple[type, dict[str, Any]]) -> int:
        """Replace the replica by ``(strategy class, full state)``; return its fingerprint."""
        self._join_prefetch()
        cls, state_dict = state
        self.strategy = cls.from_state_dict(state_dict)
        return self.strategy.fingerprint()

    def _slice_rollouts(self, start: int, stop: int) -> LockstepRollouts:
        size = stop - start
        rollouts = self._rollouts.get(size)
        if rollouts is None:
            rollouts = build_rollouts(self.setup, np.arange(start, stop))
            self._rollouts[size] = rollouts
        rollouts.candidate_offset = start
        return rollouts

    def evaluate(
        self, payload: tuple[Ask, EvalTask], fingerprint: int, start: int, stop: int
    ) -> PopulationResult:
        """Evaluate candidates ``start..stop-1`` of the generation ``payload`` = ``(ask, task)``.

        Raises:
            StaleReplicaError: If the replica is missing or its fingerprint is not the master's.
        """
        self._join_prefetch()
        if self.strategy is None:
            raise StaleReplicaError("the actor has no strategy replica (restarted); re-sync it")
        if self.strategy.fingerprint() != fingerprint:
            raise StaleReplicaError("the actor's replica is out of step with the master; re-sync it")
        ask, task = payload
        self._ask = ask
        params = self.strategy.candidates(ask, np.arange(start, stop))
        result = self._slice_rollouts(start, stop).evaluate(params, task)
        if isinstance(self.strategy, SharedNoiseStrategy):
            # Build the other slices' noise rows for the coming update while the result travels
            # and the other actors finish (NumPy releases the GIL): idle time otherwise.
            self._prefetch = threading.Thread(
                target=_build_noise, args=(self.strategy, ask), daemon=True
            )
            self._prefetch.start()
        return result

    def _join_prefetch(self) -> None:
        if self._prefetch is not None:
            self._prefetch.join()
            self._prefetch = None

    def tell(self, generation: int, fitness: np.ndarray, learning_rate: float) -> None:
        """Apply the master's update of ``generation`` (the one this actor last evaluated).

        A replica-less (restarted) actor ignores it; one that did not evaluate that generation
        drops its replica, so that its next slice asks for the full state.
        """
        self._join_prefetch()
        if self.strategy is None:
            return
        if self._ask is None or self._ask.generation != generation:
            self.strategy = None
            return
        self.strategy.learning_rate = learning_rate
        self.strategy.tell(self._ask, fitness)

    def close(self) -> None:
        """Close every environment lane."""
        self._join_prefetch()
        for rollouts in self._rollouts.values():
            rollouts.close()
        self._rollouts.clear()


def _build_noise(strategy: SharedNoiseStrategy, ask: Ask) -> None:
    try:
        strategy.noise(ask)  # cached in the strategy for its tell
    except Exception:  # the tell rebuilds it (and reports any error) itself
        pass


__all__ = ["RayESWorker", "StaleReplicaError", "import_ray"]
