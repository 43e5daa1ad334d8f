"""The ask/tell seam between an ES strategy and the backends that evaluate its candidates.

NumPy only: no Gymnasium, PyTorch or Stable-Baselines3, so worker processes import it cheaply.

A generation, whichever backend runs it::

    ask = strategy.ask()                                  # small and picklable: seeds, not vectors
    params = strategy.candidates(ask, indices)            # any worker rebuilds any slice
    stats = strategy.tell(ask, fitness)                   # one value per candidate, in order

The backends (:mod:`es_bench.algos.backends`) and ``ESAlgo`` talk only to
:class:`AskTellStrategy`; :class:`~es_bench.algos.es_core.OpenAIES` is one implementation, and
any other ask/tell strategy whose generation is described by an :class:`Ask` (CMA-ES, PGPE, ...)
can drive the same lanes and backends. Worker replicas are built with
``type(strategy).from_state_dict(strategy.state_dict())`` and must then apply every ``tell``
exactly as the master does: :meth:`AskTellStrategy.fingerprint` is compared to check it.

:class:`SharedNoiseStrategy` is an optional extension for strategies whose candidates are rows
of one per-generation noise matrix: the processes backend lets each worker write the rows it
builds anyway into shared memory, so nobody rebuilds the whole matrix for the update.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Ask:
    """The noise seeds of one generation, as returned by :meth:`AskTellStrategy.ask`.

    Attributes:
        generation: Index of the generation (0 for the first ask).
        seeds: int64 array, one seed per noise vector (``population_size // 2`` of them with
            antithetic sampling, ``population_size`` without).
        antithetic: Whether candidates come in ``(+eps, -eps)`` pairs.
        population_size: Number of candidates.
    """

    generation: int
    seeds: np.ndarray
    antithetic: bool
    population_size: int

    def noise_index(self, candidate: int) -> tuple[int, float]:
        """Return ``(row of seeds, sign)`` of a candidate's perturbation."""
        if self.antithetic:
            return candidate // 2, (1.0 if candidate % 2 == 0 else -1.0)
        return candidate, 1.0

    def noise_rows(self, indices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`noise_index`: int64 rows and float64 signs of candidates ``indices``."""
        idx = np.asarray(indices, dtype=np.int64)
        if self.antithetic:
            return idx // 2, np.where(idx % 2 == 0, 1.0, -1.0)
        return idx, np.ones(idx.size)


@dataclass(frozen=True)
class TellStats:
    """Diagnostics of one update (all plain floats, ready for a logger)."""

    fitness_mean: float
    fitness_std: float
    fitness_max: float
    fitness_min: float
    grad_norm: float
    step_norm: float
    theta_norm: float
    learning_rate: float
    sigma: float = float("nan")

    @property
    def update_ratio(self) -> float:
        """``|step| / |theta|`` (0 when theta is zero)."""
        return self.step_norm / self.theta_norm if self.theta_norm > 0 else 0.0


@runtime_checkable
class AskTellStrategy(Protocol):
    """What the backends and ``ESAlgo`` need from an ES strategy.

    Attributes:
        theta: The current mean parameter vector (what the policy plays between generations).
        learning_rate: Step size of the next :meth:`tell`; the caller may assign it between
            generations (a schedule), and replicas receive the same value.
    """

    theta: np.ndarray
    learning_rate: float

    @property
    def num_params(self) -> int:
        """Length of the parameter vector."""

    @property
    def population_size(self) -> int:
        """Candidates per generation."""

    def ask(self) -> Ask:
        """Draw the next generation (seeds only: candidates are rebuilt from it anywhere)."""

    def candidates(self, ask: Ask, indices: np.ndarray | None = None) -> np.ndarray:
        """The ``(len(indices), num_params)`` parameters of candidates ``indices`` (default: all)."""

    def tell(self, ask: Ask, fitness: np.ndarray) -> TellStats:
        """Update from one fitness value per candidate of ``ask`` (candidate order)."""

    def set_theta(self, theta: np.ndarray) -> None:
        """Replace the mean parameters (the rest of the state is kept)."""

    def fingerprint(self) -> int:
        """A checksum of the state a :meth:`tell` changes: equal on master and in-step replicas."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-for-bit (picklable)."""

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> AskTellStrategy:
        """Rebuild a strategy (a worker's replica) from :meth:`state_dict`."""

    def config(self) -> dict[str, Any]:
        """The hyperparameters, as a dict."""


@runtime_checkable
class SharedNoiseStrategy(AskTellStrategy, Protocol):
    """A strategy whose candidates are built from the rows of one noise matrix per generation.

    Workers evaluating contiguous slices of the population each write the rows they own into a
    shared ``(num_noise, num_params)`` matrix, which the master and the replicas then pass to
    :meth:`tell` instead of rebuilding it (processes backend); a driver whose workers are
    remote builds the matrix with :meth:`noise` while they evaluate (Ray backend).
    """

    dtype: np.dtype

    @property
    def num_noise(self) -> int:
        """Rows of the noise matrix of one generation."""

    def noise(self, ask: Ask) -> np.ndarray:
        """The ``(num_noise, num_params)`` noise matrix of ``ask`` (cached, so it may be built ahead)."""

    def slice_candidates(self, ask: Ask, indices: np.ndarray, noise_out: np.ndarray) -> np.ndarray:
        """:meth:`candidates` of a contiguous slice, writing the noise rows it owns into ``noise_out``."""

    def tell(self, ask: Ask, fitness: np.ndarray, noise: np.ndarray | None = None) -> TellStats:
        """:meth:`AskTellStrategy.tell`, reading the generation's noise from ``noise`` if given."""


__all__ = ["Ask", "AskTellStrategy", "SharedNoiseStrategy", "TellStats"]
