"""Breakout for es_bench: ALE ``Breakout-v5`` with the Atari preprocessing done exactly once.

The original study skipped frames twice on Breakout and scored ES on one clipped life; here the
emulator runs at ``frameskip=1`` and the only frame skip is :class:`AlePreprocessing`'s, episodes
are full games (5 lives), and the unclipped game score is always in ``info``.

Wrapper stack of ``gym.make("es_bench/Breakout-v0")``, from the emulator outwards:

1. ``ale_py.env.AtariEnv("breakout", obs_type="grayscale", frameskip=1,
   repeat_action_probability=0.25, full_action_space=False)``: ALE ``Breakout-v5``'s settings
   except ``frameskip=1``, so the emulator itself never skips frames.
2. :class:`AlePreprocessing` (``frame_skip=4, noop_max=30, fire_reset=True``): each agent step
   repeats the action for exactly 4 emulator frames (rewards summed) and returns the pixel-wise
   max of the last two frames, resized to 84x84 with area interpolation; reset presses FIRE and
   waits a random number of no-op frames. Adds ``info["raw_reward"]`` and ``info["raw_score"]``.
3. ``gymnasium.wrappers.FrameStackObservation(stack_size=4, padding_type="zero")``: observation
   ``Box(0, 255, (4, 84, 84), uint8)``, channel-first, oldest frame first, zero frames before
   the first one, exactly as ALE's ``AtariVectorEnv`` returns it.
4. Only with ``clip_rewards=True``: ``gymnasium.wrappers.ClipReward(-1, 1)``.
5. Added by ``gym.make``: ``PassiveEnvChecker``, ``OrderEnforcing``, ``TimeLimit(27000)``
   (27,000 agent steps = 108,000 frames = 30 minutes of play, the standard cap).

``es_bench/BreakoutRAM-v0`` uses ``obs_type="ram"`` in layer 1, the same layer 2 (its observation
is the 128-byte RAM after the last of the 4 frames; no pooling), :class:`ScaledRAM` instead of
layer 3 (``Box(0, 1, (128,), float32)``, bytes divided by 255), then layers 4 and 5.

``gym.make_vec("es_bench/Breakout-v0", num_envs=n)`` builds ALE's native C++
``ale_py.vector_env.AtariVectorEnv`` with the same settings (:func:`make_breakout_vector`). With
the same seed its observations, rewards and frame counts equal the scalar env's bit for bit
(sticky actions and autoresets included) when ``noop_max=0``, with two exceptions ALE imposes:
with no-op starts the number of no-op frames is drawn by different generators (NumPy here,
C++ ``std::mt19937`` in ALE), so the start states have the same distribution but differ per
seed; and on a truncation step ALE stops before capturing the step's last frame, so the newest
stacked frame of that one final observation differs.

``ale_py`` is imported only when an env is built; without it the factories raise
:class:`es_bench.errors.MissingDependencyError` with the install command.
"""

from __future__ import annotations

import functools
import math
import numbers
from types import ModuleType
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv, VectorWrapper

from es_bench.envs.reference import ReferenceScores, add_reference, measured_random
from es_bench.errors import bad_value, missing_dependency

BREAKOUT_ID = "es_bench/Breakout-v0"
BREAKOUT_RAM_ID = "es_bench/BreakoutRAM-v0"
GAME = "breakout"
FRAME_SKIP = 4
SCREEN_SIZE = 84
STACK_SIZE = 4
NOOP_MAX = 30
MAX_EPISODE_STEPS = 27_000  # agent steps; x FRAME_SKIP = 108,000 frames
REPEAT_ACTION_PROBABILITY = 0.25  # ALE v5 / Machado et al. (2018) sticky actions
RAM_SIZE = 128

HUMAN_SCORE = 30.5
GAME_MAX_SCORE = 864.0  # two walls of 432 points; the game ends after the second


def _ale_py(env_id: str = BREAKOUT_ID) -> ModuleType:
    try:
        import ale_py
    except ImportError as e:
        raise missing_dependency("ale_py", "atari", env_id) from e
    return ale_py


# --------------------------------------------------------------------------------------------
# Area resize: a NumPy copy of OpenCV's cv::resize(..., INTER_AREA) for uint8 images, the resize
# ALE's AtariVectorEnv uses. It repeats OpenCV's float32 arithmetic in OpenCV's order, so the
# scalar env's observations equal the vector env's bit for bit (and opencv is not a dependency).


