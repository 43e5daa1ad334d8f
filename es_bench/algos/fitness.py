"""Fitness shaping: what the ES update weights each candidate's noise by (NumPy only).

``centered_rank`` (Salimans et al. 2017, the default) makes the update invariant to any monotone
transform of the returns; ``zscore`` standardises them; ``none`` uses the raw returns.
"""

from __future__ import annotations

import numpy as np

from es_bench.errors import bad_value

FITNESS_SHAPINGS = ("centered_rank", "zscore", "none")


def centered_ranks(fitness: np.ndarray) -> np.ndarray:
    """Map fitness values to centered ranks in ``[-0.5, 0.5]``.

    The smallest value gets ``-0.5`` and the largest ``+0.5``; tied values share their average
    rank (so two candidates with equal fitness get equal weight, and an all-equal population
    gives a zero gradient).

    Args:
        fitness: One-dimensional array of fitness values.

    Returns:
        A float64 array of the same shape.
    """
    x = np.asarray(fitness, dtype=np.float64).ravel()
    n = x.size
    if n < 2:
        return np.zeros(n, dtype=np.float64)
    order = np.argsort(x, kind="stable")
    sorted_x = x[order]
    ranks = np.empty(n, dtype=np.float64)
    # Average the ranks of runs of equal values.
    starts = np.flatnonzero(np.r_[True, sorted_x[1:] != sorted_x[:-1]])
    ends = np.r_[starts[1:], n]
    avg = (starts + ends - 1) / 2.0
    ranks[order] = np.repeat(avg, ends - starts)
    return ranks / (n - 1) - 0.5


def zscore(fitness: np.ndarray) -> np.ndarray:
    """Standardise fitness to zero mean and unit variance (zeros if all values are equal)."""
    x = np.asarray(fitness, dtype=np.float64).ravel()
    std = x.std()
    if std == 0.0:
        return np.zeros_like(x)
    return (x - x.mean()) / std


def shape_fitness(fitness: np.ndarray, method: str) -> np.ndarray:
    """Apply a fitness shaping method by name (``"centered_rank"``, ``"zscore"``, ``"none"``)."""
    if method == "centered_rank":
        return centered_ranks(fitness)
    if method == "zscore":
        return zscore(fitness)
    if method == "none":
        return np.asarray(fitness, dtype=np.float64).ravel().copy()
    raise bad_value("fitness_shaping", method, f"use one of {', '.join(FITNESS_SHAPINGS)}")


__all__ = ["FITNESS_SHAPINGS", "centered_ranks", "shape_fitness", "zscore"]
