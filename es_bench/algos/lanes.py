"""Environment "lanes": ``N`` parallel episodes stepped in lockstep for population evaluation.

A :class:`Lanes` object runs one episode per lane, seeded per lane, and returns batched
observations, rewards and done flags. Lanes are built from an :class:`EnvRecipe` (a picklable
env id / ``EnvSpec``, or a pickled copy of a ``gym.Env`` instance: every lane is then a copy of
that instance as it was given, wrappers and attributes included), so every worker process
builds its own:

* :class:`VectorLanes` wraps a Gymnasium ``VectorEnv``: the env's native ``vector_entry_point``
  (e.g. ``FlappyBird-v0``: one NumPy call steps every lane) or Gymnasium's ``AsyncVectorEnv``.
  It steps every lane each call; lanes whose episode has ended are autoreset by the vector env
  and their output is ignored (counted as idle steps).
* :class:`SyncLanes` holds ``N`` ordinary envs and steps only the lanes still running, so a
  lane that finished early costs nothing (Gymnasium's ``SyncVectorEnv`` would step all).

Channel-last image observations are transposed to channel-first, as SB3's
``VecTransposeImage`` does for the policy.
"""

from __future__ import annotations

import pickle
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import cloudpickle
import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, unwrap_vec_wrapper

from es_bench.errors import ConfigError, bad_value

VECTORIZATION_MODES = ("auto", "vector_entry_point", "sync", "async")


def is_image_box(space: spaces.Space) -> bool:
    """SB3's ``is_image_space(space, check_channels=False)``: a 3-D uint8 Box in [0, 255]."""
    return bool(
        isinstance(space, spaces.Box)
        and len(space.shape) == 3
        and space.dtype == np.uint8
        and np.all(space.low == 0)
        and np.all(space.high == 255)
    )


def needs_transpose(space: spaces.Space) -> bool:
    """Whether SB3 would wrap this observation space in ``VecTransposeImage``.

    Mirrors SB3's ``_wrap_env``: an image whose smallest dimension is not the first one.
    """
    return is_image_box(space) and int(np.argmin(space.shape)) != 0


def transposed_space(space: spaces.Box) -> spaces.Box:
    """Channel-first version of a channel-last image space."""
    low = np.transpose(space.low, (2, 0, 1))
    high = np.transpose(space.high, (2, 0, 1))
    return spaces.Box(low=low, high=high, dtype=space.dtype)


@dataclass(frozen=True)
class EnvRecipe:
    """How to rebuild an environment in any process.

    Attributes:
        spec: The Gymnasium ``EnvSpec`` (id, entry points, kwargs, recorded wrappers); for an
            env instance its spec, or ``None``.
        vectorization_mode: ``"vector_entry_point"``, ``"sync"`` or ``"async"`` (resolved).
        env_bytes: For an env instance: the instance as given, cloudpickled; every lane is a
            copy of it (``spec`` is then not used to build anything).
    """

    spec: EnvSpec | None
    vectorization_mode: str
    env_bytes: bytes | None = None

    @property
    def env_id(self) -> str:
        """The spec's id (``"<env instance>"`` for an instance without a spec)."""
        return "<env instance>" if self.spec is None else self.spec.id

    @property
    def max_episode_steps(self) -> int | None:
        """The spec's episode limit (``None`` without one)."""
        return None if self.spec is None else self.spec.max_episode_steps

    def copy_env(self) -> gym.Env:
        """A fresh copy of the env instance this recipe was made from."""
        return pickle.loads(self.env_bytes)  # bytes this process cloudpickled itself

    def make_lanes(self, num_lanes: int) -> Lanes:
        """Build ``num_lanes`` lanes of this environment."""
        if num_lanes < 1:
            raise bad_value("num_lanes", num_lanes, "use an integer >= 1")
        if self.env_bytes is not None:
            if self.vectorization_mode == "async":
                return VectorLanes(gym.vector.AsyncVectorEnv([self.copy_env] * num_lanes))
            return SyncLanes([self.copy_env() for _ in range(num_lanes)])
        if self.vectorization_mode == "sync":
            return SyncLanes([gym.make(self.spec) for _ in range(num_lanes)])
        if self.vectorization_mode == "vector_entry_point":
            return VectorLanes(make_native(self.spec, num_lanes))
        env = gym.make_vec(self.spec, num_envs=num_lanes, vectorization_mode=self.vectorization_mode)
        return VectorLanes(env)


def make_native(spec: EnvSpec, num_envs: int) -> gym.vector.VectorEnv:
    """Build the native vector env, with autoreset disabled when the env accepts it.

    A lane whose episode has ended is ignored until the next generation's reset, so resetting
    it at once (Gymnasium's default ``NEXT_STEP`` autoreset) would be wasted work; envs whose
    constructor takes ``autoreset_mode`` get ``DISABLED``, the others their default.
    """
    try:
        return gym.make_vec(
            spec,
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=gym.vector.AutoresetMode.DISABLED,
        )
    except TypeError:
        return gym.make_vec(spec, num_envs=num_envs, vectorization_mode="vector_entry_point")


