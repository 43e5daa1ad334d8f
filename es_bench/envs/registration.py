"""Every ``gym.register`` call of es_bench, in one place, and the ids protocols resolve to.

``register_envs()`` runs on ``import es_bench`` and is idempotent. Gymnasium also imports this
package when an id is written as ``"es_bench:FlappyBird-v0"``.

Flappy Bird is registered twice: as ``FlappyBird-v0``, the documented id, and as
``es_bench/FlappyBird-v0``, which no other package can take. Another package
(flappy-bird-gymnasium) registers the bare ``FlappyBird-v0`` too. If it was imported first,
es_bench leaves its registration alone; if it is imported after es_bench, Gymnasium lets it
replace es_bench's. Either way es_bench warns once (:class:`EnvIdClashWarning`) as soon as it
sees the clash, :func:`resolve_env_id` maps ``FlappyBird-v0`` to ``es_bench/FlappyBird-v0``,
and :func:`is_es_bench_env` tells the reference lookup not to score the other package's env.
"""

from __future__ import annotations

import sys
import warnings

import gymnasium as gym

from es_bench.envs import atari, mujoco  # import neither ale_py nor mujoco
from es_bench.envs.flappy.constants import ENV_ID, MAX_EPISODE_STEPS, NAMESPACED_ENV_ID

FLAPPY_ID = ENV_ID
FLAPPY_NAMESPACED_ID = NAMESPACED_ENV_ID
FLAPPY_ENTRY_POINT = "es_bench.envs.flappy.env:FlappyBirdEnv"
FLAPPY_VECTOR_ENTRY_POINT = "es_bench.envs.flappy.vector:FlappyBirdVectorEnv"
MODULE_PREFIX = "es_bench:"  # gym.make("es_bench:ID") imports es_bench, then makes ID

_warned_about: set[str] = set()  # the foreign entry points already warned about


class EnvIdClashWarning(UserWarning):
    """Another package holds an id es_bench registers (today only ``FlappyBird-v0``)."""


def _register(env_id: str, **kwargs) -> None:
    if env_id not in gym.registry:
        gym.register(id=env_id, **kwargs)


def _register_flappy() -> None:
    """Register ``es_bench/FlappyBird-v0``, and ``FlappyBird-v0`` unless another package holds it."""
    kwargs = {
        "entry_point": FLAPPY_ENTRY_POINT,
        "vector_entry_point": FLAPPY_VECTOR_ENTRY_POINT,
        "max_episode_steps": MAX_EPISODE_STEPS,
    }
    _register(FLAPPY_NAMESPACED_ID, **kwargs)
    _register(FLAPPY_ID, **kwargs)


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
    warn_if_flappy_id_taken()


def _entry_point_name(entry_point: object) -> str:
    """An entry point as ``"module:name"`` (Gymnasium accepts a string or a callable)."""
    if isinstance(entry_point, str):
        return entry_point
    module = getattr(entry_point, "__module__", "?")
    return f"{module}:{getattr(entry_point, '__qualname__', repr(entry_point))}"


def registered_entry_point(env_id: str) -> str | None:
    """The entry point ``env_id`` is registered with, as ``"module:name"`` (None if unregistered)."""
    spec = gym.registry.get(env_id.removeprefix(MODULE_PREFIX))
    return None if spec is None else _entry_point_name(spec.entry_point)


def is_es_bench_env(env_id: str) -> bool:
    """Whether ``env_id`` is registered with one of es_bench's entry points.

    Args:
        env_id: A Gymnasium id, with or without the ``"es_bench:"`` module prefix.

    Returns:
        True if ``gym.make(env_id)`` builds an es_bench env; False if another package's entry
        point holds the id or the id is not registered.
    """
    entry_point = registered_entry_point(env_id)
    return entry_point is not None and entry_point.startswith("es_bench.")


def flappy_clash_message(foreign_entry_point: str) -> str:
    """The one-line warning given when another package holds ``FlappyBird-v0``."""
    return (
        f"{FLAPPY_ID!r} is registered by another package (entry point {foreign_entry_point!r}), "
        f"not by es_bench (entry point {FLAPPY_ENTRY_POINT!r}): gym.make({FLAPPY_ID!r}) builds "
        f"that package's env, es_bench's reference scores are not applied to it and es_bench "
        f"protocols use {FLAPPY_NAMESPACED_ID!r}; write {FLAPPY_NAMESPACED_ID!r} to get "
        "es_bench's env"
    )


def _first_outside_caller() -> int:
    """The ``stacklevel`` of the first caller outside es_bench (``warnings`` skips import frames)."""
    frame, level = sys._getframe(1), 1
    while frame is not None:
        module = frame.f_globals.get("__name__", "")
        internal = module.startswith(("importlib._bootstrap", "_frozen_importlib"))
        ours = module in {"es_bench", "importlib"} or module.startswith("es_bench.")
        if not internal and not ours:
            return level
        frame, level = frame.f_back, level + (not internal)
    return level


def warn_if_flappy_id_taken() -> bool:
    """Warn (once per foreign entry point) if another package holds ``FlappyBird-v0``.

    Returns:
        True if the bare id is registered by another package.
    """
    entry_point = registered_entry_point(FLAPPY_ID)
    if entry_point is None or entry_point.startswith("es_bench."):
        return False
    if entry_point not in _warned_about:
        _warned_about.add(entry_point)
        warnings.warn(flappy_clash_message(entry_point), EnvIdClashWarning,
                      stacklevel=_first_outside_caller())
    return True


def resolve_env_id(env_id: str) -> str:
    """The id that builds es_bench's env for an id a protocol or a user names.

    ``FlappyBird-v0`` (or ``es_bench:FlappyBird-v0``) stays as given while es_bench's env holds
    it and becomes ``es_bench/FlappyBird-v0`` when another package has taken the bare id (with
    the one-time :class:`EnvIdClashWarning`). Every other id is returned unchanged.

    Args:
        env_id: A Gymnasium id.

    Returns:
        The id to pass to ``gym.make`` / ``gym.make_vec``.
    """
    if env_id.removeprefix(MODULE_PREFIX) != FLAPPY_ID:
        return env_id
    register_envs()  # idempotent: registers the bare id if nobody holds it yet
    return FLAPPY_NAMESPACED_ID if warn_if_flappy_id_taken() else env_id
