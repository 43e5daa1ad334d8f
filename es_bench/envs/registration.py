"""Every ``gym.register`` call of es_bench, in one place.

``register_envs()`` runs on ``import es_bench`` and is idempotent. Gymnasium also imports this
package when an id is written as ``"es_bench:FlappyBird-v0"``.
"""

from __future__ import annotations

import gymnasium as gym

from es_bench.envs import atari, mujoco  # import neither ale_py nor mujoco
from es_bench.envs.flappy.constants import MAX_EPISODE_STEPS

FLAPPY_ID = "FlappyBird-v0"


def _register(env_id: str, **kwargs) -> None:
    if env_id not in gym.registry:
        gym.register(id=env_id, **kwargs)


def _register_flappy() -> None:
    _register(
        FLAPPY_ID,
        entry_point="es_bench.envs.flappy.env:FlappyBirdEnv",
        vector_entry_point="es_bench.envs.flappy.vector:FlappyBirdVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )


def _register_atari() -> None:
    """Register es_bench/Breakout-v0 and es_bench/BreakoutRAM-v0 (see es_bench.envs.atari)."""
    _register(
        atari.BREAKOUT_ID,
        entry_point="es_bench.envs.atari:make_breakout",
        vector_entry_point="es_bench.envs.atari:make_breakout_vector",
        max_episode_steps=atari.MAX_EPISODE_STEPS,
    )
    _register(
        atari.BREAKOUT_RAM_ID,
        entry_point="es_bench.envs.atari:make_breakout_ram",
        max_episode_steps=atari.MAX_EPISODE_STEPS,
    )


def _register_mujoco() -> None:
    """Register es_bench/HalfCheetah-v0, Hopper-v0, Walker2d-v0 (see es_bench.envs.mujoco)."""
    for env_id, factory in (
        (mujoco.HALF_CHEETAH_ID, "make_half_cheetah"),
        (mujoco.HOPPER_ID, "make_hopper"),
        (mujoco.WALKER2D_ID, "make_walker2d"),
    ):
        _register(
            env_id,
            entry_point=f"es_bench.envs.mujoco:{factory}",
            max_episode_steps=mujoco.MAX_EPISODE_STEPS,
        )


def register_envs() -> None:
    """Register all es_bench environments with Gymnasium (safe to call more than once)."""
    _register_flappy()
    _register_atari()
    _register_mujoco()