def _fixed_action(space: spaces.Space, n: int) -> np.ndarray:
    if isinstance(space, spaces.Discrete):
        return np.full(n, space.start, dtype=np.int64)
    return np.repeat(np.asarray(space.low, dtype=space.dtype)[None], n, axis=0)


def native_lanes_are_independent(spec: EnvSpec) -> bool:
    """Probe whether the env's native vector env seeds and steps each sub-env independently.

    Lockstep evaluation needs ``reset(seed=[s0, s1, ...])`` with per-sub-env seeds, and sub-env
    0 of a 2-env vector env must play the same episode as a 1-env vector env (otherwise results
    would depend on how the population is split across workers). Gymnasium's CartPole vector
    env, for instance, shares one generator and accepts only an integer seed.
    """
    envs = []
    try:
        one = make_native(spec, 1)
        envs.append(one)
        two = make_native(spec, 2)
        envs.append(two)
        o1, _ = one.reset(seed=[12345])
        o2, _ = two.reset(seed=[12345, 777])
        if not np.array_equal(o1[0], o2[0]):
            return False
        for _ in range(3):
            o1, *_ = one.step(_fixed_action(one.single_action_space, 1))
            o2, *_ = two.step(_fixed_action(two.single_action_space, 2))
            if not np.array_equal(o1[0], o2[0]):
                return False
        return True
    except Exception:  # any failure: fall back to per-env stepping
        return False
    finally:
        for env in envs:
            env.close()


def refuse_vec_normalize(env: Any) -> None:
    """Raise a ConfigError for a ``VecNormalize``-wrapped VecEnv (ESAlgo normalises itself).

    ES keeps its own observation statistics (``normalize_observations=True``, inside the
    policy); under VecNormalize every observation would be normalised twice and the fitness
    would be VecNormalize's scaled reward.
    """
    if isinstance(env, VecEnv) and unwrap_vec_wrapper(env, VecNormalize) is not None:
        raise ConfigError(
            "invalid env: got a VecNormalize-wrapped VecEnv; ESAlgo normalises observations itself "
            "(normalize_observations=True, the default for vector observations): pass the env "
            "inside it (vec_normalize.venv) or the env id"
        )


def recipe_for(env: Any, vectorization_mode: str = "auto") -> EnvRecipe | None:
    """Return a recipe for an env id, ``EnvSpec`` or ``gym.Env``; ``None`` for anything else.

    Args:
        env: An id string or ``EnvSpec`` (lanes are built from it), a ``gym.Env`` instance
            (lanes are copies of it, see :func:`instance_recipe`), or anything else (-> ``None``:
            an SB3 VecEnv, evaluated in-process as given).
        vectorization_mode: ``"auto"`` uses the id's ``vector_entry_point`` when it has one,
            no extra wrappers, and passes :func:`native_lanes_are_independent`; else ``"sync"``.

    Raises:
        ConfigError: For an unknown mode, ``"vector_entry_point"`` on an env without one (or on
            an env instance), or a ``VecNormalize``-wrapped VecEnv.
    """
    if vectorization_mode not in VECTORIZATION_MODES:
        raise bad_value("vectorization_mode", vectorization_mode, f"use one of {VECTORIZATION_MODES}")
    refuse_vec_normalize(env)
    if isinstance(env, str):
        spec = gym.spec(env)
    elif isinstance(env, EnvSpec):
        spec = env
    elif isinstance(env, gym.Env):
        return instance_recipe(env, vectorization_mode)
    else:
        return None
    native_ok = spec.vector_entry_point is not None and not spec.additional_wrappers
    if vectorization_mode == "auto":
        native_ok = native_ok and native_lanes_are_independent(spec)
        mode = "vector_entry_point" if native_ok else "sync"
    elif vectorization_mode == "vector_entry_point" and not native_ok:
        raise bad_value(
            "vectorization_mode",
            vectorization_mode,
            f"{spec.id!r} has no vector_entry_point (or has extra wrappers); use 'sync' or 'async'",
        )
    else:
        mode = vectorization_mode
    return EnvRecipe(spec, mode)


