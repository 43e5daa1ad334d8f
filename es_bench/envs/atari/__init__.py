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
   waits a random number of no-op frames. Adds ``info["raw_reward"]`` and ``info["raw_score"]``,
   and sets ``metadata["render_fps"]`` to 15 (one rendered frame per agent step of 4 frames of
   the 60 Hz Atari; ALE's own 30 would play videos at double speed).
   Only with ``auto_serve=True``: :class:`AutoServe`, which presses FIRE for the agent while
   no ball is in play (otherwise the game waits for the agent to serve, and a policy that
   never does plays on to the step cap).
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
stacked frame of that one final observation differs. With ``auto_serve=True`` it is a
Gymnasium ``SyncVectorEnv`` of scalar envs instead (serving reads the RAM, which ALE's vector
env does not give). ``BreakoutRAM-v0`` has no native
vector entry point: ``gym.make_vec`` steps scalar envs.

``ale_py`` is imported only when an env is built; without it the factories raise
:class:`es_bench.errors.MissingDependencyError` with the install command.

The package is split by job: :mod:`.settings` (ids, settings, argument checks), :mod:`.resize`
(the OpenCV-exact area resize), :mod:`.scalar` (the wrappers and ``gym.make`` factories),
:mod:`.vector` (the ``gym.make_vec`` factory) and :mod:`.reference` (reference scores). The
names below are re-exported here, so ``es_bench.envs.atari.<name>`` and the registered entry
points ``es_bench.envs.atari:make_breakout`` etc. keep working.
"""

from __future__ import annotations

from es_bench.envs.atari.resize import resize_area
from es_bench.envs.atari.scalar import (
    AlePreprocessing,
    AutoServe,
    ScaledRAM,
    SeededLoads,
    make_breakout,
    make_breakout_ram,
)
from es_bench.envs.atari.settings import (
    BALL_Y_RAM,
    BREAKOUT_ID,
    BREAKOUT_RAM_ID,
    FIRE_ACTION,
    FRAME_SKIP,
    GAME,
    GAME_MAX_SCORE,
    HUMAN_SCORE,
    MAX_EPISODE_STEPS,
    NOOP_MAX,
    RAM_SIZE,
    REPEAT_ACTION_PROBABILITY,
    SCREEN_SIZE,
    STACK_SIZE,
)
from es_bench.envs.atari.vector import AtariVectorScores, make_breakout_vector

__all__ = [
    "BALL_Y_RAM",
    "BREAKOUT_ID",
    "BREAKOUT_RAM_ID",
    "FIRE_ACTION",
    "FRAME_SKIP",
    "GAME",
    "GAME_MAX_SCORE",
    "HUMAN_SCORE",
    "MAX_EPISODE_STEPS",
    "NOOP_MAX",
    "RAM_SIZE",
    "REPEAT_ACTION_PROBABILITY",
    "SCREEN_SIZE",
    "STACK_SIZE",
    "AlePreprocessing",
    "AtariVectorScores",
    "AutoServe",
    "ScaledRAM",
    "SeededLoads",
    "make_breakout",
    "make_breakout_ram",
    "make_breakout_vector",
    "resize_area",
]
