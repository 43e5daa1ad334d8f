"""An SB3 ``VecEnv`` over a Gymnasium native vector env: every sub-env steps in one NumPy call.

SB3's ``make_vec_env(env_id, n_envs, seed)`` builds a ``DummyVecEnv`` that steps ``n_envs``
Monitor-wrapped scalar envs one after the other in Python. :class:`NativeVecEnv` gives DQN and
PPO the same ``VecEnv`` on the env's native vector env (``gym.make_vec(env_id, num_envs,
vectorization_mode="vector_entry_point")``, e.g. ``FlappyBird-v0``'s batched NumPy engine) and
returns, step for step, exactly what that ``DummyVecEnv`` returns: the same observations,
rewards (float32), dones and infos, with ``info["TimeLimit.truncated"]``,
``info["terminal_observation"]`` and the Monitor's ``info["episode"]`` (``r``, ``l``; ``t`` is a
wall time) on the step an episode ends, and the same ``reset_infos``. It emulates the Monitor
(episode returns added up exactly as the Monitor's ``sum`` adds them, see :class:`EpisodeSums`,
then ``round(r, 6)``) and SB3's seeding (``seed(s)`` seeds sub-env ``i`` with ``s + i`` at the
next ``reset``).

:func:`make_sb3_vec_env` is the one entry point: it returns a :class:`NativeVecEnv` for the envs
whose native vector env is known to play exactly the scalar env's game
(:data:`EXACT_NATIVE_ENV_IDS`, each checked by tests/envs/test_sb3_vec_env.py) and SB3's
``make_vec_env`` otherwise. ``es_bench/Breakout-v0`` has a native vector env too, but ALE's
no-op starts use another generator and its truncation frame differs, so swapping it in would
change results: it keeps ``make_vec_env`` unless ``native=True`` is asked for (which then fails,
since ALE's vector env here does not autoreset on the same step).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv, VectorWrapper
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from es_bench.envs.registration import FLAPPY_ID, FLAPPY_NAMESPACED_ID, is_es_bench_env
from es_bench.errors import ConfigError, EsBenchError, bad_value

#: Envs whose native vector env gives bit-for-bit the ``make_vec_env`` results (tested).
EXACT_NATIVE_ENV_IDS: frozenset[str] = frozenset({FLAPPY_ID, FLAPPY_NAMESPACED_ID})

#: The Monitor's per-env records, readable with ``get_attr`` / ``env_method`` as on a DummyVecEnv.
_MONITOR_ATTRS = ("episode_returns", "episode_lengths", "episode_times", "total_steps", "t_start")
_MONITOR_METHODS = {
    "get_episode_rewards": "episode_returns",
    "get_episode_lengths": "episode_lengths",
    "get_episode_times": "episode_times",
    "get_total_steps": "total_steps",
}
_FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")
_TRUNCATED = "TimeLimit.truncated"


class NativeVecEnvError(EsBenchError, NotImplementedError):
    """A ``VecEnv`` call that a native vector env cannot serve per sub-env (render, env_method)."""


def _item(value: Any, i: int) -> Any:
    """Sub-env ``i``'s entry of a batched info value, as the scalar env would give it."""
    v = value[i]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.copy()
    return v


def _unbatch_info(info: dict[str, Any], n: int, rows: np.ndarray | None = None) -> list[dict[str, Any]]:
    """Gymnasium's batched vector ``info`` (``key`` + ``_key`` mask) as one dict per sub-env.

    Keys keep their order; 1-D numeric arrays become Python scalars (``tolist``), as the scalar
    envs' infos hold them; nested dicts are unbatched recursively. The ``final_*`` keys of
    same-step autoreset are left to the caller.

    Args:
        info: The vector env's info.
        n: Number of sub-envs.
        rows: The sub-envs to unbatch (default: all), in the order of the returned dicts.
    """
    count = n if rows is None else len(rows)
    out: list[dict[str, Any]] = [{} for _ in range(count)]
    for key, value in info.items():
        if key in _FINAL_KEYS or (key.startswith("_") and key[1:] in info):
            continue
        mask = info.get("_" + key)
        if mask is not None:
            mask = np.asarray(mask, dtype=bool) if rows is None else np.asarray(mask, dtype=bool)[rows]
        picked = range(count) if mask is None or mask.all() else np.flatnonzero(mask).tolist()
        if isinstance(value, dict):
            sub = _unbatch_info(value, n, rows)
            for j in picked:
                out[j][key] = sub[j]
        elif (
            len(picked) == count
            and isinstance(value, np.ndarray)
            and value.ndim == 1
            and value.dtype != object
        ):
            for d, v in zip(out, (value if rows is None else value[rows]).tolist(), strict=True):
                d[key] = v
        else:
            for j in picked:
                out[j][key] = _item(value, j if rows is None else int(rows[j]))
    return out