def instance_recipe(env: gym.Env, vectorization_mode: str = "auto") -> EnvRecipe | None:
    """A recipe whose lanes are copies of ``env`` as given (``None`` if it cannot be copied).

    The instance is cloudpickled once, now: its wrappers and attributes are what every lane
    (in this process or a worker) gets, and later changes to ``env`` are not seen. ``"auto"``
    is ``"sync"``. An instance that cannot be pickled gives ``None``: the model then plays its
    episodes on that very instance, in-process (``backend="serial"`` only).

    Raises:
        ConfigError: For ``"vector_entry_point"`` (the native vector env is built from an id).
    """
    if vectorization_mode == "vector_entry_point":
        name = env.spec.id if env.spec is not None else "the env id"
        raise bad_value(
            "vectorization_mode", vectorization_mode,
            f"the native vector env is built from an env id, not an instance: pass {name!r} "
            "(an id or EnvSpec) instead of the env instance, or use 'sync' or 'async'",
        )
    try:
        env_bytes = cloudpickle.dumps(env)
        pickle.loads(env_bytes).close()  # a copy must be buildable
    except Exception:  # any failure: the instance itself is used in-process
        return None
    mode = "sync" if vectorization_mode == "auto" else vectorization_mode
    return EnvRecipe(env.spec, mode, env_bytes)


class Lanes(ABC):
    """``num_lanes`` episodes in lockstep (see the module docstring).

    Attributes:
        num_lanes: Number of lanes.
        observation_space: Single-lane observation space (channel-first for images).
        action_space: Single-lane action space.
        steps_idle_lanes: Whether :meth:`step` also steps lanes whose episode has ended.
    """

    num_lanes: int
    observation_space: spaces.Space
    action_space: spaces.Space
    steps_idle_lanes: bool

    @abstractmethod
    def reset(self, seeds: list[int]) -> np.ndarray:
        """Start one new episode per lane, lane ``i`` seeded with ``seeds[i]``; return observations."""

    @abstractmethod
    def step(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step the lanes; rows of inactive lanes in the outputs are meaningless.

        Args:
            actions: One action per lane.
            active: Boolean mask of lanes whose episode is still running.

        Returns:
            ``(observations, rewards, done)`` with ``done = terminated | truncated``.
        """

    @abstractmethod
    def close(self) -> None:
        """Release the environments."""


class VectorLanes(Lanes):
    """Lanes backed by a Gymnasium ``VectorEnv`` (native vector env or ``AsyncVectorEnv``)."""

    steps_idle_lanes = True

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        self.env = env
        self.num_lanes = int(env.num_envs)
        self.action_space = env.single_action_space
        space = env.single_observation_space
        self._transpose = needs_transpose(space)
        self.observation_space = transposed_space(space) if self._transpose else space

    def _obs(self, obs: np.ndarray) -> np.ndarray:
        return np.transpose(obs, (0, 3, 1, 2)) if self._transpose else obs

    def reset(self, seeds: list[int]) -> np.ndarray:
        """Reset every lane with its own seed (or, if the env refuses a list, with ``seeds[0]``)."""
        try:
            obs, _ = self.env.reset(seed=[int(s) for s in seeds])
        except (TypeError, ValueError, gym.error.Error):
            obs, _ = self.env.reset(seed=int(seeds[0]))
        return self._obs(obs)

    def step(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step every lane (idle lanes are autoreset by the vector env and ignored)."""
        obs, rew, term, trunc, _ = self.env.step(actions)
        return self._obs(obs), rew, np.logical_or(term, trunc)

    def close(self) -> None:
        """Close the vector env."""
        self.env.close()


class SyncLanes(Lanes):
    """Lanes backed by a list of envs; only running lanes are stepped."""

    steps_idle_lanes = False

    def __init__(self, envs: list[gym.Env]) -> None:
        if not envs:
            raise bad_value("envs", envs, "give at least one env")
        self.envs = envs
        self.num_lanes = len(envs)
        self.action_space = envs[0].action_space
        space = envs[0].observation_space
        self._transpose = needs_transpose(space)
        self.observation_space = transposed_space(space) if self._transpose else space
        self._obs = np.zeros((self.num_lanes, *space.shape), dtype=space.dtype)
        self._rew = np.zeros(self.num_lanes, dtype=np.float64)
        self._done = np.zeros(self.num_lanes, dtype=bool)

    def _out(self) -> np.ndarray:
        return np.transpose(self._obs, (0, 3, 1, 2)) if self._transpose else self._obs

    def reset(self, seeds: list[int]) -> np.ndarray:
        """Reset every env with its own seed."""
        self._done[:] = False
        for i, env in enumerate(self.envs):
            self._obs[i], _ = env.reset(seed=int(seeds[i]))
        return self._out()

    def step(self, actions: np.ndarray, active: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Step the running envs only."""
        obs, rew, done, envs = self._obs, self._rew, self._done, self.envs
        rew[:] = 0.0
        for i in np.flatnonzero(active).tolist():
            o, r, te, tr, _ = envs[i].step(actions[i])
            obs[i] = o
            rew[i] = r
            done[i] = te or tr
        return self._out(), rew, done

    def close(self) -> None:
        """Close every env."""
        for env in self.envs:
            env.close()


__all__ = [
    "VECTORIZATION_MODES",
    "EnvRecipe",
    "Lanes",
    "SyncLanes",
    "VectorLanes",
    "instance_recipe",
    "is_image_box",
    "needs_transpose",
    "recipe_for",
    "refuse_vec_normalize",
]
