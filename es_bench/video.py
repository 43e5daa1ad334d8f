"""Videos of agents playing: a saved model (ESAlgo, DQN, PPO zip), a protocol run or a policy.

:func:`record_video` plays episodes of an env with ``render_mode="rgb_array"`` and records them
with Gymnasium's :class:`~gymnasium.wrappers.RecordVideo` into one ``.mp4`` (or ``.gif``) file,
at the env's ``metadata["render_fps"]`` (7.5 for ``FlappyBird-v0``: one frame per agent step of
4 game frames at 30 fps, so the video plays at the game's speed; 15 for es_bench's Breakout
envs: 4 frames of the 60 Hz Atari per step). :func:`record_run_video` does
the same for the model a protocol run saved (``save_models: true``), with the run's env and
evaluation env kwargs.

RecordVideo writes with MoviePy, an optional dependency: ``pip install 'es-bench[video]'``.

Example:
    >>> from es_bench.video import record_video
    >>> record_video("es_flappy.zip", "FlappyBird-v0", "flappy.mp4", episodes=2)  # doctest: +SKIP
"""

from __future__ import annotations

import importlib.util
import json
import shutil
import sys
import tempfile
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import RecordVideo

from es_bench.envs import resolve_env_id
from es_bench.errors import ConfigError, bad_value, missing_dependency
from es_bench.protocols.store import Store
from es_bench.protocols.study.algorithm_names import resolve_algorithm

VIDEO_SUFFIXES = (".mp4", ".gif")
MODELS_DIR = "models"  # where a protocol run saves its model: RUN_DIR/models/<run_id>.zip

#: The module of a saved policy class -> the algorithm that saved it (PPO/A2C: see below).
_ALGO_OF_POLICY_MODULE = {
    "es_bench.algos.policies": "ESAlgo",
    "stable_baselines3.dqn.policies": "DQN",
    "stable_baselines3.sac.policies": "SAC",
    "stable_baselines3.td3.policies": "TD3",
}
_ACTOR_CRITIC_MODULE = "stable_baselines3.common.policies"  # PPO's and A2C's

Actor = Callable[[Any], Any]


@dataclass(frozen=True)
class Recording:
    """What :func:`record_video` wrote.

    Attributes:
        path: The video file.
        env_id: The id the env was made with (after :func:`~es_bench.envs.resolve_env_id`).
        fps: Frames per second of the video.
        episode_returns: The return of each episode played (the last one may be cut short by
            ``max_steps``).
        episode_lengths: Agent steps of each episode.
    """

    path: Path
    env_id: str
    fps: float
    episode_returns: list[float] = field(default_factory=list)
    episode_lengths: list[int] = field(default_factory=list)


def moviepy_installed() -> bool:
    """Whether MoviePy, which RecordVideo writes with (the ``video`` extra), can be imported."""
    return importlib.util.find_spec("moviepy") is not None


def _check_moviepy() -> None:
    if not moviepy_installed():
        raise missing_dependency("moviepy", "video", "recording a video (gymnasium's RecordVideo)")


def _check_out_path(out_path: str | Path) -> Path:
    path = Path(out_path)
    if path.suffix.lower() not in VIDEO_SUFFIXES:
        raise bad_value("out_path", str(out_path), f"end the file name in one of {list(VIDEO_SUFFIXES)}")
    return path


def _check_count(name: str, value: object, allow_none: bool = False) -> None:
    if allow_none and value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise bad_value(name, value, "use an integer >= 1" + (" or None" if allow_none else ""))


def infer_algorithm(path: str | Path) -> str:
    """The name of the algorithm that saved a Stable-Baselines3 model zip.

    Read from the zip's ``data`` (the saved policy class's module; ``clip_range`` tells PPO from
    A2C), without loading the model.

    Args:
        path: A zip written by ``model.save`` (ESAlgo, DQN, PPO, A2C, SAC, TD3).

    Raises:
        ConfigError: If the file is not such a zip, or its algorithm cannot be told.
    """
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        module = data["policy_class"]["__module__"]
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile):
        raise bad_value("model", str(path), "give a zip saved with model.save() by ESAlgo or SB3") from None
    if module == _ACTOR_CRITIC_MODULE:
        return "PPO" if "clip_range" in data else "A2C"
    if module in _ALGO_OF_POLICY_MODULE:
        return _ALGO_OF_POLICY_MODULE[module]
    raise ConfigError(
        f"cannot tell which algorithm saved {str(path)!r} (its policy class is from {module!r}); "
        "pass algo='PPO' (or another algorithm name, or 'package.module:Class')"
    )


