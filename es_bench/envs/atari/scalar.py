"""The scalar Breakout envs: :class:`AlePreprocessing`, :class:`ScaledRAM` and the factories.

``make_breakout`` and ``make_breakout_ram`` are the registered entry points of
``es_bench/Breakout-v0`` and ``es_bench/BreakoutRAM-v0`` (the wrapper stack is described in
:mod:`es_bench.envs.atari`).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from es_bench.envs.atari.resize import resize_area
from es_bench.envs.atari.settings import (
    BALL_Y_RAM,
    BREAKOUT_ID,
    BREAKOUT_RAM_ID,
    FIRE_ACTION,
    FRAME_SKIP,
    GAME,
    NOOP_MAX,
    REPEAT_ACTION_PROBABILITY,
    SCREEN_SIZE,
    STACK_SIZE,
    check_bool,
    check_common,
    check_int,
    import_ale_py,
    render_fps,
)


class AlePreprocessing(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Frame skip, max-pooling, resize, FIRE/no-op reset and raw score on an ALE ``AtariEnv``.

    It reproduces ALE's ``AtariVectorEnv`` preprocessing step for step, so that the scalar and
    the vector env are the same MDP:

    - step: the action is repeated for ``frame_skip`` emulator frames and the rewards summed;
      the loop stops at game over. The observation is the pixel-wise max of the last two frames
      (removes Atari flicker) resized to ``screen_size`` x ``screen_size`` by
      :func:`resize_area`, or, for a RAM env, the RAM after the last frame.
    - reset: when a seed is given, the ALE itself is seeded with it (``seed mod 2**31``, as
      sub-env 0 of ``AtariVectorEnv`` seeded with ``seed``), so sticky actions repeat exactly
      (the ROM load that seeding takes is done once per game, settings and seed in a process:
      :class:`SeededLoads`); then FIRE is pressed for one frame (launches the ball) and
      ``k - 1`` NOOP frames follow, ``k`` uniform in ``{0, ..., noop_max - 1}`` from the env's ``np_random``.
    - info: ``raw_reward`` (this step's unclipped game reward) and ``raw_score`` (the unclipped
      game score of the episode so far), plus ALE's ``lives``, ``episode_frame_number`` and
      ``frame_number``.
    - ``metadata["render_fps"]``: 60 / ``frame_skip`` (15), as a rendered frame is the screen
      after an agent step of ``frame_skip`` frames of the 60 Hz emulator, so a video of one
      frame per step (``gymnasium.wrappers.RecordVideo``, ``es-bench video``) plays in real time.

    Episodes end only at game over (no life-loss termination).

    Args:
        env: An ``ale_py.env.AtariEnv`` with ``frameskip=1`` and ``obs_type`` ``"grayscale"``
            or ``"ram"``.
        frame_skip: Emulator frames per agent step.
        noop_max: Bound of the random no-op start (0 disables it).
        fire_reset: Press FIRE once after each reset (if the game has a FIRE action).
        screen_size: Side of the square output image (pixel envs only).

    Raises:
        ValueError: If the wrapped env skips frames itself (that would skip frames twice) or
            its observation is neither a grayscale screen nor the RAM.
    """

    def __init__(
        self,
        env: gym.Env,
        frame_skip: int = FRAME_SKIP,
        noop_max: int = NOOP_MAX,
        fire_reset: bool = True,
        screen_size: int = SCREEN_SIZE,
    ):
        gym.utils.RecordConstructorArgs.__init__(
            self,
            frame_skip=frame_skip,
            noop_max=noop_max,
            fire_reset=fire_reset,
            screen_size=screen_size,
        )
        gym.Wrapper.__init__(self, env)
        if getattr(env.unwrapped, "_frameskip", None) != 1:
            raise ValueError(
                "AlePreprocessing needs an AtariEnv created with frameskip=1; got frameskip="
                f"{getattr(env.unwrapped, '_frameskip', None)!r} (frames would be skipped twice)"
            )
        shape = env.observation_space.shape
        if shape is None or len(shape) not in (1, 2):
            raise ValueError(
                f"AlePreprocessing needs obs_type 'grayscale' or 'ram'; got observation shape {shape}"
            )
        check_int("frame_skip", frame_skip, 1)
        check_int("noop_max", noop_max, 0)
        check_int("screen_size", screen_size, 1)
        self.frame_skip = frame_skip
        self.noop_max = noop_max
        self.metadata = {**env.metadata, "render_fps": render_fps(frame_skip)}
        self._ram = len(shape) == 1
        self._fire = bool(fire_reset) and "FIRE" in env.unwrapped.get_action_meanings()
        action = import_ale_py().Action
        self._fire_action, self._noop_action = action.FIRE, action.NOOP
        self._size = (screen_size, screen_size)
        self._frames = [np.zeros(shape, np.uint8), np.zeros(shape, np.uint8)]
        self._score = 0.0
        if not self._ram:
            self.observation_space = spaces.Box(0, 255, self._size, dtype=np.uint8)

    @property
    def ale(self) -> Any:
        """The underlying ``ale_py.ALEInterface``."""
        return self.env.unwrapped.ale

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the game, press FIRE, take the random no-op frames; see the class docstring."""
        base = self.env.unwrapped
        ale = self.ale
        seeds = None
        if seed is not None:
            # Seed NumPy as AtariEnv.reset(seed) does, but the ALE with the seed itself, as
            # AtariVectorEnv does, and load the ROM once (a ROM load takes ~0.1 s).
            np_seed, _ = base.seed_game(seed)
            seeds = (np_seed, int(seed) % 2**31)
            ale.setInt("random_seed", seeds[1])
            SEEDED_LOADS.load(base, seeds[1])
        _, info = self.env.reset(options=options)
        k = int(base.np_random.integers(self.noop_max)) if self.noop_max else 0
        if self._fire:
            ale.act(self._fire_action)
        for _ in range(k - int(self._fire)):
            ale.act(self._noop_action)
            if ale.game_over():
                ale.reset_game()
        self._score = 0.0
        if seeds is not None:
            info["seeds"] = seeds
        info.update(
            lives=ale.lives(),
            episode_frame_number=ale.getEpisodeFrameNumber(),
            frame_number=ale.getFrameNumber(),
            raw_score=0.0,
        )
        if self._ram:
            return ale.getRAM(), info
        self._frames[0] = ale.getScreenGrayscale()
        self._frames[1] = np.zeros_like(self._frames[0])
        return self._observe(), info

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Repeat ``action`` for ``frame_skip`` frames; see the class docstring."""
        total = 0.0
        terminated = truncated = False
        obs: np.ndarray = self._frames[0]
        info: dict[str, Any] = {}
        for t in range(self.frame_skip):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            if terminated or truncated:
                break
            if t == self.frame_skip - 2:
                self._frames[1] = obs
            elif t == self.frame_skip - 1:
                self._frames[0] = obs
        self._score += total
        info = dict(info, raw_reward=total, raw_score=self._score)
        return (obs if self._ram else self._observe()), total, terminated, truncated, info

    def _observe(self) -> np.ndarray:
        # In place, like ALE: after an early game over the stale pooled frame is reused.
        np.maximum(self._frames[0], self._frames[1], out=self._frames[0])
        return resize_area(self._frames[0], self._size)


