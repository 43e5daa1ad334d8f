"""The interface every batched forward implements (:class:`BatchedForward`)."""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from es_bench.algos.batched.spec import ForwardSpec
from es_bench.errors import bad_value


class BatchedForward(ABC):
    """Forward pass of ``P`` candidates at once (see :mod:`es_bench.algos.batched`)."""

    def __init__(self, spec: ForwardSpec) -> None:
        self.spec = spec
        self.population = 0

    @abstractmethod
    def prepare(self, params: np.ndarray) -> None:
        """Load a ``(P, num_params)`` candidate matrix for the following calls."""

    @abstractmethod
    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Map observations ``(P, E, *obs_shape)`` to outputs ``(P, E, output_dim)``."""

    def gathered(self, obs: np.ndarray, candidate: np.ndarray) -> np.ndarray:
        """Map observations ``(N, *obs_shape)`` of lanes owned by ``candidate[N]`` to outputs.

        Used when lanes are reassigned between candidates (SB3 VecEnv evaluation); costs a
        gather of the candidates' weights.
        """
        return self._gathered(obs, np.asarray(candidate, dtype=np.int64))

    @abstractmethod
    def _gathered(self, obs: np.ndarray, candidate: np.ndarray) -> np.ndarray: ...

    def _check(self, params: np.ndarray) -> np.ndarray:
        if params.ndim != 2 or params.shape[1] != self.spec.num_params:
            raise bad_value(
                "params", f"array of shape {params.shape}", f"use (P, {self.spec.num_params})"
            )
        self.population = params.shape[0]
        return params


__all__ = ["BatchedForward"]