def load_model(path: str | Path, algo: str | type | None = None) -> Any:
    """Load a saved model zip with the class of the algorithm that saved it.

    Args:
        path: The zip file.
        algo: The algorithm (a class, or a name such as ``"ESAlgo"``, ``"DQN"``, ``"PPO"`` or
            ``"package.module:Class"``); None: read from the zip (:func:`infer_algorithm`).

    Raises:
        ConfigError: If the file is missing or is not a model zip, or ``algo`` is unknown.
    """
    if not Path(path).is_file():
        raise bad_value("model", str(path), "give the path of a model zip saved with model.save()")
    cls = algo if isinstance(algo, type) else resolve_algorithm(algo or infer_algorithm(path))
    return cls.load(path)


def _actor(policy: Any, deterministic: bool) -> Actor:
    """``obs -> action`` for a model or policy with ``predict`` or a plain callable."""
    if hasattr(policy, "predict"):
        return lambda obs: policy.predict(obs, deterministic=deterministic)[0]
    if callable(policy):
        return policy
    raise bad_value("model_or_path", type(policy).__name__,
                    "give a model zip path, a model or policy with predict(), or a callable obs -> action")


def _to_action(action: Any) -> Any:
    """A scalar action out of a 0-d array (SB3's predict on one observation gives one)."""
    if isinstance(action, np.ndarray) and action.shape == ():
        return action.item()
    return action


def _play(env: gym.Env, act: Actor, episodes: int, seed: int | None,
          max_steps: int | None) -> tuple[list[float], list[int]]:
    """Play ``episodes`` episodes (at most ``max_steps`` agent steps in all); returns and lengths."""
    returns: list[float] = []
    lengths: list[int] = []
    steps = 0
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        total, length, done = 0.0, 0, False
        while not done and (max_steps is None or steps < max_steps):
            obs, reward, terminated, truncated, _ = env.step(_to_action(act(obs)))
            total, length, steps = total + float(reward), length + 1, steps + 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(length)
        if max_steps is not None and steps >= max_steps:
            break
    return returns, lengths


def _write(frames_mp4: Path, out: Path) -> None:
    """Move RecordVideo's mp4 to ``out``, or convert it to a GIF there."""
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".mp4":
        shutil.move(str(frames_mp4), out)
        return
    from moviepy.video.io.VideoFileClip import VideoFileClip  # the video extra

    with VideoFileClip(str(frames_mp4)) as clip:
        clip.write_gif(str(out), logger=None)


def _make_env(env: str | gym.Env, env_kwargs: dict[str, Any] | None) -> tuple[gym.Env, str]:
    """The env to record, made with ``render_mode="rgb_array"``, and its id."""
    if isinstance(env, gym.Env):
        if env_kwargs:
            raise bad_value("env_kwargs", env_kwargs, "pass env_kwargs with an env id, not with an env")
        if env.render_mode != "rgb_array":
            raise bad_value("env render_mode", env.render_mode,
                            "make the env with render_mode='rgb_array' (or pass its id)")
        return env, env.spec.id if env.spec is not None else type(env.unwrapped).__name__
    env_id = resolve_env_id(env)
    return gym.make(env_id, render_mode="rgb_array", **(env_kwargs or {})), env_id


