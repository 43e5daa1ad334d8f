"""OpenAI-ES (Salimans et al., 2017) as a NumPy ask/tell optimiser.

This module imports NumPy and nothing else outside es_bench (no Gymnasium, PyTorch or
Stable-Baselines3): it optimises a flat parameter vector ``theta`` given the fitness of the
candidates it asked for. :class:`OpenAIES` implements the
:class:`~es_bench.algos.strategy.AskTellStrategy` seam the backends drive (and its
:class:`~es_bench.algos.strategy.SharedNoiseStrategy` extension); fitness shaping is in
:mod:`es_bench.algos.fitness`.

One generation::

    es = OpenAIES(theta0, sigma=0.05, learning_rate=0.005, population_size=16, seed=0)
    ask = es.ask()                      # draws one integer seed per noise vector
    candidates = es.candidates(ask)     # (population_size, num_params) = theta + sigma * eps
    fitness = [f(x) for x in candidates]
    stats = es.tell(ask, fitness)       # rank-shaped gradient step (maximises by default)

Noise vectors are never shipped: ``eps_k = standard_normal(num_params)`` drawn from a fresh
``PCG64(seed_k)`` generator, so a worker that knows ``theta`` and the seeds rebuilds any
candidate, and workers exchange only ``(seed, return)`` pairs. With antithetic sampling
candidate ``2k`` is ``theta + sigma * eps_k`` and candidate ``2k + 1`` is ``theta - sigma * eps_k``.

The update follows the OpenAI ``evolution-strategies-starter`` code: the fitness is shaped
(centered ranks by default), the ascent direction is
``g = sum_i w_i eps_i / (population_size * sigma)``, the optimiser minimises
``-g + weight_decay * theta`` (L2 weight decay as in the original), and Adam uses the
bias-corrected step size ``lr * sqrt(1 - beta2^t) / (1 - beta1^t)``. SGD keeps a velocity
``v = momentum * v + (1 - momentum) * grad`` and steps ``-lr * v``.

``state_dict()`` holds everything (theta, optimiser moments, generation counter and the exact
state of the seed generator), so ``load_state_dict`` continues bit-for-bit.
"""

from __future__ import annotations

import copy
import math
import zlib
from typing import Any

import numpy as np

from es_bench.algos.fitness import FITNESS_SHAPINGS, centered_ranks, shape_fitness, zscore
from es_bench.algos.strategy import Ask, TellStats
from es_bench.errors import NonFiniteReturnError, bad_value

OPTIMIZERS = ("adam", "sgd")
_SEED_HIGH = 2**63 - 1
# the constructor arguments a state_dict stores (besides the parameters and dtype)
_HYPERPARAMETERS = ("sigma", "learning_rate", "population_size", "antithetic", "fitness_shaping",
                    "optimizer", "momentum", "beta1", "beta2", "epsilon", "weight_decay",
                    "maximize", "seed")


def noise_from_seed(seed: int, num_params: int, dtype: np.dtype | type = np.float32) -> np.ndarray:
    """Rebuild the standard normal noise vector of one integer seed.

    Args:
        seed: Non-negative integer seed (as drawn by :meth:`OpenAIES.ask`).
        num_params: Length of the vector.
        dtype: ``np.float32`` or ``np.float64``.

    Returns:
        ``numpy.random.Generator(PCG64(seed)).standard_normal(num_params, dtype=dtype)``.
    """
    return np.random.Generator(np.random.PCG64(int(seed))).standard_normal(num_params, dtype=dtype)


def noise_matrix(seeds: np.ndarray, num_params: int, dtype: np.dtype | type = np.float32) -> np.ndarray:
    """Stack the noise vectors of several seeds into a ``(len(seeds), num_params)`` array."""
    out = np.empty((len(seeds), num_params), dtype=dtype)
    for row, seed in enumerate(seeds):
        out[row] = noise_from_seed(int(seed), num_params, dtype)
    return out


def _check_positive(name: str, value: Any, *, allow_zero: bool = False) -> float:
    ok = isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, bool)
    if ok:
        value = float(value)
        ok = math.isfinite(value) and (value >= 0 if allow_zero else value > 0)
    if not ok:
        fix = "use a finite number >= 0" if allow_zero else "use a finite number > 0"
        raise bad_value(name, value, fix)
    return value