def _info_dicts(keys: tuple[str, ...], values: list[list[Any]], n: int) -> list[dict[str, Any]]:
    """One info dict per sub-env: ``keys`` with sub-env ``i``'s ``values``, then ``TimeLimit.truncated``.

    ``TimeLimit.truncated`` is False here; the caller replaces the dicts of the sub-envs whose
    episode ended.
    """
    if len(keys) == 2:  # FlappyBird-v0's score and frames: a dict display is the fastest build
        k0, k1 = keys
        return [{k0: a, k1: b, _TRUNCATED: False} for a, b in zip(*values, strict=True)]
    if len(keys) == 1:
        (k0,) = keys
        return [{k0: a, _TRUNCATED: False} for a in values[0]]
    if not keys:
        return [{_TRUNCATED: False} for _ in range(n)]
    return [{**dict(zip(keys, row, strict=True)), _TRUNCATED: False} for row in zip(*values, strict=True)]


def _time_limit_truncations(terminated: np.ndarray, truncated: np.ndarray, ended: np.ndarray) -> list[bool]:
    """``TimeLimit.truncated`` of the sub-envs ``ended``: truncated and not terminated."""
    if not np.count_nonzero(truncated):  # the common case: no episode reached its time limit
        return [False] * len(ended)
    return (truncated > terminated)[ended].tolist()


def _discrete_range(space: spaces.Space) -> tuple[int, int] | None:
    """The actions of a ``Discrete`` space, ``range(low, stop)`` as ``(low, stop)``; None for others."""
    if isinstance(space, spaces.Discrete):
        return int(space.start), int(space.start) + int(space.n)
    return None


def _outside(actions: np.ndarray, low: int, stop: int) -> bool:
    """Whether ``actions.min() < low or actions.max() >= stop``, in cheap NumPy calls.

    For int64 actions (what SB3's policies give) it is one comparison: ``a - low`` read as an
    unsigned integer is below ``stop - low`` exactly when ``low <= a < stop`` (below ``low`` it
    wraps around to a huge value; the usual range-check trick, exact in modular arithmetic).
    Two reductions cost several times more. Other dtypes keep ``min`` and ``max`` (their NaN
    handling is not that of elementwise comparisons).
    """
    if actions.dtype == np.int64:
        shifted = actions if low == 0 else actions - np.array(low)
        return bool(np.count_nonzero(shifted.view(np.uint64) >= np.array(stop - low, dtype=np.uint64)))
    return bool(actions.min() < low or actions.max() >= stop)


class RoundedReturns(dict):
    """``round(r, 6)`` of episode returns (the Monitor's ``info["episode"]["r"]``), remembered.

    ``rounded[r]`` is ``round(r, 6)``. Python's ``round`` of a float to 6 digits costs about a
    microsecond; episode returns repeat (sums of the same few rewards), so a dict look-up gives
    most of them. Only values whose float equality is bit equality are kept (not 0.0, which
    equals -0.0, nor NaN), so the result is always bit for bit ``round(r, 6)``.

    Args:
        max_size: Entries kept; the dict starts over when it is full.
    """

    def __init__(self, max_size: int = 1 << 16):
        super().__init__()
        self.max_size = max_size

    def __missing__(self, r: float) -> float:
        value = round(r, 6)
        if r != 0.0 and r == r:  # r == r: not NaN
            if len(self) >= self.max_size:
                self.clear()
            self[r] = value
        return value


#: Whether this Python's ``sum`` of floats is compensated (Neumaier, CPython >= 3.12) or plain.
COMPENSATED_SUM: bool = sum([1.0, 1e100, 1.0, -1e100]) == 2.0


