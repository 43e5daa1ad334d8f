"""``PopulationAlgorithm``: a population-based ask/tell strategy as a Stable-Baselines3 algorithm.

``ESAlgo`` (:mod:`es_bench.algos.es_algo`) is to this class what SB3's ``PPO`` is to
``OnPolicyAlgorithm``: it adds its hyperparameters and builds its strategy
(:meth:`PopulationAlgorithm._make_strategy`, any :class:`~es_bench.algos.strategy.AskTellStrategy`);
the rest is here. Each generation (one ``learn`` iteration):

1. the model draws ``E`` episode seeds and asks its backend (:mod:`es_bench.algos.backends`)
   to evaluate a generation: the backend asks the strategy for the noise seeds and evaluates the
   ``P`` candidates x ``E`` episodes in lockstep with one batched forward pass per step
   (:mod:`es_bench.algos.rollouts`);
2. the callbacks' ``on_step`` runs once per lockstep step of those rollouts, ``num_timesteps``
   growing by the lanes stepped at that step, before anything is updated
   (:mod:`es_bench.algos.callbacks`); a ``False`` stops training and discards the generation;
3. the backend tells the master strategy and its workers' replicas the fitness with the current
   learning rate; the policy receives the new parameters and the observation statistics absorb
   the observations the candidates saw (Salimans et al. 2017);
4. ``num_timesteps`` has grown by the exact number of env steps of those episodes; callbacks
   marked :func:`~es_bench.algos.callbacks.per_generation` run once (es_bench's protocol runner
   evaluates there) and logs are written every ``log_interval`` generations.

Everything that determines the future (parameters, optimiser moments, both random generators,
observation statistics, counters) is saved by :meth:`save`, so a model saved between
generations and loaded again continues exactly as if it had never stopped. es_bench's fields are
saved as JSON and ``.npy`` arrays beside SB3's entries (:mod:`es_bench.algos.model_state`), never
pickled; SB3's own part of the zip is its usual cloudpickle (docs/security.md).
"""

from __future__ import annotations

import io
import json
import pathlib
import sys
import time
import zipfile
from abc import abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.save_util import load_from_zip_file, open_path
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import safe_mean

from es_bench.algos import model_state
from es_bench.algos.backend_base import Evaluated
from es_bench.algos.backends import (
    Backend,
    WorkerSetup,
    backend_names,
    check_backend_kwargs,
    make_backend,
    resolve_backend,
)
from es_bench.algos.batched import spec_from_policy
from es_bench.algos.callbacks import ESProgressBarCallback, GenerationCallbacks, StepLayout
from es_bench.algos.lanes import VECTORIZATION_MODES, EnvRecipe, recipe_for, refuse_vec_normalize
from es_bench.algos.load_overrides import check_load_overrides
from es_bench.algos.policies import CnnPolicy, ESPolicy, MlpPolicy, check_spaces
from es_bench.algos.rollouts import (
    EvalSettings,
    EvalTask,
    NonFiniteObservationError,
    PopulationResult,
    Pulse,
)
from es_bench.algos.strategy import AskTellStrategy
from es_bench.errors import ConfigError, bad_value

SelfPopulationAlgorithm = TypeVar("SelfPopulationAlgorithm", bound="PopulationAlgorithm")

_SEED_BOUND = 2**31 - 1
_GIVE_A_MODEL = "give a file written by model.save(...)"
#: Attributes rebuilt at run time, never saved.
_RUNTIME_FIELDS = ("_backend", "_env_recipe", "_forward_spec")
#: es_bench objects saved through their own arrays-and-JSON encodings (see ``model_state``).
_OBJECT_FIELDS = ("es", "obs_rms", "_episode_rng")
#: The policy buffers that hold the observation statistics.
_OBS_STATS_KEYS = ("obs_mean", "obs_var", "obs_count")
#: What the pickles of zips written before ``model_state.FORMAT`` must hold.
_LEGACY_TYPES: dict[str, type] = {
    "es": object,
    "obs_rms": RunningMeanStd,
    "_episode_rng": np.random.Generator,
}


@dataclass(frozen=True)
class _Pending:
    """A generation evaluated but not yet told (between the per-step callbacks and the update)."""

    backend: Backend
    evaluated: Evaluated
    learning_rate: float
    timesteps_before: int


