"""MuJoCo tasks for es_bench: Gymnasium's v5 HalfCheetah, Hopper and Walker2d, unchanged.

``gym.make("es_bench/Hopper-v0", **kwargs)`` is ``gymnasium.envs.mujoco.hopper_v5.HopperEnv
(**kwargs)`` (likewise ``half_cheetah_v5.HalfCheetahEnv`` and ``walker2d_v5.Walker2dEnv``) with
the wrappers ``gym.make`` adds: ``PassiveEnvChecker``, ``OrderEnforcing`` and
``TimeLimit(1000)``. Nothing else: no observation or reward normalisation (that belongs to the
algorithm: ES keeps running statistics and PPO uses ``VecNormalize``), no action repeat
(v5's own ``frame_skip`` of 5 physics steps per action is part of the task).

Keyword arguments are the v5 constructor's (``forward_reward_weight``, ``ctrl_cost_weight``,
``reset_noise_scale``, ``healthy_reward``, ``terminate_when_unhealthy``, ``frame_skip``,
``xml_file``, ``exclude_current_positions_from_observation``, ...) and ``MujocoEnv``'s
rendering ones (``render_mode``, ``width``, ``height``, ``camera_id``, ...); an unknown name
raises :class:`es_bench.errors.ConfigError` with the closest valid names.

The study ("Evolution Strategies for Deep RL pretraining", which used Brax's versions of these
tasks) reports "max" returns HalfCheetah 8000, Hopper 2500 and Walker2d 5000; they are the
``optimal`` reference scores (:func:`references`). ``mujoco`` is imported only when an env is
built.

MuJoCo 4 prints ``WARNING: compiler attribute 'settotalmass' is deprecated ...`` to stdout each
time Gymnasium's ``half_cheetah.xml`` is compiled (that file sets the attribute; the model it
builds is unchanged), which is hundreds of lines in a long ES->PPO log. When an env is first
built and no MuJoCo warning handler is installed, es_bench installs one that drops that one
message and turns every other MuJoCo warning into a Python ``RuntimeWarning``. A handler the
user set with ``mujoco.set_mju_user_warning`` before is left in place.
"""

from __future__ import annotations

import difflib
import importlib
import inspect
import warnings
from dataclasses import dataclass
from typing import Any

import gymnasium as gym

from es_bench.envs.scores import ReferenceScores, measured_random, measured_trivial
from es_bench.errors import bad_value, missing_dependency

HALF_CHEETAH_ID = "es_bench/HalfCheetah-v0"
HOPPER_ID = "es_bench/Hopper-v0"
WALKER2D_ID = "es_bench/Walker2d-v0"
MAX_EPISODE_STEPS = 1000


@dataclass(frozen=True)
class MujocoTask:
    """One wrapped Gymnasium MuJoCo task.

    Attributes:
        env_id: The es_bench id.
        module: The Gymnasium module defining the v5 env class.
        class_name: The v5 env class.
        optimal: The study's "max" return, used as the ``optimal`` reference score.
    """

    env_id: str
    module: str
    class_name: str
    optimal: float


TASKS: dict[str, MujocoTask] = {
    t.env_id: t
    for t in (
        MujocoTask(HALF_CHEETAH_ID, "gymnasium.envs.mujoco.half_cheetah_v5", "HalfCheetahEnv", 8000.0),
        MujocoTask(HOPPER_ID, "gymnasium.envs.mujoco.hopper_v5", "HopperEnv", 2500.0),
        MujocoTask(WALKER2D_ID, "gymnasium.envs.mujoco.walker2d_v5", "Walker2dEnv", 5000.0),
    )
}

# MujocoEnv.__init__ arguments a user may pass through the v5 class's **kwargs.
_MUJOCO_ENV_KWARGS = (
    "render_mode",
    "width",
    "height",
    "camera_id",
    "camera_name",
    "max_geom",
    "visual_options",
)


def _env_class(task: MujocoTask) -> type[gym.Env]:
    # mujoco is a heavy optional dependency (the "mujoco" extra): imported only when an env is
    # built, so that `import es_bench` works, and stays fast, without it
    try:
        import mujoco
    except ImportError as e:
        raise missing_dependency("mujoco", "mujoco", task.env_id) from e
    if mujoco.get_mju_user_warning() is None:
        mujoco.set_mju_user_warning(forward_mujoco_warning)
    return getattr(importlib.import_module(task.module), task.class_name)


# Warnings MuJoCo prints for Gymnasium's own model files that change nothing es_bench runs.
KNOWN_HARMLESS_WARNINGS = ("compiler attribute 'settotalmass' is deprecated",)


def forward_mujoco_warning(message: str) -> None:
    """MuJoCo warning handler: drop :data:`KNOWN_HARMLESS_WARNINGS`, warn about the rest.

    Args:
        message: The text MuJoCo passes to its user warning callback.
    """
    if message.startswith(KNOWN_HARMLESS_WARNINGS):
        return
    warnings.warn(f"MuJoCo: {message}", RuntimeWarning, stacklevel=2)