def record_video(
    model_or_path: Any,
    env_id: str | gym.Env,
    out_path: str | Path,
    *,
    episodes: int = 1,
    seed: int | None = 0,
    deterministic: bool = True,
    max_steps: int | None = None,
    fps: float | None = None,
    env_kwargs: dict[str, Any] | None = None,
    algo: str | type | None = None,
) -> Recording:
    """Record an agent playing ``episodes`` episodes of an env into one video file.

    Args:
        model_or_path: A model zip path (ESAlgo, DQN, PPO, ...; the class is read from the
            zip unless ``algo`` is given), a model or policy with SB3's ``predict``, or a
            callable ``obs -> action``.
        env_id: A Gymnasium id (``FlappyBird-v0`` resolves to es_bench's env even when
            another package holds the bare id), or an env made with ``render_mode="rgb_array"``
            (closed when the video is written).
        out_path: The video file: ``.mp4``, or ``.gif``.
        episodes: Episodes to play, one after the other in the same video.
        seed: Seed of the first episode's reset (None: unseeded).
        deterministic: Passed to ``predict``.
        max_steps: Stop after this many agent steps in all (None: play the episodes out).
        fps: Frames per second of the video (None: the env's ``metadata["render_fps"]``).
        env_kwargs: ``gym.make`` keyword arguments (with an id only).
        algo: The algorithm of a model zip (a class or a name); None: read from the zip.

    Returns:
        A :class:`Recording` with the file's path and the episodes' returns and lengths.

    Raises:
        MissingDependencyError: If MoviePy (the ``video`` extra) is not installed.
        ConfigError: For a bad file name, count, model file or env.
    """
    out = _check_out_path(out_path)
    _check_count("episodes", episodes)
    _check_count("max_steps", max_steps, allow_none=True)
    _check_moviepy()
    policy = load_model(model_or_path, algo) if isinstance(model_or_path, (str, Path)) else model_or_path
    act = _actor(policy, deterministic)
    env, made_id = _make_env(env_id, env_kwargs)
    with tempfile.TemporaryDirectory(prefix="es_bench_video_") as tmp:
        folder = Path(tmp) / "frames"  # a new folder: RecordVideo warns about an existing one
        recorder = RecordVideo(env, str(folder), episode_trigger=lambda episode: episode == 0,
                               video_length=sys.maxsize, name_prefix="video", fps=fps)
        try:
            returns, lengths = _play(recorder, act, episodes, seed, max_steps)
        finally:
            recorder.close()  # writes the mp4 (and closes the env)
        _write(folder / "video-episode-0.mp4", out)
    return Recording(out, made_id, float(recorder.frames_per_sec), returns, lengths)


def _run_model(run_dir: Path, run_id: str) -> Path:
    """The model a protocol run saved, with a one-line error if it has none."""
    model = run_dir / MODELS_DIR / f"{run_id}.zip"
    if not model.is_file():
        saved = sorted(p.stem for p in (run_dir / MODELS_DIR).glob("*.zip"))
        hint = f"runs with a saved model: {', '.join(saved)}" if saved else (
            "no run saved one: set `save_models: true` in the protocol and rerun it")
        raise bad_value("run", run_id, f"{model} does not exist; {hint}")
    return model


def record_run_video(run_dir: str | Path, run_id: str, out_path: str | Path, **kwargs: Any) -> Recording:
    """Record the final model of a protocol run playing its env (see :func:`record_video`).

    The model is ``RUN_DIR/models/<run_id>.zip`` (written with ``save_models: true``); the env
    id, the evaluation env kwargs and the algorithm come from the run's record in the store.

    Args:
        run_dir: The ``--out`` directory of ``es-bench run``.
        run_id: The run's id (``es-bench report`` and the store list them).
        out_path: The video file (``.mp4`` or ``.gif``).
        **kwargs: More :func:`record_video` arguments (``episodes``, ``seed``, ``max_steps``,
            ``fps``, ``deterministic``).

    Raises:
        ConfigError: If the directory has no store, the run is unknown or saved no model.
    """
    run_dir = Path(run_dir)
    with Store(run_dir, readonly=True) as store:
        try:
            record = store.run(run_id)
        except KeyError:
            known = ", ".join(r.run_id for r in store.runs()[:10])
            raise bad_value("run", run_id, f"give a run id of this run directory ({known}, ...)") from None
    model = _run_model(run_dir, run_id)
    config = record.config
    if config.get("vec_normalize"):
        warnings.warn(f"run {run_id} trained on VecNormalize'd observations, whose statistics the run "
                      "directory does not keep: the video shows the model on raw observations",
                      UserWarning, stacklevel=2)
    return record_video(model, config["env_id"], out_path, env_kwargs=config.get("eval_env_kwargs"),
                        algo=record.algo, **kwargs)