class EpisodeSums:
    """Running returns of ``n`` episodes, equal to Python's ``sum`` of each episode's rewards.

    SB3's ``Monitor`` appends every reward (``float``) to a list and takes ``sum`` of it at the
    end of the episode. Python's ``sum`` adds floats in order (up to 3.11), or with Neumaier's
    compensation (CPython 3.12 and later); both are replayed here elementwise in float64, the
    same IEEE operations in the same order, so the sums are bit-for-bit ``sum``'s.

    Args:
        n: Number of episodes kept side by side.
        compensated: Replay the compensated ``sum`` (default: what this Python's ``sum`` does).
    """

    def __init__(self, n: int, compensated: bool = COMPENSATED_SUM):
        self.compensated = compensated
        self.total = np.zeros(n, dtype=np.float64)
        self.compensation = np.zeros(n, dtype=np.float64)
        self.steps = 0  # rewards added so far; an episode's length is steps - its start
        self.start = np.zeros(n, dtype=np.int64)

    @property
    def length(self) -> np.ndarray:
        """The number of rewards in each episode so far."""
        return self.steps - self.start

    def add(self, x: np.ndarray) -> None:
        """Add one reward to every episode."""
        if self.compensated:  # CPython's builtin_sum_impl, float branch
            f = self.total
            t = f + x
            self.compensation += np.where(np.abs(f) >= np.abs(x), (f - t) + x, (x - t) + f)
            self.total = t
        else:
            self.total += x
        self.steps += 1

    def take(self, rows: np.ndarray) -> tuple[list[float], list[int]]:
        """The returns and lengths of the episodes ``rows``, which start over at zero."""
        total = self.total[rows]
        if self.compensated:
            c = self.compensation[rows]
            total = np.where((c != 0) & np.isfinite(c), total + c, total)
            self.compensation[rows] = 0.0
        self.total[rows] = 0.0
        steps = self.steps
        lengths = [steps - start for start in self.start[rows].tolist()]  # few rows: cheaper in Python
        self.start[rows] = steps
        return total.tolist(), lengths

    def clear(self) -> None:
        """Start every episode over."""
        self.total[:] = 0.0
        self.compensation[:] = 0.0
        self.start[:] = self.steps


