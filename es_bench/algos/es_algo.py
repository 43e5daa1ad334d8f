"""``ESAlgo``: OpenAI-ES as a Stable-Baselines3 algorithm.

``ESAlgo`` is to :class:`~es_bench.algos.population_algorithm.PopulationAlgorithm` what SB3's
``PPO`` is to ``OnPolicyAlgorithm``: it holds the OpenAI-ES hyperparameters and builds the
:class:`~es_bench.algos.es_core.OpenAIES` strategy; the generation loop (backend, rollouts,
update of master and replicas, callbacks, logs, save/load) is the base class's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.type_aliases import GymEnv, Schedule

from es_bench.algos.es_core import OpenAIES
from es_bench.algos.policies import ESPolicy
from es_bench.algos.population_algorithm import ESProgressBarCallback, PopulationAlgorithm


class ESAlgo(PopulationAlgorithm):
    """OpenAI Evolution Strategies with an SB3 interface (``learn``, ``predict``, ``save``/``load``).

    The strategy is :class:`~es_bench.algos.es_core.OpenAIES`; the SB3 side (learning loop,
    backends, observation normalization, saving) is
    :class:`~es_bench.algos.population_algorithm.PopulationAlgorithm`.

    Args:
        policy: ``"MlpPolicy"``, ``"CnnPolicy"`` or an :class:`ESPolicy` subclass.
        env: An env id or ``EnvSpec`` (lanes built from it: the native vector env where it has
            one), a ``gym.Env`` (used as given: every lane is a copy of it, wrappers and
            attributes included; one that cannot be pickled is played in-process, serial
            backend only) or an SB3 ``VecEnv`` (used as given, serial backend only; a
            ``VecNormalize`` is refused: ES normalises observations itself).
        population_size: Candidates per generation (even with antithetic sampling).
        sigma: Parameter-noise standard deviation (> 0).
        learning_rate: Optimiser step size, or a schedule of the remaining progress (1 -> 0).
        episodes_per_candidate: Episodes averaged into each candidate's fitness.
        antithetic: Mirrored noise pairs.
        fitness_shaping: ``"centered_rank"``, ``"zscore"`` or ``"none"``.
        optimizer: ``"adam"`` or ``"sgd"``.
        momentum: SGD momentum.
        beta1: Adam beta1.
        beta2: Adam beta2.
        weight_decay: L2 coefficient.
        normalize_observations: Running observation normalization (``None``: on for non-image
            Box observations).
        clip_obs: Clip bound of normalized observations (VecNormalize's ``clip_obs``).
        max_episode_steps: Cap on training episode length (``None``: the env spec's limit).
        backend: ``"serial"``, ``"processes"``, ``"ray"`` or ``"auto"`` (processes for envs
            stepped in Python when several cores are available; serial for native vector envs
            and VecEnvs). All give the same results for the same seed.
        n_workers: Workers of the processes or Ray backend (``None``: all cores / the Ray
            cluster's CPUs).
        backend_kwargs: Options of the backend, checked at construction (an unknown name is a
            ``ConfigError`` listing the valid ones) and saved with the model like ``backend``
            (``ESAlgo.load(path, backend_kwargs={...})`` replaces them): ``start_method`` for
            ``"processes"`` (and ``"auto"``); ``address``, ``num_cpus_per_worker``,
            ``max_restarts``, ``max_slice_failures``, ``recovery_timeout_s``,
            ``startup_timeout_s``, ``scheduling_strategy`` for ``"ray"`` (see
            :class:`~es_bench.algos.ray_backend.RayBackend`).
        vectorization_mode: ``"auto"``, ``"vector_entry_point"``, ``"sync"`` or ``"async"``.
        batched_forward: ``"auto"``, ``"numpy"`` or ``"torch"``.
        stats_window_size: Episodes averaged for ``rollout/ep_rew_mean``.
        tensorboard_log: TensorBoard log directory.
        policy_kwargs: Policy keyword arguments (``net_arch``, ``activation_fn``, ...).
        verbose: 0 silent, 1 info (log table), 2 debug.
        seed: Seed of every random generator (``None``: random).
        device: Torch device of the policy.
        _init_setup_model: Build the model now (``False`` is used by :meth:`load`).
    """

    es: OpenAIES
    #: ``load`` overrides that rebuild the strategy from its saved state (docs/saving.md).
    _strategy_keys = ("sigma", "population_size", "antithetic", "fitness_shaping", "optimizer",
                      "momentum", "beta1", "beta2", "weight_decay")

    def __init__(
        self,
        policy: str | type[ESPolicy],
        env: GymEnv | str,
        population_size: int = 16,
        sigma: float = 0.05,
        learning_rate: float | Schedule = 0.01,
        episodes_per_candidate: int = 1,
        antithetic: bool = True,
        fitness_shaping: str = "centered_rank",
        optimizer: str = "adam",
        momentum: float = 0.9,
        beta1: float = 0.9,
        beta2: float = 0.999,
        weight_decay: float = 0.0,
        normalize_observations: bool | None = None,
        clip_obs: float = 10.0,
        max_episode_steps: int | None = None,
        backend: str = "auto",
        n_workers: int | None = None,
        backend_kwargs: dict[str, Any] | None = None,
        vectorization_mode: str = "auto",
        batched_forward: str = "auto",
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            population_size=population_size,
            episodes_per_candidate=episodes_per_candidate,
            normalize_observations=normalize_observations,
            clip_obs=clip_obs,
            max_episode_steps=max_episode_steps,
            backend=backend,
            n_workers=n_workers,
            backend_kwargs=backend_kwargs,
            vectorization_mode=vectorization_mode,
            batched_forward=batched_forward,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            seed=seed,
            device=device,
        )
        self.sigma = sigma
        self.antithetic = antithetic
        self.fitness_shaping = fitness_shaping
        self.optimizer = optimizer
        self.momentum = momentum
        self.beta1 = beta1
        self.beta2 = beta2
        self.weight_decay = weight_decay
        if _init_setup_model:
            self._setup_model()

    def _make_strategy(self, theta0: np.ndarray, learning_rate: float, seed: int) -> OpenAIES:
        """The OpenAI-ES optimiser (maximising returns) from the policy's initial parameters."""
        return OpenAIES(
            theta0,
            sigma=self.sigma,
            learning_rate=learning_rate,
            population_size=self.population_size,
            antithetic=self.antithetic,
            fitness_shaping=self.fitness_shaping,
            optimizer=self.optimizer,
            momentum=self.momentum,
            beta1=self.beta1,
            beta2=self.beta2,
            weight_decay=self.weight_decay,
            maximize=True,
            seed=seed,
        )

    def _refit_strategy(self) -> None:
        """Rebuild the loaded optimiser with the model's hyperparameters (``load`` overrides).

        Keeps the mean, the moments, the step count and the noise generator; a change of
        ``optimizer`` (Adam moments are not SGD's velocity) starts from zero moments.

        Raises:
            ConfigError: If a new value is invalid (e.g. an odd population with antithetic).
        """
        state = self.es.state_dict()
        config = state["config"]
        if self.optimizer != config["optimizer"]:
            state.update(m=np.zeros_like(state["m"]), v=np.zeros_like(state["v"]), step_count=0)
        config.update({key: getattr(self, key) for key in self._strategy_keys})
        self.es = OpenAIES.from_state_dict(state)


__all__ = ["ESAlgo", "ESProgressBarCallback"]