class PopulationAlgorithm(BaseAlgorithm):
    """An SB3 algorithm whose update is an ask/tell strategy over populations a backend evaluates.

    Subclasses implement :meth:`_make_strategy`, take their own hyperparameters, pass the rest
    on and call ``self._setup_model()`` (unless loading); see
    :class:`~es_bench.algos.es_algo.ESAlgo` for the meaning of each argument.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
    }
    policy: ESPolicy
    es: AskTellStrategy

    def __init__(
        self,
        policy: str | type[ESPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 0.01,
        *,
        population_size: int = 16,
        episodes_per_candidate: int = 1,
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
    ) -> None:
        if isinstance(policy, str):
            if policy not in self.policy_aliases:
                raise bad_value("policy", policy, f"use one of {sorted(self.policy_aliases)}")
            policy = self.policy_aliases[policy]
        if vectorization_mode not in VECTORIZATION_MODES:
            raise bad_value("vectorization_mode", vectorization_mode, f"use one of {VECTORIZATION_MODES}")
        if backend != "auto" and backend not in backend_names():
            raise bad_value("backend", backend, f"use 'auto' or one of {', '.join(backend_names())}")
        self.vectorization_mode = vectorization_mode
        self._env_recipe: EnvRecipe | None = recipe_for(env, vectorization_mode) if env is not None else None
        if isinstance(env, EnvSpec):
            env = gym.make(env)
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=learning_rate,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            support_multi_env=True,
            seed=seed,
        )
        self.population_size = population_size
        self.episodes_per_candidate = episodes_per_candidate
        self.normalize_observations = normalize_observations
        self.clip_obs = clip_obs
        self.obs_norm_epsilon = 1e-8
        self.max_episode_steps = max_episode_steps
        self.backend = backend
        self.n_workers = n_workers
        self.backend_kwargs = {} if backend_kwargs is None else backend_kwargs
        self.batched_forward = batched_forward
        self.es = None  # type: ignore[assignment]  # built by _setup_model (or restored by load)
        self._episode_rng: np.random.Generator | None = None
        self._backend: Backend | None = None

    # ------------------------------------------------------------------ setup
    def _validate(self) -> None:
        check_spaces(self.observation_space, self.action_space)
        e = self.episodes_per_candidate
        if not isinstance(e, (int, np.integer)) or isinstance(e, bool) or e < 1:
            raise bad_value("episodes_per_candidate", e, "use an integer >= 1")
        m = self.max_episode_steps
        if m is not None and (not isinstance(m, (int, np.integer)) or m < 1):
            raise bad_value("max_episode_steps", m, "use an integer >= 1 or None")
        if not (isinstance(self.clip_obs, (int, float)) and self.clip_obs > 0):
            raise bad_value("clip_obs", self.clip_obs, "use a number > 0")
        if self.batched_forward not in ("auto", "numpy", "torch"):
            raise bad_value("batched_forward", self.batched_forward, "use 'auto', 'numpy' or 'torch'")
        if self.n_workers is not None and (not isinstance(self.n_workers, int) or self.n_workers < 1):
            raise bad_value("n_workers", self.n_workers, "use an integer >= 1 or None (all cores)")
        if not callable(self.learning_rate):
            lr = self.learning_rate
            if not isinstance(lr, (int, float)) or isinstance(lr, bool) or not np.isfinite(lr) or lr < 0:
                raise bad_value("learning_rate", lr, "use a finite number >= 0 or a schedule")
        check_backend_kwargs(self.backend, self.backend_kwargs)

    def _setup_model(self) -> None:
        """Build the policy, the strategy (unless loaded) and the observation statistics."""
        self._validate()
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        if self.normalize_observations is None:
            self.normalize_observations = not is_image_space(self.observation_space, check_channels=False)
        given_rms = self.__dict__.pop("obs_rms", None)  # SB3's load puts saved fields in __dict__
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            normalize_observations=bool(self.normalize_observations),
            clip_obs=self.clip_obs,
            obs_norm_epsilon=self.obs_norm_epsilon,
            **self.policy_kwargs,
        )
        self.policy = self.policy.to(self.device)
        self.policy.set_training_mode(False)
        self._forward_spec = spec_from_policy(self.policy)
        if given_rms is not None:
            self.obs_rms = given_rms
        if self.es is None:
            seed = self.seed
            if seed is None:
                seed = int(np.random.SeedSequence().entropy % _SEED_BOUND)
            strategy_ss, episode_ss = np.random.SeedSequence(seed).spawn(2)
            strategy_seed = int(strategy_ss.generate_state(1, np.uint64)[0] >> np.uint64(1))
            lr0 = float(self.lr_schedule(1.0))
            self.es = self._make_strategy(self.policy.get_flat_params(), lr0, strategy_seed)
            self._episode_rng = np.random.Generator(np.random.PCG64(episode_ss))

    @abstractmethod
    def _make_strategy(self, theta0: np.ndarray, learning_rate: float, seed: int) -> AskTellStrategy:
        """Build the strategy that starts from the policy's parameters ``theta0``.

        Args:
            theta0: The initial policy parameters (float32, ``get_flat_params`` order).
            learning_rate: The schedule's initial value (each generation sets the current one).
            seed: Seed of the strategy's own random generator (derived from the model's seed).
        """

    def _excluded_save_params(self) -> list[str]:
        """SB3's exclusions, the run-time attributes and every es_bench field (saved by :meth:`save`)."""
        return [*super()._excluded_save_params(), *_RUNTIME_FIELDS, *self._es_bench_fields()]

    def _es_bench_fields(self) -> list[str]:
        """The attributes es_bench adds to SB3's (hyperparameters, strategy, statistics, generator)."""
        names = [n for n in vars(self) if n not in model_state.SB3_FIELDS and n not in _RUNTIME_FIELDS]
        return names if "obs_rms" in names else [*names, "obs_rms"]  # a property of the policy's buffers

    # ------------------------------------------------------------------ parameters
    def get_flat_params(self) -> np.ndarray:
        """Return the policy parameters as one float32 vector (``parameters_to_vector`` order)."""
        return self.policy.get_flat_params()

    def set_flat_params(self, vec: np.ndarray) -> None:
        """Set the policy (and the strategy's mean) from a flat vector in :meth:`get_flat_params` order."""
        self.policy.set_flat_params(vec)
        self.es.set_theta(self.policy.get_flat_params())

    def set_parameters(
        self,
        load_path_or_dict: str | dict[str, Any],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """Load policy parameters (SB3 semantics) and make them the strategy's mean.

        The policy's parameters include its observation statistics (``policy.obs_mean``,
        ``obs_var``, ``obs_count``); parameters without them (zips saved before the statistics
        moved into the policy) keep the model's current statistics.
        """
        params = load_path_or_dict
        if not isinstance(params, dict):
            _, params, _ = load_from_zip_file(params, device=device, load_data=False)
        params = _with_obs_stats(params, self.policy)
        super().set_parameters(params, exact_match=exact_match, device=device)
        if self.es is not None:
            self.es.set_theta(self.policy.get_flat_params())

    @property
    def obs_rms(self) -> RunningMeanStd | None:
        """The observation statistics: a ``RunningMeanStd`` view of the policy's buffers (None when off).

        Reading ``mean``/``var`` gives read-only copies; ``update``, ``update_from_moments`` and
        assigning ``model.obs_rms = rms`` write into ``model.policy`` (so ``policy.save``,
        ``state_dict`` and ``get_parameters`` carry them).
        """
        policy = getattr(self, "policy", None)
        if policy is None:
            return self.__dict__.get("obs_rms")
        return policy.obs_rms

    @obs_rms.setter
    def obs_rms(self, value: RunningMeanStd | None) -> None:
        policy = getattr(self, "policy", None)
        if policy is None:  # before _setup_model, which moves it into the policy
            self.__dict__["obs_rms"] = value
        elif value is not None:
            policy.set_obs_stats(value)
        elif policy.normalize_observations:
            raise bad_value(
                "obs_rms", None, "this model normalises observations; give a RunningMeanStd of its shape"
            )

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """``clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)`` as float32, like VecNormalize.

        The same numbers as ``VecNormalize.normalize_obs`` with these statistics, ``epsilon`` and
        ``clip_obs`` (float64 arithmetic, float32 result), as the training forward pass and as
        ``model.policy``'s own forward. Returns ``obs`` unchanged when observation normalization
        is off.
        """
        return self.policy.normalize_obs(obs)

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Return the policy's action for raw observations (the policy normalises them); deterministic."""
        return self.policy.predict(observation, state, episode_start, deterministic)

    # ------------------------------------------------------------------ backend
    def _settings(self) -> EvalSettings:
        cap = self.max_episode_steps
        if cap is None and self._env_recipe is not None:
            cap = self._env_recipe.max_episode_steps
        return EvalSettings(
            episodes_per_candidate=int(self.episodes_per_candidate),
            normalize_obs=bool(self.normalize_observations),
            clip_obs=float(self.clip_obs),
            obs_norm_epsilon=float(self.obs_norm_epsilon),
            max_episode_steps=cap,
            collect_obs_stats=bool(self.normalize_observations),
        )

    def _setup(self) -> WorkerSetup:
        return WorkerSetup(
            recipe=self._env_recipe,
            forward_spec=self._forward_spec,
            forward_kind=self.batched_forward,
            device=str(self.device),
            settings=self._settings(),
            population_size=self.population_size,
        )

    def resolved_backend(self) -> str:
        """The backend name ``"auto"`` resolves to for this model's env."""
        return resolve_backend(self.backend, self._setup(), self.n_workers)

    def _make_backend(self) -> Backend:
        return make_backend(
            self.backend, self.es, self._setup(), self.n_workers, self.backend_kwargs, venv=self.env
        )

    def _get_backend(self) -> Backend:
        if self._backend is None:
            self._backend = self._make_backend()
        elif self._backend.strategy is not self.es:
            self._backend.sync(self.es)  # the model was given another optimiser object
        return self._backend

    def close(self) -> None:
        """Stop worker processes and close the population's environments."""
        if self._backend is not None:
            self._backend.close()
            self._backend = None

    def set_env(self, env: GymEnv | str, force_reset: bool = True) -> None:
        """Replace the environment (ids are accepted); the population lanes are rebuilt."""
        recipe = recipe_for(env, self.vectorization_mode)
        if isinstance(env, (str, EnvSpec)):
            env = gym.make(env)
        super().set_env(env, force_reset=force_reset)
        self.close()
        self._env_recipe = recipe

    # ------------------------------------------------------------------ learning
    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> GenerationCallbacks:
        """SB3's callback handling, split into per-step and per-generation callbacks.

        SB3's ``ProgressBarCallback`` (which counts ``num_envs`` per call) is replaced by
        :class:`~es_bench.algos.callbacks.ESProgressBarCallback` (see :mod:`es_bench.algos.callbacks`).
        """
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if callback is not None and not isinstance(callback, BaseCallback):
            callback = ConvertCallback(callback)
        callbacks = GenerationCallbacks.build(callback, progress_bar)
        callbacks.init_callback(self)
        return callbacks

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ) -> tuple[int, BaseCallback]:
        if self.env is None:
            raise ConfigError(
                "ESAlgo has no environment to learn on; pass env= to ESAlgo.load(...) or call "
                "model.set_env(env) first"
            )
        if not isinstance(total_timesteps, (int, np.integer)) or total_timesteps < 0:
            raise bad_value("total_timesteps", total_timesteps, "use an integer >= 0")
        return super()._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )

    def learn(
        self: SelfPopulationAlgorithm,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int | None = 1,
        tb_log_name: str = "ESAlgo",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfPopulationAlgorithm:
        """Run generations until ``total_timesteps`` env steps have been used.

        Callbacks see training in env steps, as with an SB3 VecEnv whose envs are the lanes:
        after a generation's rollouts and before its update, ``on_step`` runs once per lockstep
        step with ``num_timesteps`` advanced by the lanes stepped at that step (so
        ``EvalCallback(eval_freq=...)`` and ``CheckpointCallback(save_freq=...)`` count lockstep
        steps, and an evaluation at ``num_timesteps`` sees the parameters of that moment);
        ``locals`` hold ``dones`` and ``infos`` per lane (Monitor's ``{"episode": ...}`` for the
        episodes ending at that step). A ``False`` stops training and discards the generation in
        progress: no update, and the model (``num_timesteps``, random generators included) is
        left as it was when the generation began, so ``save`` + ``load`` + ``learn`` continue
        bit for bit. Callbacks marked :func:`~es_bench.algos.callbacks.per_generation` run
        once per generation, after the update (their ``False`` keeps that update).

        Args:
            total_timesteps: Env-step budget (a lower bound: the last generation completes).
            callback: SB3 callback(s), a list of them, or a function ``(locals, globals) -> bool``.
            log_interval: Dump logs every this many generations (``None``: never).
            tb_log_name: TensorBoard run name.
            reset_num_timesteps: Reset the step counter (``False`` continues a previous run).
            progress_bar: Show a tqdm/rich progress bar in env steps.

        Returns:
            The model.
        """
        total_timesteps, callback = self._setup_learn(
            total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar
        )
        assert isinstance(callback, GenerationCallbacks)
        callback.on_training_start(locals(), globals())
        backend = self._get_backend()
        iteration = 0
        while self.num_timesteps < total_timesteps:
            self._update_current_progress_remaining(self.num_timesteps, total_timesteps)
            callback.on_rollout_start()
            rewind = self._rewind_point() if callback.per_step else None
            pending = self._evaluate_generation(backend, callback)
            if rewind is not None:
                try:
                    go_on = self._replay_steps(callback, pending, total_timesteps, iteration)
                except BaseException:
                    self._rewind(rewind)
                    raise
                if not go_on:
                    self._rewind(rewind)
                    break
            callback.on_rollout_end()
            result = self._finish_generation(pending)
            iteration += 1
            if callback.per_generation:
                # What per-generation callbacks read from ``locals``: every episode of the generation.
                dones = np.ones(result.returns.size, dtype=bool)
                infos = [
                    {"episode": {"r": float(r), "l": int(n)}}
                    for r, n in zip(result.returns.ravel(), result.lengths.ravel(), strict=True)
                ]
                if not callback.on_generation_end(locals()):
                    break
            if log_interval is not None and iteration % log_interval == 0:
                self.dump_logs(iteration)
        callback.on_training_end()
        return self

    def _rewind_point(self) -> tuple[dict[str, Any], dict[str, Any], int]:
        """What a generation's ask and seed draws change (restored by :meth:`_rewind`)."""
        return self.es.state_dict(), self._episode_rng.bit_generator.state, self.num_timesteps

    def _rewind(self, point: tuple[dict[str, Any], dict[str, Any], int]) -> None:
        """Undo a generation that was evaluated but not told (its ask, its seeds, its steps)."""
        state, rng_state, timesteps = point
        load = getattr(self.es, "load_state_dict", None)
        if callable(load):
            load(state)
        else:
            self.es = type(self.es).from_state_dict(state)  # the backend re-syncs its replicas
        self._episode_rng.bit_generator.state = rng_state
        self.num_timesteps = timesteps

    def _replay_steps(
        self, callbacks: GenerationCallbacks, pending: _Pending, total_timesteps: int, iteration: int
    ) -> bool:
        """The per-step ``on_step`` calls of an evaluated generation; ``False`` if one stops training.

        A callback that raises leaves the model as a ``False`` does (the generation undone).
        """
        result = pending.evaluated.result
        if self._env_recipe is None:  # an SB3 VecEnv, its slots handed the next episode as one ends
            layout = StepLayout.slots(result.lengths, self.env.num_envs)
        else:
            layout = StepLayout.lockstep(result.lengths)
        base = {
            "self": self,
            "callback": callbacks,
            "total_timesteps": total_timesteps,
            "iteration": iteration,
            "result": result,
        }
        elapsed = time.time() - self.start_time / 1e9
        return callbacks.on_env_steps(self, layout, result.returns.ravel(), base, elapsed)

    def _evaluate_generation(
        self, backend: Backend, callbacks: GenerationCallbacks | None = None
    ) -> _Pending:
        """Draw the episode seeds and have ``backend`` evaluate a generation (nothing updated yet).

        Callbacks with a rollout-progress hook hear of the generation while it plays
        (:data:`~es_bench.algos.callbacks.ROLLOUT_PROGRESS_ATTR`).
        """
        seeds = self._episode_rng.integers(0, _SEED_BOUND, size=int(self.episodes_per_candidate))
        mean = var = None
        if self.normalize_observations:
            mean, var = self.obs_rms.mean.copy(), self.obs_rms.var.copy()
        lr = float(self.lr_schedule(self._current_progress_remaining))
        pulse = None
        if callbacks is not None and callbacks.on_progress:
            start, progress = int(self.num_timesteps), callbacks.rollout_progress
            pulse = Pulse(lambda played: progress(start + played))
        evaluated = backend.evaluate_generation(EvalTask(seeds, mean, var), pulse)
        return _Pending(backend, evaluated, lr, int(self.num_timesteps))

    def _finish_generation(self, pending: _Pending) -> PopulationResult:
        """Update strategy, policy and statistics from an evaluated generation; return the rollouts."""
        lr = pending.learning_rate
        gen = pending.backend.update(pending.evaluated, lr)
        result, stats = gen.result, gen.stats
        self.policy.set_flat_params(self.es.theta)
        moments = result.obs_moments()
        if moments is not None and self.obs_rms is not None:
            if not (np.isfinite(moments[0]).all() and np.isfinite(moments[1]).all()):
                raise NonFiniteObservationError(
                    f"the observations of generation {self._n_updates} have a NaN/inf mean or variance; "
                    "ES refuses to update its observation statistics with them: check the env's observations"
                )
            self.obs_rms.update_from_moments(*moments)
        self.num_timesteps = pending.timesteps_before + result.env_steps
        self._n_updates += 1
        self._episode_num += result.returns.size
        now = time.time() - self.start_time / 1e9
        self.ep_info_buffer.extend(
            {"r": float(r), "l": int(n), "t": now}
            for r, n in zip(result.returns.ravel(), result.lengths.ravel(), strict=True)
        )
        for key, value in (
            ("train/learning_rate", lr), ("train/sigma", stats.sigma),
            ("train/fitness_mean", stats.fitness_mean), ("train/fitness_std", stats.fitness_std),
            ("train/fitness_max", stats.fitness_max), ("train/fitness_min", stats.fitness_min),
            ("train/grad_norm", stats.grad_norm), ("train/step_norm", stats.step_norm),
            ("train/param_norm", stats.theta_norm), ("train/update_ratio", stats.update_ratio),
        ):
            self.logger.record(key, value)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("rollout/generation_steps", result.env_steps)
        self.logger.record("rollout/idle_lane_steps", result.idle_steps)
        self.logger.record("time/eval_seconds", gen.eval_seconds)
        self.logger.record("time/eval_cpu_seconds", result.cpu_seconds)
        self.logger.record("time/update_seconds", gen.update_seconds)
        return result

    def dump_logs(self, iteration: int = 0) -> None:
        """Write the logs (SB3 keys: ``rollout/ep_rew_mean``, ``time/fps``, ``train/...``)."""
        time_elapsed = max((time.time_ns() - self.start_time) / 1e9, sys.float_info.epsilon)
        fps = int((self.num_timesteps - self._num_timesteps_at_start) / time_elapsed)
        self.logger.record("time/iterations", iteration, exclude="tensorboard")
        self.logger.record("time/generations", self._n_updates, exclude="tensorboard")
        if self.ep_info_buffer:
            self.logger.record("rollout/ep_rew_mean", safe_mean([ep["r"] for ep in self.ep_info_buffer]))
            self.logger.record("rollout/ep_len_mean", safe_mean([ep["l"] for ep in self.ep_info_buffer]))
        self.logger.record("time/fps", fps)
        self.logger.record("time/time_elapsed", int(time_elapsed), exclude="tensorboard")
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(step=self.num_timesteps)

    # ------------------------------------------------------------------ saving and loading
    def save(
        self,
        path: str | pathlib.Path | io.BufferedIOBase,
        exclude: list[str] | None = None,
        include: list[str] | None = None,
    ) -> None:
        """Save the model as SB3 does, with es_bench's own fields as JSON and ``.npy`` arrays.

        SB3's part of the zip (``data``, ``policy.pth``, ...) is written by SB3; every field
        es_bench adds (hyperparameters, the strategy's ``state_dict()``, the observation
        statistics, the episode-seed generator) goes to ``es_bench/state.json`` and
        ``es_bench/arrays/*.npy`` (see :mod:`es_bench.algos.model_state`), never to a pickle.

        Raises:
            ConfigError: If an es_bench field holds something that is neither JSON nor an array
                (e.g. an object in ``backend_kwargs``); nothing is written then.
        """
        own = [n for n in self._es_bench_fields() if n not in set(exclude or ())]
        fields = {n: getattr(self, n) for n in own if n not in _OBJECT_FIELDS}
        objects = self._object_states([n for n in _OBJECT_FIELDS if n in own])
        include = None if include is None else [n for n in include if n not in own]
        buffer = io.BytesIO()
        super().save(buffer, exclude=exclude, include=include)
        model_state.append_state(buffer, fields, objects)
        file = open_path(path, "w", verbose=0, suffix="zip")
        try:
            file.write(buffer.getvalue())
        finally:
            if isinstance(path, (str, pathlib.Path)):
                file.close()

    def _object_states(self, names: list[str]) -> dict[str, Any]:
        encoders = {
            "es": lambda: None if self.es is None else self.es.state_dict(),
            "obs_rms": lambda: model_state.rms_state(self.obs_rms),
            "_episode_rng": lambda: model_state.generator_state(self._episode_rng),
        }
        return {n: encoders[n]() for n in names}

    def _restore_objects(self, states: dict[str, Any]) -> None:
        """Put back :meth:`_object_states` (``None`` keeps what ``_setup_model`` built)."""
        decoders = {
            "es": lambda state: type(self.es).from_state_dict(state),
            "obs_rms": model_state.rms_from_state,
            "_episode_rng": model_state.generator_from_state,
        }
        for name, state in states.items():
            if name not in decoders:
                raise model_state.damaged(f"unknown object {name!r}")
            if state is None:
                continue
            try:
                setattr(self, name, decoders[name](state))
            except (KeyError, TypeError, ValueError, AttributeError) as exc:
                raise model_state.damaged(f"{name}: {' '.join(str(exc).split())}") from None

    @classmethod
    def load(  # type: ignore[override]
        cls: type[SelfPopulationAlgorithm],
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | str | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        **kwargs: Any,
    ) -> SelfPopulationAlgorithm:
        """Load a model saved with :meth:`save` (SB3 semantics; ``env`` may be an env id).

        The loaded model holds the exact parameters, Adam moments, random generator states and
        observation statistics, so ``learn(..., reset_num_timesteps=False)`` continues the run
        bit-for-bit. es_bench's fields are read from JSON and ``.npy`` entries without any
        unpickling; zips of es_bench 0.1.0 (fields pickled in ``data``) are read with an unpickler
        limited to the NumPy/SB3/es_bench classes they hold. SB3's own part of the zip (spaces,
        policy class, schedules) is unpickled by SB3: load zips from trusted sources only.

        Raises:
            ConfigError: If the file is not a model zip, or its es_bench part is damaged or holds
                pickles es_bench never writes.
        """
        raw = _read_bytes(path)
        sb3_custom, before_setup, after_load = _saved_es_bench_state(raw, custom_objects)
        check_load_overrides(cls, kwargs, {**_saved_plain_fields(raw), **before_setup})
        refuse_vec_normalize(env)
        given_env = env
        if isinstance(env, (str, EnvSpec)):
            env = gym.make(env)
        model = super().load(
            io.BytesIO(raw),
            env=env,
            device=device,
            custom_objects=sb3_custom,
            print_system_info=print_system_info,
            force_reset=force_reset,
            **{**before_setup, **kwargs},
        )
        model._restore_objects(after_load)
        if any(key in kwargs for key in cls._strategy_keys):
            model._refit_strategy()
        mode = model.vectorization_mode
        model._env_recipe = recipe_for(given_env, mode) if given_env is not None else None
        model._backend = None
        return model

    #: ``load`` overrides that rebuild the strategy (:meth:`_refit_strategy`).
    _strategy_keys: ClassVar[tuple[str, ...]] = ("population_size",)

    def _refit_strategy(self) -> None:
        """Rebuild the loaded strategy with the overridden :attr:`_strategy_keys`, keeping its state.

        Subclasses whose strategy can be rebuilt implement it (``ESAlgo`` does).
        """
        raise ConfigError(
            f"{type(self).__name__}.load cannot change {', '.join(self._strategy_keys)}: "
            "build a new model and copy the weights with set_parameters(loaded.get_parameters())"
        )


def _with_obs_stats(params: dict[str, Any], policy: ESPolicy) -> dict[str, Any]:
    """``params`` with the policy's current observation statistics where they have none.

    Raises:
        ConfigError: If they hold statistics and the policy normalises no observations.
    """
    given = params.get("policy")
    if not isinstance(given, dict):
        return params
    own = {k: v for k, v in policy.state_dict().items() if k in _OBS_STATS_KEYS}
    extra = sorted(k for k in given if k in _OBS_STATS_KEYS and k not in own)
    if extra:
        raise bad_value(
            "parameters", f"observation statistics {', '.join(extra)}",
            "this model has normalize_observations=False; build it with normalize_observations=True",
        )
    missing = {k: v for k, v in own.items() if k not in given}
    return {**params, "policy": {**given, **missing}} if missing else params


def _saved_plain_fields(raw: bytes) -> dict[str, Any]:
    """The JSON (not pickled) values of a model zip's ``data``."""
    with zipfile.ZipFile(io.BytesIO(raw)) as archive:
        return {k: v for k, v in _data_json(archive).items() if not _is_pickle(v)}


def _read_bytes(path: str | pathlib.Path | io.BufferedIOBase) -> bytes:
    """The whole model file (SB3's path rules: a missing ``.zip`` suffix is tried)."""
    if not isinstance(path, (str, pathlib.Path)):
        return path.read()
    file = open_path(path, "r", verbose=0, suffix="zip")
    try:
        return file.read()
    finally:
        file.close()


def _saved_es_bench_state(
    raw: bytes, custom_objects: dict[str, Any] | None
) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """Split a model zip's es_bench state by when it is put back, without unpickling it.

    Returns:
        ``(custom_objects for SB3, attributes set before _setup_model, objects set after load)``.
        Every es_bench field SB3 would unpickle is replaced in SB3's ``custom_objects``, so SB3
        unpickles only its own fields.
    """
    try:
        with zipfile.ZipFile(io.BytesIO(raw)) as archive:
            data = _data_json(archive)
            state = model_state.read_state(archive)
    except zipfile.BadZipFile as exc:
        raise ConfigError(f"not a model zip ({exc}); {_GIVE_A_MODEL}") from None
    user = dict(custom_objects or {})
    pickled = [k for k, v in data.items() if k not in model_state.SB3_FIELDS and _is_pickle(v)]
    sb3_custom = {**{k: None for k in pickled}, **user}
    if state is None:  # written by es_bench 0.1.0: its fields are pickles in `data`
        legacy = {
            k: model_state.legacy_object(k, data[k], _LEGACY_TYPES.get(k, object))
            for k in pickled
            if k not in user
        }
        return sb3_custom, legacy, {}
    if pickled:
        raise ConfigError(
            f"the model zip holds es_bench field(s) {', '.join(pickled)} as pickles in `data`, which "
            "es_bench never writes; refusing to unpickle them: load only zips es_bench saved"
        )
    fields, objects = state
    _check_state_names(fields, objects)
    overrides = {k: v for k, v in user.items() if k in fields or k in objects}
    after_load = {k: v for k, v in objects.items() if k not in user}
    return sb3_custom, {**fields, **overrides}, after_load


def _check_state_names(fields: dict[str, Any], objects: dict[str, Any]) -> None:
    """es_bench's state may name only es_bench's attributes (never SB3's or run-time ones)."""
    reserved = {*model_state.SB3_FIELDS, *_RUNTIME_FIELDS, *_OBJECT_FIELDS}
    bad = sorted(k for k in fields if k in reserved or not k.isidentifier())
    bad += sorted(k for k in objects if k not in _OBJECT_FIELDS)
    if bad:
        raise model_state.damaged(f"it names attributes that are not es_bench's to restore: {', '.join(bad)}")


def _data_json(archive: zipfile.ZipFile) -> dict[str, Any]:
    if "data" not in archive.namelist():
        raise ConfigError(f"the model zip has no `data` entry; {_GIVE_A_MODEL}")
    try:
        data = json.loads(archive.read("data").decode("utf-8"))
    except (UnicodeDecodeError, ValueError) as exc:
        raise ConfigError(f"the model zip's `data` is not JSON ({exc}); {_GIVE_A_MODEL}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"the model zip's `data` is not a JSON object; {_GIVE_A_MODEL}")
    return data


def _is_pickle(item: Any) -> bool:
    return isinstance(item, dict) and ":serialized:" in item


__all__ = ["ESProgressBarCallback", "PopulationAlgorithm"]