class NativeVecEnv(VecEnv):
    """SB3 ``VecEnv`` on a Gymnasium native vector env, equal to ``make_vec_env``'s DummyVecEnv.

    The vector env is built with ``autoreset_mode=SAME_STEP``: a sub-env whose episode ends is
    reset within the same ``step``, its last observation goes to ``info["terminal_observation"]``
    and its step info (e.g. Flappy's ``score``) to the returned info, as SB3's ``DummyVecEnv``
    does; the info of the reset goes to ``reset_infos``. The Monitor's episode returns are kept by
    :class:`EpisodeSums`, bit for bit the Monitor's ``sum`` of the same rewards.

    A vector env with a ``step_arrays(actions)`` method (``FlappyBirdVectorEnv``) is stepped with
    it: the step comes as plain arrays (see :meth:`_step_wait_arrays`) and the adapter builds the
    SB3 infos from them directly, skipping Gymnasium's batched info dicts; any other vector env
    is stepped with ``step``. Both give the same returns.

    ``get_attr`` reads the spaces (the single-env ones), ``render_mode``, the Monitor records
    (``episode_returns``, ``episode_lengths``, ``episode_times``, ``total_steps``, ``t_start``)
    per sub-env, and any other name from the vector env, the same value for every sub-env (its
    settings, e.g. ``frame_skip``; per-sub-env state is not available). ``env_method`` serves the
    Monitor's getters; ``set_attr`` sets an attribute of the vector env for all sub-envs at once.
    The native vector env does not render: ``render`` raises :class:`NativeVecEnvError`.

    Args:
        env_id: A registered Gymnasium id with a ``vector_entry_point`` that accepts
            ``autoreset_mode``.
        n_envs: Number of sub-envs.
        seed: As ``make_vec_env``'s: the action space is seeded with it and sub-env ``i`` is
            reset with ``seed + i`` at the first ``reset``; None draws the seeds from NumPy's
            global generator at ``seed()``, as ``VecEnv.seed(None)`` does.
        env_kwargs: Keyword arguments of the env (``gym.make_vec`` passes them to the vector
            env; ``max_episode_steps`` included).

    Raises:
        ConfigError: If ``n_envs`` is not an integer >= 1, the env has no native vector env, the
            vector env cannot autoreset on the same step, or its observations are not arrays.
    """

    def __init__(
        self,
        env_id: str,
        n_envs: int = 1,
        seed: int | None = None,
        env_kwargs: dict[str, Any] | None = None,
    ):
        if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
            raise bad_value("n_envs", n_envs, "use an integer >= 1")
        n_envs = int(n_envs)
        kwargs = dict(env_kwargs or {})
        if "max_episode_steps" in kwargs and kwargs["max_episode_steps"] is None:
            del kwargs["max_episode_steps"]  # gym.make(max_episode_steps=None) keeps the registered cap
        if "autoreset_mode" in kwargs:
            raise bad_value(
                "env_kwargs['autoreset_mode']",
                kwargs["autoreset_mode"],
                "leave it out: the SB3 adapter always autoresets on the same step",
            )
        try:
            spec = gym.spec(env_id)
        except gym.error.Error as exc:
            raise bad_value("env_id", env_id, f"use a registered Gymnasium id ({exc})") from None
        if spec.vector_entry_point is None:
            raise bad_value(
                "env_id",
                env_id,
                "this env has no native vector env (no vector_entry_point); "
                "use stable_baselines3's make_vec_env or make_sb3_vec_env(native=None)",
            )
        try:
            venv = gym.make_vec(
                env_id,
                num_envs=n_envs,
                vectorization_mode="vector_entry_point",
                autoreset_mode=AutoresetMode.SAME_STEP,
                **kwargs,
            )
        except TypeError as exc:
            raise bad_value(
                "env_id",
                env_id,
                f"its vector env cannot be built with autoreset_mode=SameStep "
                f"and env_kwargs {kwargs} ({exc}); use make_vec_env",
            ) from None
        if venv.metadata.get("autoreset_mode") != AutoresetMode.SAME_STEP:
            mode = venv.metadata.get("autoreset_mode")
            venv.close()
            raise bad_value(
                "env_id",
                env_id,
                f"its vector env autoresets in mode {mode!r}, not SameStep; use make_vec_env",
            )
        obs_space = venv.single_observation_space
        if isinstance(obs_space, (spaces.Dict, spaces.Tuple)):
            venv.close()
            raise bad_value(
                "env_id", env_id, f"its observation space {obs_space} is not an array space; use make_vec_env"
            )
        self.venv: VectorEnv = venv
        self.env_id = env_id
        self.env_kwargs = kwargs
        action_space = venv.single_action_space
        if seed is not None:  # make_vec_env seeds sub-env 0's action space, which the VecEnv exposes
            action_space.seed(seed)
        super().__init__(n_envs, obs_space, action_space)
        self.seed(seed)  # as make_vec_env: the seeds of the first reset
        self._obs_dtype = obs_space.dtype
        self._actions: np.ndarray | None = None
        self._wrappers: tuple[type, ...] | None = None
        # a vector env that gives its same-step-autoreset steps as arrays (see step_wait)
        step_arrays = getattr(venv, "step_arrays", None)
        self._step_arrays = None if isinstance(venv, VectorWrapper) else step_arrays
        self._discrete = _discrete_range(action_space)
        self._action_batch_shape = (n_envs, *(action_space.shape or ()))
        self._rounded = RoundedReturns()
        # the Monitor of each sub-env
        self.t_start = time.time()
        self._sums = EpisodeSums(n_envs)
        self._total_steps = 0  # every sub-env has taken as many steps
        # per sub-env Monitor records, filled from the log of ended episodes when read
        self._records: tuple[list[list[float]], list[list[int]], list[list[float]]] = (
            [[] for _ in range(n_envs)],
            [[] for _ in range(n_envs)],
            [[] for _ in range(n_envs)],
        )
        self._episode_log: list[tuple[list[int], list[float], list[int], float]] = []
        self.closed = False

    # ---------------------------------------------------------------- the Monitor records
    def _monitor_records(self) -> tuple[list[list[float]], list[list[int]], list[list[float]]]:
        """The returns, lengths and end times of every sub-env's finished episodes."""
        returns, lengths, times = self._records
        for rows, rets, lens, elapsed in self._episode_log:
            for i, r, n in zip(rows, rets, lens, strict=True):
                returns[i].append(r)
                lengths[i].append(n)
                times[i].append(elapsed)
        self._episode_log.clear()
        return self._records

    @property
    def episode_returns(self) -> list[list[float]]:
        """Each sub-env's episode returns, as its Monitor's ``episode_returns``."""
        return self._monitor_records()[0]

    @property
    def episode_lengths(self) -> list[list[int]]:
        """Each sub-env's episode lengths, as its Monitor's ``episode_lengths``."""
        return self._monitor_records()[1]

    @property
    def episode_times(self) -> list[list[float]]:
        """Each sub-env's episode end times (seconds since ``t_start``), as the Monitor's."""
        return self._monitor_records()[2]

    # ---------------------------------------------------------------- the VecEnv API
    def reset(self) -> np.ndarray:
        """Reset every sub-env (with the seeds and options set since the last reset).

        Returns:
            The observations, shape ``(n_envs, *obs_shape)``.
        """
        seeds = list(self._seeds)
        options = self._options
        if any(o != options[0] for o in options):
            raise bad_value(
                "options",
                options,
                "set the same options for every sub-env: the native "
                "vector env resets all sub-envs with one options dict",
            )
        obs, info = self.venv.reset(
            seed=None if all(s is None for s in seeds) else seeds, options=options[0] or None
        )
        self.reset_infos = _unbatch_info(info, self.num_envs)
        self._sums.clear()  # Monitor.reset: a new episode everywhere
        self._reset_seeds()
        self._reset_options()
        return np.array(obs, dtype=self._obs_dtype)

    def step_async(self, actions: np.ndarray) -> None:
        """Remember the actions of the next ``step_wait``."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every sub-env with the actions given to ``step_async``; reset those that end.

        Returns:
            ``(obs, rewards, dones, infos)`` as SB3's ``DummyVecEnv`` returns them.
        """
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async(actions); call step(actions)")
        actions, self._actions = self._check_actions(self._actions), None
        if self._step_arrays is not None:
            return self._step_wait_arrays(actions)
        obs, reward, terminated, truncated, info = self.venv.step(actions)
        terminated = np.asarray(terminated, dtype=bool)
        truncated = np.asarray(truncated, dtype=bool)
        dones = terminated | truncated
        reward = np.asarray(reward, dtype=np.float64)
        self._sums.add(reward)
        self._total_steps += 1
        infos = _unbatch_info(info, self.num_envs)
        for d, t in zip(infos, (truncated & ~terminated).tolist(), strict=True):
            d[_TRUNCATED] = t
        ended = np.flatnonzero(dones)
        if len(ended):  # same-step autoreset: infos[i] is the reset's, the step's is in final_info
            finals = _unbatch_info(info.get("final_info", {}), self.num_envs, ended)
            final_obs = np.array(info["final_obs"][ended], dtype=self._obs_dtype)  # a fresh array
            returns, lengths = self._sums.take(ended)
            elapsed = time.time() - self.t_start
            t_episode = round(elapsed, 6)
            rows = ended.tolist()
            for k, i in enumerate(rows):
                reset_info = infos[i]
                step_info = finals[k]
                step_info["episode"] = {"r": round(returns[k], 6), "l": lengths[k], "t": t_episode}
                step_info[_TRUNCATED] = reset_info.pop(_TRUNCATED)
                step_info["terminal_observation"] = final_obs[k]
                infos[i] = step_info
                self.reset_infos[i] = reset_info
            self._episode_log.append((rows, returns, lengths, elapsed))
        return np.array(obs, dtype=self._obs_dtype), reward.astype(np.float32), dones, infos

    def _step_wait_arrays(self, actions: np.ndarray) -> VecEnvStepReturn:
        """``step_wait`` on a vector env's ``step_arrays``: the same returns, fewer NumPy calls.

        ``step_arrays`` (e.g. ``FlappyBirdVectorEnv.step_arrays``) gives the step as new arrays:
        ``obs``, ``reward``, ``terminated``, ``truncated``, ``done``, ``info`` (one 1-D numeric
        array per key, every sub-env, after the autoresets), ``ended`` (the sub-envs reset),
        ``final_obs`` and ``final_info`` (their last observations and infos, rows of ``ended``).
        """
        r = self._step_arrays(actions)
        reward = r.reward
        self._sums.add(reward)
        self._total_steps += 1
        keys = tuple(r.info)
        infos = _info_dicts(keys, [v.tolist() for v in r.info.values()], self.num_envs)
        if len(r.ended):
            self._end_episodes(r, keys, infos)
        obs = r.obs if r.obs.dtype == self._obs_dtype else r.obs.astype(self._obs_dtype)
        return obs, reward.astype(np.float32), r.done, infos

    def _end_episodes(self, r: Any, keys: tuple[str, ...], infos: list[dict[str, Any]]) -> None:
        """Put the step infos of the episodes that ended into ``infos``, as Monitor and DummyVecEnv do."""
        ended = r.ended
        final_obs = r.final_obs
        if final_obs.dtype != self._obs_dtype:
            final_obs = final_obs.astype(self._obs_dtype)
        rows = ended.tolist()
        truncations = _time_limit_truncations(r.terminated, r.truncated, ended)
        returns, lengths = self._sums.take(ended)
        elapsed = time.time() - self.t_start
        t_episode = round(elapsed, 6)
        rounded = self._rounded
        reset_infos = self.reset_infos
        pair = len(keys) == 2  # FlappyBird-v0's score and frames: one dict display per episode
        k0, k1 = keys if pair else ("", "")
        # each episode's step info values
        values = zip(*(r.final_info[key].tolist() for key in keys), strict=True) if keys else [()] * len(rows)
        # one loop per episode, everything built in place: per-episode Python work is the cost here
        for i, step_values, ret, length, truncation, last_obs in zip(
            rows, values, returns, lengths, truncations, final_obs, strict=True
        ):
            reset_info = infos[i]  # built for the new episode; reset_infos takes it
            del reset_info[_TRUNCATED]
            reset_infos[i] = reset_info
            episode = {"r": rounded[ret], "l": length, "t": t_episode}
            if pair:
                a, b = step_values
                infos[i] = {k0: a, k1: b, "episode": episode, _TRUNCATED: truncation,
                            "terminal_observation": last_obs}
            else:
                infos[i] = {**dict(zip(keys, step_values, strict=True)), "episode": episode,
                            _TRUNCATED: truncation, "terminal_observation": last_obs}
        self._episode_log.append((rows, returns, lengths, elapsed))

    def close(self) -> None:
        """Close the vector env."""
        if not self.closed:
            self.venv.close()
            self.closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Return an attribute per sub-env (see the class docstring for what is available)."""
        which = self._get_indices(indices)
        if attr_name == "observation_space":
            return [self.observation_space for _ in which]
        if attr_name == "action_space":
            return [self.action_space for _ in which]
        if attr_name in _MONITOR_ATTRS:
            if attr_name == "t_start":
                return [self.t_start for _ in which]
            if attr_name == "total_steps":
                return [self._total_steps for _ in which]
            return [getattr(self, attr_name)[i] for i in which]
        if attr_name.startswith("_") or not hasattr(self.venv, attr_name):
            raise AttributeError(
                f"the native vector env of {self.env_id!r} ({type(self.venv).__name__}) "
                f"has no attribute {attr_name!r} shared by its sub-envs"
            )
        value = getattr(self.venv, attr_name)
        return [value for _ in which]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the vector env, which all sub-envs share (all indices only)."""
        which = list(self._get_indices(indices))
        if sorted(which) != list(range(self.num_envs)):
            raise NativeVecEnvError(
                f"set_attr({attr_name!r}) for sub-envs {which}: the native vector env of {self.env_id!r} "
                "has one value for all sub-envs; call it with indices=None"
            )
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a Monitor getter (``get_episode_rewards``, ...) per sub-env; nothing else."""
        which = self._get_indices(indices)
        if method_name in _MONITOR_METHODS and not method_args and not method_kwargs:
            return self.get_attr(_MONITOR_METHODS[method_name], list(which))
        raise NativeVecEnvError(
            f"env_method({method_name!r}) is not available: the sub-envs of {self.env_id!r} live in one "
            f"native vector env; only {sorted(_MONITOR_METHODS)} are served; use make_vec_env "
            "for per-env method calls"
        )

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Whether ``make_vec_env``'s sub-envs (Monitor over ``gym.make``'s stack) have the wrapper."""
        if self._wrappers is None:  # the stack of the scalar env this one stands for
            env = gym.make(self.env_id, **self.env_kwargs)
            stack: list[type] = [Monitor]
            while isinstance(env, gym.Wrapper):
                stack.append(type(env))
                env = env.env
            env.close()
            self._wrappers = tuple(stack)
        wrapped = any(issubclass(w, wrapper_class) for w in self._wrappers)
        return [wrapped for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Not available: the native vector env does not render."""
        raise self._no_render()

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """Not available: the native vector env does not render."""
        raise self._no_render()

    # ---------------------------------------------------------------- helpers
    def _no_render(self) -> NativeVecEnvError:
        return NativeVecEnvError(
            f"the native vector env of {self.env_id!r} does not render; render a scalar "
            f"gym.make({self.env_id!r}, render_mode='rgb_array') or a make_vec_env VecEnv"
        )

    def _check_actions(self, actions: Any) -> np.ndarray:
        """The actions as a ``(n_envs, *action_shape)`` array; Discrete values checked."""
        actions = np.asarray(actions)
        shape = self._action_batch_shape
        if actions.shape != shape:
            if actions.size != int(np.prod(shape)):
                raise ValueError(f"actions must have shape {shape}, got {actions.shape}")
            actions = actions.reshape(shape)
        if self._discrete is not None and _outside(actions, *self._discrete):
            low, stop = self._discrete
            raise ValueError(
                f"invalid actions {actions.tolist()}; {self.env_id} actions are "
                f"integers in [{low}, {stop - 1}]"
            )
        return actions


def uses_native_vec_env(env_id: str) -> bool:
    """Whether :func:`make_sb3_vec_env` builds ``env_id`` on its native vector env by default.

    True for the envs of :data:`EXACT_NATIVE_ENV_IDS` (those with a native vector env that
    equals ``make_vec_env`` bit for bit) while es_bench holds the id; False for any other id,
    registered or not, and for an id another package took over (flappy-bird-gymnasium's
    ``FlappyBird-v0``).
    """
    try:
        spec = gym.spec(env_id)
    except gym.error.Error:
        return False
    return (
        spec.id in EXACT_NATIVE_ENV_IDS and spec.vector_entry_point is not None and is_es_bench_env(spec.id)
    )


def make_sb3_vec_env(
    env_id: str,
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    *,
    native: bool | None = None,
) -> VecEnv:
    """The SB3 training ``VecEnv`` of an env: the native adapter where exact, else ``make_vec_env``.

    Args:
        env_id: Gymnasium id.
        n_envs: Number of sub-envs.
        seed: The seed (sub-env ``i`` starts with ``seed + i``), or None.
        env_kwargs: Env keyword arguments (``gym.make``'s / ``gym.make_vec``'s).
        native: None (default): a :class:`NativeVecEnv` where :func:`uses_native_vec_env` says so
            and the vector env takes ``env_kwargs`` (e.g. Flappy's vector env allows at most 16
            frames per step), ``make_vec_env`` otherwise; both give the same results. True: a
            :class:`NativeVecEnv` or an error. False: ``make_vec_env``.

    Returns:
        A ``NativeVecEnv`` or ``make_vec_env(env_id, n_envs=n_envs, seed=seed,
        env_kwargs=env_kwargs)`` (a DummyVecEnv of Monitor-wrapped envs).

    Raises:
        ConfigError: If ``n_envs`` is not an integer >= 1, or ``native=True`` and the env has no
            usable native vector env.
    """
    if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer)) or n_envs < 1:
        raise bad_value("n_envs", n_envs, "use an integer >= 1")
    if native is None:
        native_ok = uses_native_vec_env(env_id)
    elif isinstance(native, bool):
        native_ok = native
    else:
        raise bad_value("native", native, "use None (where exact), True or False")
    if native_ok:
        try:
            return NativeVecEnv(env_id, int(n_envs), seed, env_kwargs)
        except ConfigError:
            if native:  # asked for explicitly: say why not
                raise
            # a kwarg the vector env does not take: the scalar envs decide (and may raise)
    return make_vec_env(env_id, n_envs=int(n_envs), seed=seed, env_kwargs=env_kwargs or None)