class SeededLoads:
    """The emulator right after a seeded ROM load, kept per game, settings and seed.

    ALE draws sticky actions from a generator seeded only when the ROM is loaded, so a seeded
    reset reloads the ROM (``AtariEnv.load_game``): about 83 ms for Breakout, against 5 ms for
    the rest of the reset and 0.3 ms for a step. ES resets every lane with a seed each
    generation (population x episodes resets, with only ``episodes`` distinct seeds: common
    random numbers). The first load of a seed is kept as ``ale.cloneState(include_rng=True)``
    (the emulator and that generator, about 0.04 ms), and later loads of the same seed, in any
    env of the process with the same game, mode, difficulty, sticky-action probability and
    frame cap, restore it (about 0.05 ms). The restored emulator then plays every later frame
    as a fresh load does (``tests/envs/test_atari.py`` checks whole episodes under sticky
    actions, observation, reward and frame counter alike).

    Args:
        max_states: How many loaded states are kept (least recently used first out; 0 turns
            the cache off, and every seeded reset loads the ROM).
    """

    def __init__(self, max_states: int = 64):
        check_int("max_states", max_states, 0)
        self.max_states = max_states
        self.loads = 0
        self._states: OrderedDict[tuple[Any, ...], Any] = OrderedDict()
        self._lock = threading.Lock()

    def load(self, env: Any, ale_seed: int) -> None:
        """Put ``env`` in the state a ROM load leaves.

        Args:
            env: An ``ale_py`` ``AtariEnv`` whose ALE is seeded with ``ale_seed``.
            ale_seed: That seed (part of the key).
        """
        ale = env.ale
        key = (
            env._game,
            env._game_mode,
            env._game_difficulty,
            ale.getFloat("repeat_action_probability"),
            ale.getInt("max_num_frames_per_episode"),
            ale_seed,
        )
        with self._lock:
            state = self._states.get(key)
            if state is not None:
                self._states.move_to_end(key)
        if state is not None:
            ale.restoreState(state)
            return
        env.load_game()
        with self._lock:
            self.loads += 1
            if self.max_states:
                self._states[key] = ale.cloneState(include_rng=True)
                while len(self._states) > self.max_states:
                    self._states.popitem(last=False)

    def clear(self) -> None:
        """Forget every kept state (the next seeded reset of each seed loads the ROM)."""
        with self._lock:
            self._states.clear()