def _area_table(src: int, dst: int) -> tuple[np.ndarray, np.ndarray]:
    """Source indices and float32 weights of each output pixel (OpenCV computeResizeAreaTab)."""
    scale = src / dst
    terms: list[list[tuple[int, float]]] = []
    for d in range(dst):
        f1 = d * scale
        f2 = f1 + scale
        cell = min(scale, src - f1)
        s1, s2 = math.ceil(f1), math.floor(f2)
        s2 = min(s2, src - 1)
        s1 = min(s1, s2)
        row: list[tuple[int, float]] = []
        if s1 - f1 > 1e-3:
            row.append((s1 - 1, (s1 - f1) / cell))
        row.extend((s, 1.0 / cell) for s in range(s1, s2))
        if f2 - s2 > 1e-3:
            row.append((s2, min(f2 - s2, 1.0, cell) / cell))
        terms.append(row)
    width = max(len(row) for row in terms)
    index = np.zeros((width, dst), dtype=np.intp)
    weight = np.zeros((width, dst), dtype=np.float32)  # padding terms have weight 0
    for d, row in enumerate(terms):
        for k, (s, w) in enumerate(row):
            index[k, d] = s
            weight[k, d] = np.float32(w)
    return index, weight


@functools.lru_cache(maxsize=8)
def _area_tables(
    src_hw: tuple[int, int], dst_hw: tuple[int, int]
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    return _area_table(src_hw[0], dst_hw[0]), _area_table(src_hw[1], dst_hw[1])


def resize_area(frame: np.ndarray, size: tuple[int, int] = (SCREEN_SIZE, SCREEN_SIZE)) -> np.ndarray:
    """Downscale a 2-D uint8 frame with area interpolation, exactly as OpenCV's ``INTER_AREA``.

    Args:
        frame: A ``(height, width)`` uint8 image (e.g. ALE's 210x160 grayscale screen).
        size: The output ``(height, width)``; each must not exceed the input's.

    Returns:
        The ``size`` uint8 image.
    """
    (yi, yw), (xi, xw) = _area_tables(frame.shape, size)  # type: ignore[arg-type]
    src = frame.astype(np.float32)
    rows = np.zeros((frame.shape[0], size[1]), dtype=np.float32)
    for k in range(xi.shape[0]):  # horizontal pass, terms added left to right
        rows = rows + src[:, xi[k]] * xw[k]
    out = np.zeros(size, dtype=np.float32)
    for k in range(yi.shape[0]):  # vertical pass, terms added top to bottom
        out = out + yw[k][:, None] * rows[yi[k]]
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


# --------------------------------------------------------------------------------------------
# Scalar wrappers


class AlePreprocessing(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Frame skip, max-pooling, resize, FIRE/no-op reset and raw score on an ALE ``AtariEnv``.

    It reproduces ALE's ``AtariVectorEnv`` preprocessing step for step, so that the scalar and
    the vector env are the same MDP:

    - step: the action is repeated for ``frame_skip`` emulator frames and the rewards summed;
      the loop stops at game over. The observation is the pixel-wise max of the last two frames
      (removes Atari flicker) resized to ``screen_size`` x ``screen_size`` by
      :func:`resize_area`, or, for a RAM env, the RAM after the last frame.
    - reset: when a seed is given, the ALE itself is seeded with it (``seed mod 2**31``, as
      sub-env 0 of ``AtariVectorEnv`` seeded with ``seed``), so sticky actions repeat exactly;
      then FIRE is pressed for one frame (launches the ball) and ``k - 1`` NOOP frames follow,
      ``k`` uniform in ``{0, ..., noop_max - 1}`` from the env's ``np_random``.
    - info: ``raw_reward`` (this step's unclipped game reward) and ``raw_score`` (the unclipped
      game score of the episode so far), plus ALE's ``lives``, ``episode_frame_number`` and
      ``frame_number``.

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
        _check_int("frame_skip", frame_skip, 1)
        _check_int("noop_max", noop_max, 0)
        _check_int("screen_size", screen_size, 1)
        self.frame_skip = frame_skip
        self.noop_max = noop_max
        self._ram = len(shape) == 1
        self._fire = bool(fire_reset) and "FIRE" in env.unwrapped.get_action_meanings()
        action = _ale_py().Action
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
            base.load_game()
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


# --------------------------------------------------------------------------------------------
# Factories (the registered entry points)


def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < low:
        raise bad_value(name, value, f"use an integer >= {low}")


def _check_bool(name: str, value: Any) -> None:
    if not isinstance(value, (bool, np.bool_)):
        raise bad_value(name, value, "use True or False")


def _check_common(
    repeat_action_probability: Any, full_action_space: Any, noop_max: Any, clip_rewards: Any
) -> None:
    p = repeat_action_probability
    if isinstance(p, bool) or not isinstance(p, numbers.Real) or not 0.0 <= p <= 1.0:
        raise bad_value(
            "repeat_action_probability",
            p,
            "use a probability in [0, 1] (0.25, the default, is ALE v5's sticky actions; 0 is a "
            "deterministic emulator)",
        )
    _check_bool("full_action_space", full_action_space)
    _check_int("noop_max", noop_max, 0)
    _check_bool("clip_rewards", clip_rewards)


def _make(
    obs_type: str,
    env_id: str,
    render_mode: str | None,
    repeat_action_probability: float,
    full_action_space: bool,
    noop_max: int,
    clip_rewards: bool,
) -> gym.Env:
    _check_common(repeat_action_probability, full_action_space, noop_max, clip_rewards)
    _ale_py(env_id)
    from ale_py.env import AtariEnv

    env: gym.Env = AtariEnv(
        GAME,
        obs_type=obs_type,  # type: ignore[arg-type]
        frameskip=1,
        repeat_action_probability=float(repeat_action_probability),
        full_action_space=bool(full_action_space),
        render_mode=render_mode,  # type: ignore[arg-type]
    )
    env = AlePreprocessing(env, frame_skip=FRAME_SKIP, noop_max=noop_max, fire_reset=True)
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
    )


def make_breakout_ram(
    render_mode: str | None = None,
    repeat_action_probability: float = REPEAT_ACTION_PROBABILITY,
    full_action_space: bool = False,
    noop_max: int = NOOP_MAX,
    clip_rewards: bool = False,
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
    )


class AtariVectorScores(VectorWrapper):
    """Add ``raw_reward``/``raw_score`` to ``AtariVectorEnv``'s info and optionally clip rewards.

    ALE's vector env runs with ``reward_clipping=False``; this wrapper keeps the unclipped game
    score per sub-env (reset on the autoreset step that follows an episode's end, the vector
    env's ``NEXT_STEP`` autoreset mode), returns float64 rewards like Gymnasium's
    ``SyncVectorEnv``, clipped to [-1, 1] when ``clip_rewards`` is set, and accepts any integer
    action array.

    Args:
        env: An ``ale_py.vector_env.AtariVectorEnv`` built with ``reward_clipping=False``.
        clip_rewards: Clip the returned rewards to [-1, 1].
    """

    def __init__(self, env: VectorEnv, clip_rewards: bool = False):
        super().__init__(env)
        self.clip_rewards = clip_rewards
        self._score = np.zeros(env.num_envs, dtype=np.float64)
        self._ended = np.zeros(env.num_envs, dtype=bool)

    def reset(
        self, *, seed: int | list[int] | np.ndarray | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset (all or ``options["reset_mask"]``) sub-envs; see ``AtariVectorEnv.reset``."""
        if isinstance(seed, (list, tuple)):  # AtariVectorEnv takes an int or an array
            seed = np.asarray(seed, dtype=np.int64)
        obs, info = self.env.reset(seed=seed, options=options)
        mask = (options or {}).get("reset_mask")
        which = slice(None) if mask is None else mask
        self._score[which] = 0.0
        self._ended[which] = False
        return obs, dict(info, raw_score=self._score.copy())

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env with ``actions`` (an integer array of shape ``(num_envs,)``)."""
        actions = np.asarray(actions)
        if np.issubdtype(actions.dtype, np.integer) and actions.dtype != np.int64:
            actions = actions.astype(np.int64)
        obs, reward, terminated, truncated, info = self.env.step(actions)
        raw = np.asarray(reward, dtype=np.float64)
        self._score[self._ended] = 0.0  # this step was the sub-env's autoreset
        self._score += raw
        self._ended = np.logical_or(terminated, truncated)
        out = np.clip(raw, -1.0, 1.0) if self.clip_rewards else raw
        return obs, out, terminated, truncated, dict(info, raw_reward=raw, raw_score=self._score.copy())


def make_breakout_vector(
    num_envs: int = 1,
    *,
    max_episode_steps: int = MAX_EPISODE_STEPS,
    repeat_action_probability: float = REPEAT_ACTION_PROBABILITY,
    full_action_space: bool = False,
    noop_max: int = NOOP_MAX,
    clip_rewards: bool = False,
    num_threads: int = 0,
    render_mode: str | None = None,
) -> VectorEnv:
    """Build ``gym.make_vec("es_bench/Breakout-v0", num_envs)`` on ALE's native vector env.

    ``ale_py.vector_env.AtariVectorEnv("breakout", num_envs, frameskip=4, maxpool=True,
    img_height=84, img_width=84, grayscale=True, stack_num=4, noop_max=noop_max,
    use_fire_reset=True, episodic_life=False, reward_clipping=False,
    max_num_frames_per_episode=4 * max_episode_steps, ...)`` (C++ threads, ``NEXT_STEP``
    autoreset) wrapped in :class:`AtariVectorScores`. ``reset(seed=s)`` seeds sub-env ``i`` with
    ``s + i``.

    Args:
        num_envs: Number of sub-envs.
        max_episode_steps: Agent steps before truncation (``gym.make_vec`` passes the registered
            27,000).
        repeat_action_probability: Sticky-action probability (default 0.25, as the scalar env;
            note ``AtariVectorEnv``'s own default is 0).
        full_action_space: Use ALE's 18 actions instead of Breakout's 4.
        noop_max: Random no-op start bound (0 disables it).
        clip_rewards: Clip rewards to [-1, 1]; ``info["raw_score"]`` stays unclipped.
        num_threads: C++ worker threads (0: one per core).
        render_mode: Must be ``None``: ``AtariVectorEnv`` cannot render.

    Returns:
        The vector env; observations ``(num_envs, 4, 84, 84)`` uint8.

    Raises:
        ConfigError: If an argument is out of range, or a render mode is requested.
        MissingDependencyError: If ``ale_py`` is not installed.
    """
    _check_common(repeat_action_probability, full_action_space, noop_max, clip_rewards)
    _check_int("num_envs", num_envs, 1)
    _check_int("max_episode_steps", max_episode_steps, 1)
    _check_int("num_threads", num_threads, 0)
    if render_mode is not None:
        raise bad_value(
            "render_mode",
            render_mode,
            "ALE's AtariVectorEnv cannot render; use gym.make_vec(..., "
            "vectorization_mode='sync', render_mode=...) or a scalar env",
        )
    _ale_py(BREAKOUT_ID)
    from ale_py.vector_env import AtariVectorEnv

    env = AtariVectorEnv(
        GAME,
        int(num_envs),
        num_threads=int(num_threads),
        max_num_frames_per_episode=int(max_episode_steps) * FRAME_SKIP,
        repeat_action_probability=float(repeat_action_probability),
        full_action_space=bool(full_action_space),
        img_height=SCREEN_SIZE,
        img_width=SCREEN_SIZE,
        grayscale=True,
        stack_num=STACK_SIZE,
        frameskip=FRAME_SKIP,
        maxpool=True,
        noop_max=int(noop_max),
        episodic_life=False,
        life_loss_info=False,
        reward_clipping=False,
        use_fire_reset=True,
    )
    return AtariVectorScores(env, clip_rewards=bool(clip_rewards))


# --------------------------------------------------------------------------------------------
# Reference scores

_HUMAN_SOURCE = (
    "human reference score 30.5 of the Atari-57 human-normalised-score tables (e.g. DeepMind's "
    "dqn_zoo atari_data.py, random 1.7); es_bench's Breakout optimum because the game maximum "
    f"{GAME_MAX_SCORE:g} would put 25% of optimal (~217) beyond every run of the study"
)

for _env_id in (BREAKOUT_ID, BREAKOUT_RAM_ID):
    add_reference(ReferenceScores(_env_id, *measured_random(_env_id), HUMAN_SCORE, _HUMAN_SOURCE))
