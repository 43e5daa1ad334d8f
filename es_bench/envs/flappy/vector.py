"""The native vector ``FlappyBird-v0``: all birds advance in one batched NumPy call.

Created by ``gym.make_vec("FlappyBird-v0", num_envs=N)`` through the registered
``vector_entry_point``, on :class:`~es_bench.envs.flappy.engine.FlappyEngine`. Sub-env ``i``
reset with seed ``s`` plays exactly the game the scalar env plays after ``reset(seed=s)``
(tests/envs/test_flappy_vector.py compares them step by step).

With ``render_mode="rgb_array"``, ``render()`` returns one frame per sub-env, as Gymnasium's
``CartPoleVectorEnv`` does: a list of ``num_envs`` arrays of shape (512, 288, 3), each the frame
the scalar env renders in the same state (tests/envs/test_rendering.py compares them).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.engine import FlappyEngine
from es_bench.envs.flappy.features import feature_bounds
from es_bench.envs.flappy.options import (
    VECTOR_RENDER_MODES,
    check_max_episode_steps,
    check_options,
    render_fps,
)
from es_bench.envs.flappy.render import FlappyRenderer
from es_bench.envs.flappy.tables import MAX_VECTOR_FRAME_SKIP
from es_bench.errors import bad_value

_NO_ROWS = np.zeros(0, dtype=np.int64)
_NO_ROWS.flags.writeable = False
_ONE = np.array(1, dtype=np.int64)  # a 0-d array operand is cheaper than a Python int (see engine._int0)


class SameStepArrays(NamedTuple):
    """One ``step`` of every sub-env with same-step autoreset, as arrays (``step_arrays``).

    Attributes:
        obs: float32 ``(num_envs, 8)``, after the autoresets (a new episode's first observation
            where one ended).
        reward: float64 ``(num_envs,)``.
        terminated: bool ``(num_envs,)``.
        truncated: bool ``(num_envs,)``.
        done: ``terminated | truncated``.
        info: ``score`` and ``frames`` of every sub-env after the autoresets, int64 arrays.
        ended: The sub-envs whose episode ended (and restarted), ascending int64 indices.
        final_obs: Their last observations, shape ``(len(ended), 8)``.
        final_info: Their ``score`` and ``frames`` at the end of the episode.
    """

    obs: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    done: np.ndarray
    info: dict[str, np.ndarray]
    ended: np.ndarray
    final_obs: np.ndarray
    final_info: dict[str, np.ndarray]


class FlappyBirdVectorEnv(VectorEnv):
    """``num_envs`` Flappy Bird games stepped together (see ``FlappyBirdEnv`` for the task).

    Autoreset follows Gymnasium 1.x: ``NEXT_STEP`` (default) returns the terminal observation
    on the step an episode ends and resets that sub-env on the next ``step`` (reward 0, both
    flags False); ``SAME_STEP`` resets at once and puts the terminal observation in
    ``info["final_obs"]`` (and ``info["final_info"]``); ``DISABLED`` never resets on its own
    (use ``reset(options={"reset_mask": mask})``). Truncation after ``max_episode_steps`` agent
    steps is done here (a vector env gets no ``TimeLimit`` wrapper).

    ``reset(seed=s)`` seeds sub-env ``i`` with ``s + i``; ``reset(seed=[s0, s1, ...])`` seeds
    each sub-env explicitly, as Gymnasium's ``SyncVectorEnv`` does.
    """

    metadata = {
        "render_modes": list(VECTOR_RENDER_MODES),
        "render_fps": render_fps(C.FRAME_SKIP),
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        frame_skip: int = C.FRAME_SKIP,
        reward_scheme: str = "paper",
        normalize_obs: bool = True,
        max_episode_steps: int | None = C.MAX_EPISODE_STEPS,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
    ):
        """Create the vector env; arguments as ``FlappyBirdEnv`` plus the vector ones above."""
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise bad_value("num_envs", num_envs, "use an integer >= 1")
        if render_mode is not None and render_mode not in VECTOR_RENDER_MODES:
            raise bad_value("render_mode", render_mode,
                            "the vector env renders only 'rgb_array' (one frame per sub-env); for a "
                            "window wrap it in gymnasium.wrappers.vector.HumanRendering or use "
                            "gym.make('FlappyBird-v0', render_mode='human')")
        check_options(frame_skip, reward_scheme, None)
        if frame_skip > MAX_VECTOR_FRAME_SKIP:
            raise bad_value("frame_skip", frame_skip,
                            f"the vector env supports at most {MAX_VECTOR_FRAME_SKIP} frames per step "
                            "(a longer step can reach the pipe after the next one); use "
                            "gym.make('FlappyBird-v0', frame_skip=...) for longer steps")
        check_max_episode_steps(max_episode_steps)
        try:
            autoreset_mode = AutoresetMode(autoreset_mode)
        except ValueError:
            raise bad_value("autoreset_mode", autoreset_mode,
                            f"use one of {[m.value for m in AutoresetMode]}") from None
        self.num_envs = num_envs
        self.frame_skip = frame_skip
        self.reward_scheme = reward_scheme
        self.normalize_obs = bool(normalize_obs)
        self.max_episode_steps = max_episode_steps
        self.autoreset_mode = autoreset_mode
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "autoreset_mode": autoreset_mode,
                         "render_fps": render_fps(frame_skip)}
        self._renderer: FlappyRenderer | None = None
        low, high = feature_bounds(self.normalize_obs)
        self.single_observation_space = spaces.Box(low, high, dtype=np.float32)
        self.single_action_space = spaces.Discrete(2)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.engine = FlappyEngine(num_envs, frame_skip=frame_skip, reward_scheme=reward_scheme)
        self._rngs: list[np.random.Generator | None] = [None] * num_envs
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._needs_reset = np.zeros(num_envs, dtype=bool)
        self._all = np.arange(num_envs)

    # ---------------------------------------------------------------- helpers
    def _obs(self) -> np.ndarray:
        return self.engine.observation(self.normalize_obs)

    def _info(self) -> dict[str, Any]:
        mask = np.ones(self.num_envs, dtype=bool)
        return {"score": self.engine.score.copy(), "_score": mask,
                "frames": self.engine.frames.copy(), "_frames": mask.copy()}

    def _seeds(self, seed: int | list[int | None] | None) -> list[int | None]:
        if seed is None:
            return [None] * self.num_envs
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise bad_value("seed", seed, f"give an int or a list of {self.num_envs} seeds")
        return seeds

    def _autoreset(self, indices: np.ndarray) -> None:
        self.engine.reset(indices)  # every sub-env has its generator after the first reset()
        self._steps[indices] = 0  # (step() counts the step before it autoresets)
        self._needs_reset[indices] = False

    def _reset_envs(self, indices: np.ndarray, seeds: list[int | None]) -> None:
        rngs = []
        for i in indices:
            s = seeds[i]
            if s is not None or self._rngs[i] is None:
                self._rngs[i], _ = seeding.np_random(s)
            rngs.append(self._rngs[i])
        self.engine.reset(indices, rngs)
        self._steps[indices] = 0
        self._needs_reset[indices] = False

    # -------------------------------------------------------------------- API
    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset all sub-envs, or those in ``options["reset_mask"]``."""
        seeds = self._seeds(seed)
        if options is not None and "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool)
            if mask.shape != (self.num_envs,):
                raise bad_value("options['reset_mask']", options["reset_mask"],
                                f"give a boolean array of shape ({self.num_envs},)")
            indices = np.flatnonzero(mask)
        else:
            indices = self._all
        self._reset_envs(indices, seeds)
        return self._obs(), self._info()

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env with ``actions`` (shape ``(num_envs,)``, values 0 or 1)."""
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            return self._same_step_tuple(self.step_arrays(actions))
        actions = self._check_step(actions)
        restarting = self._needs_reset
        flap = actions == 1
        self._steps += 1
        if restarting.any():  # NEXT_STEP: these sub-envs start over and do not play this step
            playing = ~restarting
            self._autoreset(np.flatnonzero(restarting))
            reward, terminated, _ = self.engine.step(flap, playing)
        else:
            reward, terminated, _ = self.engine.step(flap)
        # the engine gives reward 0 and no termination to the sub-envs that did not play
        truncated = np.zeros(self.num_envs, dtype=bool)
        if self.max_episode_steps is not None:
            truncated = self._steps >= self.max_episode_steps  # as TimeLimit: both flags may be set
        done = terminated | truncated
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            self._needs_reset = done
        else:  # DISABLED: the episode is over; stepping it again is the caller's error, keep it inert
            self.engine.alive &= ~done
        return self._obs(), reward, terminated, truncated, self._info()

    def step_arrays(self, actions: Any) -> SameStepArrays:
        """One same-step-autoreset ``step`` as plain arrays, without Gymnasium's info dicts.

        What ``step`` returns in ``SAME_STEP`` mode (``step`` is built on it), for callers that
        turn the step into their own format (the SB3 adapter, ``es_bench.envs.sb3_vec_env``).
        Every non-empty array is new and belongs to the caller (the empty ones of a step where
        no episode ended are shared and read-only).

        Args:
            actions: Shape ``(num_envs,)``, values 0 or 1.

        Returns:
            The step's :class:`SameStepArrays`.

        Raises:
            RuntimeError: If the env autoresets in another mode or was not reset.
        """
        if self.autoreset_mode != AutoresetMode.SAME_STEP:
            raise RuntimeError(f"step_arrays() needs autoreset_mode=SameStep, not {self.autoreset_mode}")
        actions = self._check_step(actions)
        e = self.engine
        self._steps += _ONE
        reward, terminated, _ = e.step(actions == _ONE)
        if self.max_episode_steps is None:
            truncated = np.zeros(self.num_envs, dtype=bool)
            done = terminated
        else:
            truncated = self._steps >= self.max_episode_steps  # as TimeLimit: both flags may be set
            done = terminated | truncated
        obs = e.observation(self.normalize_obs)
        ended = done.nonzero()[0]
        if not len(ended):
            return SameStepArrays(obs, reward, terminated, truncated, done,
                                  {"score": e.score.copy(), "frames": e.frames.copy()},
                                  _NO_ROWS, obs[:0], {"score": _NO_ROWS, "frames": _NO_ROWS})
        final_obs = obs.take(ended, axis=0)  # obs[ended], in a cheaper call
        final_info = {"score": e.score[ended], "frames": e.frames[ended]}
        e.reset(ended)  # every sub-env has its generator after the first reset()
        self._steps[ended] = 0  # (_needs_reset stays False in this mode)
        return SameStepArrays(e.observation(self.normalize_obs), reward, terminated, truncated, done,
                              {"score": e.score.copy(), "frames": e.frames.copy()},
                              ended, final_obs, final_info)

    def _check_step(self, actions: Any) -> np.ndarray:
        if self._rngs[0] is None:
            raise RuntimeError("step() called before reset(); call reset() first")
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"actions must have shape ({self.num_envs},), got {actions.shape}")
        return actions

    def _same_step_tuple(
        self, r: SameStepArrays
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """``step``'s return in ``SAME_STEP`` mode, Gymnasium's info (``final_obs``, ``final_info``)."""
        mask = np.ones(self.num_envs, dtype=bool)
        info: dict[str, Any] = {"score": r.info["score"], "_score": mask,
                                "frames": r.info["frames"], "_frames": mask.copy()}
        if len(r.ended):
            final_obs = np.zeros_like(r.obs)
            final_obs[r.ended] = r.final_obs
            info["final_obs"] = final_obs
            info["_final_obs"] = r.done.copy()
            final_info: dict[str, Any] = {}
            for key in ("score", "frames"):  # the values before the autoresets, of every sub-env
                before = r.info[key].copy()
                before[r.ended] = r.final_info[key]
                final_info[key] = before
                final_info["_" + key] = mask.copy()
            info["final_info"] = final_info
            info["_final_info"] = r.done.copy()
        return r.obs, r.reward, r.terminated, r.truncated, info

    def render(self) -> list[np.ndarray] | None:
        """Draw every sub-env's current state: a list of ``num_envs`` (512, 288, 3) uint8 frames.

        A sub-env whose episode just ended (``NEXT_STEP`` autoreset) shows its final state until
        the next ``step`` restarts it, as the scalar env does until ``reset``.
        """
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' "
                            "to gym.make_vec")
            return None
        if self._rngs[0] is None:
            raise RuntimeError("render() called before reset(); call reset() first")
        if self._renderer is None:
            self._renderer = FlappyRenderer(self.render_mode, self.metadata["render_fps"])
        e = self.engine
        y, pipe_x, gap_top, score = e.y, e.pipe_x, e.pipe_gap_top, e.score
        return [self._renderer.draw(y[i], pipe_x[i], gap_top[i], score[i]) for i in range(self.num_envs)]

    def close_extras(self, **kwargs: Any) -> None:
        """Release the renderer, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