#: The process's kept post-load states, shared by every :class:`AlePreprocessing`.
SEEDED_LOADS = SeededLoads()


class AutoServe(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Press FIRE for the agent while no ball is in play (serves each ball; Breakout only).

    Breakout waits for FIRE to serve the ball, at the start of the game and after each lost
    life. The reset's single FIRE frame (:class:`AlePreprocessing`, as ALE's vector env) is lost
    to sticky actions with probability 0.25 (the emulator repeats the previous NOOP), after a
    lost life nothing serves, and the game does not always take FIRE at once (FIRE at the 2
    steps after a lost life missed 1 serve in 128 in a campaign ES policy's games). A policy
    that never presses FIRE then plays on without a ball until the step cap, which deterministic
    ES candidates do. rl-baselines3-zoo's Atari DQN never meets that state: SB3's
    ``AtariWrapper`` ends its training episodes at each lost life (``EpisodicLifeEnv``) and
    steps FIRE at the reset that follows (``FireResetEnv``). This wrapper keeps full 5-life
    episodes and serves for the agent instead: a step taken while no ball is in play (Breakout's
    RAM byte :data:`BALL_Y_RAM`, the ball's height, is 0) executes FIRE, whatever the action,
    and ``info["forced_fire"]`` says so; every other step is the agent's. An algorithm that
    records its own chosen action (DQN's replay buffer) records that one for a forced step
    (usually one per life).

    Args:
        env: :class:`AlePreprocessing` on Breakout (or a wrapper of it).
    """

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)
        self._serve = False

    def _no_ball(self) -> bool:
        return int(self.env.unwrapped.ale.getRAM()[BALL_Y_RAM]) == 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env; its next step presses FIRE if the reset's FIRE did not serve."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._serve = self._no_ball()
        return obs, dict(info, forced_fire=False)

    def step(self, action: Any) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step with ``action``, or with FIRE while no ball is in play."""
        forced = self._serve
        obs, reward, terminated, truncated, info = self.env.step(FIRE_ACTION if forced else action)
        self._serve = not (terminated or truncated) and self._no_ball()
        return obs, reward, terminated, truncated, dict(info, forced_fire=forced)


class ScaledRAM(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Scale the 128-byte Atari RAM to ``Box(0, 1, (128,), float32)`` (each byte / 255)."""

    def __init__(self, env: gym.Env):
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.ObservationWrapper.__init__(self, env)
        shape = env.observation_space.shape
        if shape is None or len(shape) != 1:
            raise ValueError(f"ScaledRAM needs a 1-D RAM observation; got shape {shape}")
        self.observation_space = spaces.Box(0.0, 1.0, shape, dtype=np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Return the RAM bytes divided by 255 as float32 (255 maps to exactly 1.0)."""
        return np.asarray(observation, dtype=np.float32) / np.float32(255.0)


def _make(
    obs_type: str,
    env_id: str,
    render_mode: str | None,
    repeat_action_probability: float,
    full_action_space: bool,
    noop_max: int,
    clip_rewards: bool,
    auto_serve: bool,
) -> gym.Env:
    check_common(repeat_action_probability, full_action_space, noop_max, clip_rewards)
    check_bool("auto_serve", auto_serve)
    import_ale_py(env_id)
    from ale_py.env import AtariEnv  # optional dependency, imported when an env is built

    env: gym.Env = AtariEnv(
        GAME,
        obs_type=obs_type,  # type: ignore[arg-type]
        frameskip=1,
        repeat_action_probability=float(repeat_action_probability),
        full_action_space=bool(full_action_space),
        render_mode=render_mode,  # type: ignore[arg-type]
    )
    env = AlePreprocessing(env, frame_skip=FRAME_SKIP, noop_max=noop_max, fire_reset=True)
    if auto_serve:
        env = AutoServe(env)
    if obs_type == "ram":
        env = ScaledRAM(env)
    else:
        env = gym.wrappers.FrameStackObservation(env, STACK_SIZE, padding_type="zero")
    if clip_rewards:
        env = gym.wrappers.ClipReward(env, -1.0, 1.0)
    return env


def make_breakout(
    render_mode: str | None = None,
    repeat_action_probability: float = REPEAT_ACTION_PROBABILITY,
    full_action_space: bool = False,
    noop_max: int = NOOP_MAX,
    clip_rewards: bool = False,
    auto_serve: bool = False,
) -> gym.Env:
    """Build ``es_bench/Breakout-v0`` (the module docstring lists the wrapper stack).

    Observation ``Box(0, 255, (4, 84, 84), uint8)``, channel-first (SB3's ``CnnPolicy``
    accepts it as is); action ``Discrete(4)`` (NOOP, FIRE, RIGHT, LEFT).

    Args:
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (passed to ALE).
        repeat_action_probability: Sticky actions: the probability that the emulator repeats the
            previous frame's action instead of the new one, each frame. Default 0.25 (ALE v5,
            Machado et al. 2018): without it Breakout is deterministic given the no-op start, and
            ES's deterministic policies can memorise open-loop action sequences.
        full_action_space: Use ALE's 18 actions instead of Breakout's 4.
        noop_max: Random no-op start bound (0 disables it: then reset is deterministic).
        clip_rewards: Clip each step's reward to [-1, 1] (for algorithms that train on clipped
            rewards, like DQN); ``info["raw_score"]`` stays the unclipped game score.
        auto_serve: Serve for the agent: FIRE at each step taken while no ball is in play
            (:class:`AutoServe`; default off: the agent must serve). Scalar envs only.

    Returns:
        The wrapped env (``gym.make`` adds the 27,000-step ``TimeLimit``).

    Raises:
        ConfigError: If an argument is out of range.
        MissingDependencyError: If ``ale_py`` is not installed.
    """
    return _make(
        "grayscale",
        BREAKOUT_ID,
        render_mode,
        repeat_action_probability,
        full_action_space,
        noop_max,
        clip_rewards,
        auto_serve,
    )


def make_breakout_ram(
    render_mode: str | None = None,
    repeat_action_probability: float = REPEAT_ACTION_PROBABILITY,
    full_action_space: bool = False,
    noop_max: int = NOOP_MAX,
    clip_rewards: bool = False,
    auto_serve: bool = False,
) -> gym.Env:
    """Build ``es_bench/BreakoutRAM-v0``: :func:`make_breakout`'s game rules, RAM observation.

    Observation ``Box(0, 1, (128,), float32)``: the console RAM after the last of the 4 frames,
    each byte divided by 255. Same arguments, frame skip, resets and episodes as
    :func:`make_breakout`.

    Args:
        render_mode: ``None``, ``"rgb_array"`` or ``"human"`` (passed to ALE).
        repeat_action_probability: Sticky-action probability (default 0.25, see
            :func:`make_breakout`).
        full_action_space: Use ALE's 18 actions instead of Breakout's 4.
        noop_max: Random no-op start bound (0 disables it).
        clip_rewards: Clip each step's reward to [-1, 1]; ``info["raw_score"]`` is unclipped.
        auto_serve: Serve for the agent (:class:`AutoServe`, see :func:`make_breakout`).

    Returns:
        The wrapped env (``gym.make`` adds the 27,000-step ``TimeLimit``).

    Raises:
        ConfigError: If an argument is out of range.
        MissingDependencyError: If ``ale_py`` is not installed.
    """
    return _make(
        "ram",
        BREAKOUT_RAM_ID,
        render_mode,
        repeat_action_probability,
        full_action_space,
        noop_max,
        clip_rewards,
        auto_serve,
    )