def valid_kwargs(env_id: str) -> list[str]:
    """Return the keyword arguments ``gym.make(env_id, ...)`` accepts for a MuJoCo task.

    Args:
        env_id: One of the ids in :data:`TASKS`.

    Raises:
        MissingDependencyError: If ``mujoco`` is not installed.
    """
    cls = _env_class(TASKS[env_id])
    params = inspect.signature(cls.__init__).parameters.values()
    named = [p.name for p in params if p.name != "self" and p.kind is not p.VAR_KEYWORD]
    return sorted(set(named) | set(_MUJOCO_ENV_KWARGS))


def make_mujoco(env_id: str, **kwargs: Any) -> gym.Env:
    """Build the Gymnasium v5 env behind ``env_id`` with ``kwargs`` passed through.

    Args:
        env_id: One of ``es_bench/HalfCheetah-v0``, ``es_bench/Hopper-v0``,
            ``es_bench/Walker2d-v0``.
        **kwargs: The v5 env's keyword arguments (see the module docstring).

    Returns:
        The unwrapped v5 env (``gym.make`` adds the 1000-step ``TimeLimit``).

    Raises:
        ConfigError: If ``env_id`` is not a MuJoCo task or a keyword is unknown.
        MissingDependencyError: If ``mujoco`` is not installed.
    """
    if env_id not in TASKS:
        raise bad_value("env_id", env_id, f"use one of {', '.join(TASKS)}")
    task = TASKS[env_id]
    valid = valid_kwargs(env_id)
    for name in kwargs:
        if name not in valid:
            close = difflib.get_close_matches(name, valid, n=3)
            hint = f"did you mean {' or '.join(map(repr, close))}? " if close else ""
            raise bad_value(f"keyword argument of {env_id}", name, f"{hint}valid: {', '.join(valid)}")
    return _env_class(task)(**kwargs)


def make_half_cheetah(**kwargs: Any) -> gym.Env:
    """Build ``es_bench/HalfCheetah-v0``: ``HalfCheetahEnv(**kwargs)`` (Gymnasium v5).

    Observation ``Box(-inf, inf, (17,), float64)``, action ``Box(-1, 1, (6,), float32)``; never
    terminates, so every episode is 1000 steps.

    Args:
        **kwargs: ``HalfCheetahEnv``'s keyword arguments, e.g. ``ctrl_cost_weight=0.1``,
            ``forward_reward_weight=1.0``, ``reset_noise_scale=0.1``.
    """
    return make_mujoco(HALF_CHEETAH_ID, **kwargs)


def make_hopper(**kwargs: Any) -> gym.Env:
    """Build ``es_bench/Hopper-v0``: ``HopperEnv(**kwargs)`` (Gymnasium v5).

    Observation ``Box(-inf, inf, (11,), float64)``, action ``Box(-1, 1, (3,), float32)``;
    terminates when the hopper is unhealthy (falls) unless ``terminate_when_unhealthy=False``.

    Args:
        **kwargs: ``HopperEnv``'s keyword arguments, e.g. ``ctrl_cost_weight=1e-3``,
            ``healthy_reward=1.0``, ``reset_noise_scale=5e-3``.
    """
    return make_mujoco(HOPPER_ID, **kwargs)


def make_walker2d(**kwargs: Any) -> gym.Env:
    """Build ``es_bench/Walker2d-v0``: ``Walker2dEnv(**kwargs)`` (Gymnasium v5).

    Observation ``Box(-inf, inf, (17,), float64)``, action ``Box(-1, 1, (6,), float32)``;
    terminates when the walker is unhealthy unless ``terminate_when_unhealthy=False``.

    Args:
        **kwargs: ``Walker2dEnv``'s keyword arguments, e.g. ``ctrl_cost_weight=1e-3``,
            ``healthy_reward=1.0``, ``reset_noise_scale=5e-3``.
    """
    return make_mujoco(WALKER2D_ID, **kwargs)


_OPTIMAL_SOURCE = (
    "the 'max' return the study reports for {name} (Evolution Strategies for Deep RL "
    "pretraining; Brax version of the task), used as-is for Gymnasium's v5 task"
)


def references() -> tuple[ReferenceScores, ...]:
    """The reference scores of the MuJoCo tasks (collected by :mod:`es_bench.envs.reference`).

    The trivial policies (measured by ``scripts/measure_random_scores.py --trivial``):
    HalfCheetah's is the zero action; Hopper's and Walker2d's hold the start pose, which earns
    their alive bonus (1 per step) for as long as the body stays up.
    """
    return tuple(
        ReferenceScores(
            task.env_id,
            *measured_random(task.env_id),
            task.optimal,
            _OPTIMAL_SOURCE.format(name=task.class_name.removesuffix("Env")),
            *measured_trivial(task.env_id),
        )
        for task in TASKS.values()
    )