def _check_unit_interval(name: str, value: Any) -> float:
    if not isinstance(value, (int, float, np.floating)) or not 0.0 <= float(value) < 1.0:
        raise bad_value(name, value, "use a number in [0, 1)")
    return float(value)


class OpenAIES:
    """OpenAI-ES with antithetic sampling, fitness shaping, Adam/SGD and L2 weight decay.

    Args:
        x0: Initial parameter vector (one-dimensional, finite).
        sigma: Standard deviation of the parameter noise (> 0).
        learning_rate: Optimiser step size (>= 0); may be changed between generations by
            assigning :attr:`learning_rate`.
        population_size: Number of candidates per generation (>= 2; even with antithetic).
        antithetic: Sample mirrored pairs ``theta +/- sigma * eps``.
        fitness_shaping: ``"centered_rank"`` (Salimans et al.), ``"zscore"`` or ``"none"``.
        optimizer: ``"adam"`` or ``"sgd"`` (SGD with momentum).
        momentum: SGD momentum in ``[0, 1)``.
        beta1: Adam first-moment decay in ``[0, 1)``.
        beta2: Adam second-moment decay in ``[0, 1)``.
        epsilon: Adam denominator constant (> 0).
        weight_decay: L2 coefficient (>= 0) added to the descent direction.
        maximize: Maximise the fitness (``True``, the RL case) or minimise it.
        seed: Seed of the generator that draws the per-generation noise seeds.
        dtype: Floating dtype of theta, noise and optimiser state (``np.float32`` matches
            PyTorch parameters exactly).

    Raises:
        ConfigError: For any invalid hyperparameter, with a one-line message.
    """

    def __init__(
        self,
        x0: np.ndarray,
        *,
        sigma: float,
        learning_rate: float,
        population_size: int,
        antithetic: bool = True,
        fitness_shaping: str = "centered_rank",
        optimizer: str = "adam",
        momentum: float = 0.9,
        beta1: float = 0.9,
        beta2: float = 0.999,
        epsilon: float = 1e-8,
        weight_decay: float = 0.0,
        maximize: bool = True,
        seed: int | None = None,
        dtype: np.dtype | type = np.float32,
    ) -> None:
        self.dtype = np.dtype(dtype)
        if self.dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
            raise bad_value("dtype", dtype, "use numpy.float32 or numpy.float64")
        theta = np.array(x0, dtype=self.dtype, copy=True)
        if theta.ndim != 1 or theta.size == 0:
            raise bad_value("x0", f"array of shape {theta.shape}", "use a non-empty 1-D vector")
        if not np.all(np.isfinite(theta)):
            raise bad_value("x0", "a vector with NaN/inf entries", "use finite initial parameters")
        self.sigma = _check_positive("sigma", sigma)
        self.learning_rate = _check_positive("learning_rate", learning_rate, allow_zero=True)
        if (
            not isinstance(population_size, (int, np.integer))
            or isinstance(population_size, bool)
            or population_size < 2
        ):
            raise bad_value("population_size", population_size, "use an integer >= 2")
        self.population_size = int(population_size)
        self.antithetic = bool(antithetic)
        if self.antithetic and self.population_size % 2:
            raise bad_value(
                "population_size",
                population_size,
                "antithetic sampling needs an even population (or set antithetic=False)",
            )
        if fitness_shaping not in FITNESS_SHAPINGS:
            raise bad_value("fitness_shaping", fitness_shaping, f"use one of {FITNESS_SHAPINGS}")
        self.fitness_shaping = fitness_shaping
        if optimizer not in OPTIMIZERS:
            raise bad_value("optimizer", optimizer, f"use one of {OPTIMIZERS}")
        self.optimizer = optimizer
        self.momentum = _check_unit_interval("momentum", momentum)
        self.beta1 = _check_unit_interval("beta1", beta1)
        self.beta2 = _check_unit_interval("beta2", beta2)
        self.epsilon = _check_positive("epsilon", epsilon)
        self.weight_decay = _check_positive("weight_decay", weight_decay, allow_zero=True)
        self.maximize = bool(maximize)
        if seed is not None and (not isinstance(seed, (int, np.integer)) or seed < 0):
            raise bad_value("seed", seed, "use a non-negative integer or None")
        self.seed = seed

        self.theta = theta
        self.generation = 0
        self.step_count = 0  # optimiser steps taken (Adam's t)
        self._m = np.zeros_like(theta)  # Adam first moment / SGD velocity
        self._v = np.zeros_like(theta)  # Adam second moment (unused by SGD)
        self._rng = np.random.Generator(np.random.PCG64(seed))
        self._cache: tuple[np.ndarray, np.ndarray] | None = None  # (seeds, noise) of last ask
        self._partial: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # (seeds, rows, noise)

    # ------------------------------------------------------------------ properties
    @property
    def num_params(self) -> int:
        """Length of the parameter vector."""
        return int(self.theta.size)

    @property
    def num_noise(self) -> int:
        """Number of noise vectors per generation."""
        return self.population_size // 2 if self.antithetic else self.population_size

    # ------------------------------------------------------------------ ask / tell
    def ask(self) -> Ask:
        """Draw the noise seeds of the next generation.

        Returns:
            An :class:`Ask` to pass to :meth:`candidates` and :meth:`tell`.
        """
        seeds = self._rng.integers(0, _SEED_HIGH, size=self.num_noise, dtype=np.int64)
        self._cache = self._partial = None
        return Ask(self.generation, seeds, self.antithetic, self.population_size)

    def noise(self, ask: Ask) -> np.ndarray:
        """Return the ``(num_noise, num_params)`` noise matrix of ``ask`` (cached per ask).

        Rows built for a slice of candidates of the same ask (a worker's replica) are reused,
        so a replica rebuilds only the other workers' rows for the update.
        """
        if self._cache is not None and np.array_equal(self._cache[0], ask.seeds):
            return self._cache[1]
        eps = np.empty((ask.seeds.size, self.num_params), dtype=self.dtype)
        missing = np.ones(ask.seeds.size, dtype=bool)
        partial = self._partial
        if partial is not None and np.array_equal(partial[0], ask.seeds):
            eps[partial[1]] = partial[2]
            missing[partial[1]] = False
        for row in np.flatnonzero(missing):
            eps[row] = noise_from_seed(int(ask.seeds[row]), self.num_params, self.dtype)
        self._cache, self._partial = (ask.seeds.copy(), eps), None
        return eps

    def candidates(
        self,
        ask: Ask,
        indices: np.ndarray | range | None = None,
        eps: np.ndarray | None = None,
    ) -> np.ndarray:
        """Build candidate parameter vectors ``theta + sign * sigma * eps``.

        Args:
            ask: The generation's seeds.
            indices: Candidate indices to build (default: all, in order). A worker builds only
                its slice; the values are identical to the full build.
            eps: The candidates' noise vectors (row ``i`` for candidate ``indices[i]``) when the
                caller has built them already; default: the cached noise of ``ask``, else
                rebuilt from the seeds.

        Returns:
            Array of shape ``(len(indices), num_params)`` and dtype :attr:`dtype`.
        """
        if indices is None:
            if eps is None:
                self.noise(ask)  # the full population: build (and cache) every noise vector once
            indices = np.arange(ask.population_size)
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= ask.population_size):
            raise bad_value("indices", idx.tolist(), f"use indices in [0, {ask.population_size})")
        sigma = self.dtype.type(self.sigma)
        rows, signs = ask.noise_rows(idx)
        signs = signs.astype(self.dtype)
        if eps is not None:
            if eps.shape != (idx.size, self.num_params) or eps.dtype != self.dtype:
                raise bad_value(
                    "eps", f"{eps.dtype} array of shape {eps.shape}",
                    f"use {self.dtype} of shape ({idx.size}, {self.num_params})",
                )
        elif self._cache is not None and np.array_equal(self._cache[0], ask.seeds):
            eps = self._cache[1][rows]
        else:
            unique, inverse = np.unique(rows, return_inverse=True)
            built = noise_matrix(ask.seeds[unique], self.num_params, self.dtype)
            self._partial = (ask.seeds, unique, built)  # reused by noise() for the update
            eps = built[inverse]
        return self.theta[None, :] + (signs * sigma)[:, None] * eps

    def slice_candidates(self, ask: Ask, indices: np.ndarray, noise_out: np.ndarray) -> np.ndarray:
        """:meth:`candidates` of a contiguous slice, writing the noise rows it owns into ``noise_out``.

        A slice owns the rows whose first candidate (``2r`` with antithetic sampling) it holds,
        so when several workers split the population, every row of the ``(num_noise,
        num_params)`` matrix ``noise_out`` is written by exactly one of them (the processes
        backend shares it through ``/dev/shm`` and passes it to :meth:`tell`).
        """
        idx = np.asarray(indices, dtype=np.int64)
        rows, _ = ask.noise_rows(idx)
        unique, inverse = np.unique(rows, return_inverse=True)
        eps = noise_matrix(ask.seeds[unique], self.num_params, self.dtype)
        owned = 2 * unique >= idx[0] if ask.antithetic else slice(None)
        noise_out[unique[owned]] = eps[owned]
        return self.candidates(ask, idx, eps=eps[inverse])

    def tell(self, ask: Ask, fitness: np.ndarray, noise: np.ndarray | None = None) -> TellStats:
        """Update theta from the fitness of the candidates of ``ask``.

        Args:
            ask: The :class:`Ask` the fitness belongs to.
            fitness: One value per candidate, in candidate order (higher is better when
                :attr:`maximize`).
            noise: The ``(num_noise, num_params)`` noise matrix of ``ask`` when it was built
                elsewhere (the processes backend's workers share theirs); default: the cached
                noise, else rebuilt from the seeds. It is read, never kept.

        Returns:
            Diagnostics of the update.

        Raises:
            ConfigError: If ``fitness`` or ``noise`` has the wrong shape.
            NonFiniteReturnError: If a fitness value is NaN or infinite (theta is unchanged).
        """
        f = np.asarray(fitness, dtype=np.float64).ravel()
        if f.size != ask.population_size:
            raise bad_value(
                "fitness", f"{f.size} values", f"give one value per candidate ({ask.population_size})"
            )
        bad = np.flatnonzero(~np.isfinite(f))
        if bad.size:
            raise NonFiniteReturnError(
                f"fitness of candidate {int(bad[0])} (generation {ask.generation}) is {f[bad[0]]}; "
                "ES refuses to update on NaN/inf returns: check the environment's rewards"
            )
        if noise is not None and (
            noise.shape != (ask.seeds.size, self.num_params) or noise.dtype != self.dtype
        ):
            raise bad_value(
                "noise", f"{noise.dtype} array of shape {noise.shape}",
                f"use {self.dtype} of shape ({ask.seeds.size}, {self.num_params})",
            )
        signed = f if self.maximize else -f
        weights = shape_fitness(signed, self.fitness_shaping)
        if ask.antithetic:
            weights = weights[0::2] - weights[1::2]
        eps = self.noise(ask) if noise is None else noise
        grad = _weighted_sum(weights.astype(self.dtype), eps) / self.dtype.type(
            ask.population_size * self.sigma
        )
        descent = -grad
        if self.weight_decay:
            descent = descent + self.dtype.type(self.weight_decay) * self.theta
        step = self._optimizer_step(descent)
        self.theta = self.theta + step
        self.generation = ask.generation + 1
        return TellStats(
            fitness_mean=float(f.mean()),
            fitness_std=float(f.std()),
            fitness_max=float(f.max()),
            fitness_min=float(f.min()),
            grad_norm=float(np.linalg.norm(grad)),
            step_norm=float(np.linalg.norm(step)),
            theta_norm=float(np.linalg.norm(self.theta)),
            learning_rate=float(self.learning_rate),
            sigma=float(self.sigma),
        )

    def _optimizer_step(self, grad: np.ndarray) -> np.ndarray:
        """Return the parameter change for a descent direction ``grad`` (updates moments)."""
        self.step_count += 1
        t = self.step_count
        dt = self.dtype.type
        if self.optimizer == "adam":
            self._m = dt(self.beta1) * self._m + dt(1.0 - self.beta1) * grad
            self._v = dt(self.beta2) * self._v + dt(1.0 - self.beta2) * (grad * grad)
            a = self.learning_rate * math.sqrt(1.0 - self.beta2**t) / (1.0 - self.beta1**t)
            return -dt(a) * self._m / (np.sqrt(self._v) + dt(self.epsilon))
        self._m = dt(self.momentum) * self._m + dt(1.0 - self.momentum) * grad
        return -dt(self.learning_rate) * self._m

    # ------------------------------------------------------------------ state
    def fingerprint(self) -> int:
        """CRC32 of theta, optimiser moments and counters (not the seed generator).

        Two optimisers that applied the same updates have the same fingerprint; worker replicas
        use it to check they are in step with the master.
        """
        crc = zlib.crc32(np.ascontiguousarray(self.theta).data)
        crc = zlib.crc32(np.ascontiguousarray(self._m).data, crc)
        crc = zlib.crc32(np.ascontiguousarray(self._v).data, crc)
        return zlib.crc32(f"{self.step_count}/{self.generation}".encode(), crc)

    def set_theta(self, theta: np.ndarray) -> None:
        """Replace the parameter vector (optimiser moments are kept)."""
        new = np.array(theta, dtype=self.dtype, copy=True).ravel()
        if new.size != self.num_params:
            raise bad_value(
                "theta", f"vector of length {new.size}", f"use length {self.num_params}"
            )
        self.theta = new
        self._cache = self._partial = None

    def state_dict(self) -> dict[str, Any]:
        """Return a deep copy of everything needed to continue bit-for-bit.

        Returns:
            A dict of plain Python / NumPy values (picklable), including the configuration,
            theta, optimiser moments, counters and the seed generator's exact state.
        """
        return {
            "config": self.config(),
            "theta": self.theta.copy(),
            "m": self._m.copy(),
            "v": self._v.copy(),
            "generation": self.generation,
            "step_count": self.step_count,
            "rng_state": copy.deepcopy(self._rng.bit_generator.state),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` (configuration, parameters, moments, RNG state).

        Raises:
            ConfigError: If the state is incomplete or its vectors have the wrong length.
        """
        missing = {"config", "theta", "m", "v", "generation", "step_count", "rng_state"} - set(state)
        if missing:
            raise bad_value("state", f"dict missing {sorted(missing)}", "pass OpenAIES.state_dict()")
        cfg = dict(state["config"])
        if cfg.get("num_params") != self.num_params:
            raise bad_value(
                "state",
                f"state for {cfg.get('num_params')} parameters",
                f"this optimiser has {self.num_params} parameters",
            )
        for key in _HYPERPARAMETERS:
            setattr(self, key, cfg[key])
        self.dtype = np.dtype(cfg["dtype"])
        self.theta = np.array(state["theta"], dtype=self.dtype, copy=True)
        self._m = np.array(state["m"], dtype=self.dtype, copy=True)
        self._v = np.array(state["v"], dtype=self.dtype, copy=True)
        self.generation = int(state["generation"])
        self.step_count = int(state["step_count"])
        self._rng = np.random.Generator(np.random.PCG64())
        self._rng.bit_generator.state = copy.deepcopy(state["rng_state"])
        self._cache = self._partial = None

    def config(self) -> dict[str, Any]:
        """Return the hyperparameters as a dict (the ``config`` entry of :meth:`state_dict`)."""
        return {
            "num_params": self.num_params,
            **{key: getattr(self, key) for key in _HYPERPARAMETERS},
            "dtype": self.dtype.str,
        }

    @classmethod
    def from_state_dict(cls, state: dict[str, Any]) -> OpenAIES:
        """Build an optimiser from a :meth:`state_dict` (used by worker replicas)."""
        cfg = dict(state["config"])
        es = cls(np.asarray(state["theta"]), **{key: cfg[key] for key in _HYPERPARAMETERS},
                 dtype=np.dtype(cfg["dtype"]))
        es.load_state_dict(state)
        return es

    def __getstate__(self) -> dict[str, Any]:
        """Pickle without the noise caches (rebuilt from the seeds when needed)."""
        return {**self.__dict__, "_cache": None, "_partial": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickle, also optimisers pickled before the slice cache existed (older saved models)."""
        self.__dict__.update(state)
        self._cache = self._partial = None


__all__ = [
    "FITNESS_SHAPINGS",
    "OPTIMIZERS",
    "Ask",
    "OpenAIES",
    "TellStats",
    "centered_ranks",
    "noise_from_seed",
    "noise_matrix",
    "shape_fitness",
    "zscore",
]


def _weighted_sum(weights: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """``weights @ eps``, summed in a fixed order whatever the BLAS thread count.

    A multi-threaded BLAS splits the reduction differently with 1 and 2 threads, so the same
    generation would give different last bits in a 1-thread worker replica and a 2-thread
    master. Accumulating row by row costs ``len(weights)`` vector operations and is exactly
    reproducible everywhere.
    """
    out = np.zeros(eps.shape[1], dtype=eps.dtype)
    for w, row in zip(weights, eps, strict=True):
        out += w * row
    return out
