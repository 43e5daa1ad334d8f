"""es_bench.video: videos of saved models (ESAlgo, DQN, PPO), protocol runs and policies."""

import hashlib
import json
from pathlib import Path

import gymnasium as gym
import pytest
from stable_baselines3 import DQN, PPO

from es_bench import ESAlgo
from es_bench.errors import ConfigError, MissingDependencyError
from es_bench.protocols.store import RunRecord, Store
from es_bench.video import infer_algorithm, load_model, record_run_video, record_video

NEEDS_MOVIEPY = "the video extra (moviepy) is not installed: pip install 'es-bench[video]'"


def _moviepy():
    return pytest.importorskip("moviepy", reason=NEEDS_MOVIEPY)


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, Path]:
    """An untrained ESAlgo, DQN and PPO on FlappyBird-v0, saved as zips."""
    folder = tmp_path_factory.mktemp("models")
    models = {
        "ESAlgo": ESAlgo("MlpPolicy", "FlappyBird-v0", population_size=4, seed=0),
        "DQN": DQN("MlpPolicy", "FlappyBird-v0", seed=0),
        "PPO": PPO("MlpPolicy", "FlappyBird-v0", n_steps=64, batch_size=64, seed=0),
    }
    paths = {}
    for name, model in models.items():
        paths[name] = folder / f"{name.lower()}.zip"
        model.save(paths[name])
    return paths


def _frames(path: Path) -> tuple[float, int]:
    from moviepy.video.io.VideoFileClip import VideoFileClip

    with VideoFileClip(str(path)) as clip:
        return clip.fps, sum(1 for _ in clip.iter_frames())


# --------------------------------------------------------- without the extra
@pytest.mark.parametrize("algo", ["ESAlgo", "DQN", "PPO"])
def test_the_algorithm_is_read_from_the_zip(saved, algo):
    assert infer_algorithm(saved[algo]) == algo
    assert type(load_model(saved[algo])).__name__ == algo


def test_not_a_model_zip_is_a_config_error(tmp_path):
    bogus = tmp_path / "notes.zip"
    bogus.write_text("not a zip")
    with pytest.raises(ConfigError, match=r"invalid model: got '.*notes.zip'; give a zip saved"):
        infer_algorithm(bogus)
    with pytest.raises(ConfigError, match=r"invalid model: got 'missing\.zip'"):
        load_model("missing.zip")


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"out_path": "clip.avi"},
     r"invalid out_path: got 'clip\.avi'; end the file name in one of \['\.mp4', '\.gif'\]"),
    ({"episodes": 0}, "invalid episodes: got 0; use an integer >= 1"),
    ({"max_steps": 0}, "invalid max_steps: got 0; use an integer >= 1 or None"),
])
def test_bad_arguments_are_one_line_errors(kwargs, message):
    args = {"out_path": "clip.mp4", **kwargs}
    with pytest.raises(ConfigError, match=message):
        record_video(lambda obs: 0, "FlappyBird-v0", **args)


def test_without_moviepy_the_error_names_the_extra(monkeypatch, tmp_path):
    monkeypatch.setattr("es_bench.video.moviepy_installed", lambda: False)
    with pytest.raises(MissingDependencyError, match=r"pip install 'es-bench\[video\]'"):
        record_video(lambda obs: 0, "FlappyBird-v0", tmp_path / "clip.mp4")


# ------------------------------------------------------------ with the extra
@pytest.mark.parametrize("algo", ["ESAlgo", "DQN", "PPO"])
def test_a_saved_model_video_is_written(saved, algo, tmp_path):
    _moviepy()
    out = tmp_path / "videos" / f"{algo}.mp4"
    rec = record_video(saved[algo], "FlappyBird-v0", out, episodes=2, seed=3)
    assert rec.path == out and out.stat().st_size > 0
    assert rec.env_id == "FlappyBird-v0" and rec.fps == 7.5
    assert len(rec.episode_returns) == len(rec.episode_lengths) == 2
    fps, frames = _frames(out)
    assert fps == pytest.approx(7.5)
    # one frame per reset and per step; the encoder may drop or repeat the last one
    assert abs(frames - (sum(rec.episode_lengths) + 2)) <= 1


def test_a_breakout_video_plays_in_real_time(tmp_path):
    """One frame per agent step of 4 frames at 60 Hz: 15 fps (ALE's own metadata says 30)."""
    _moviepy()
    pytest.importorskip("ale_py")
    out = tmp_path / "breakout.mp4"
    rec = record_video(lambda obs: 1, "es_bench/BreakoutRAM-v0", out, max_steps=6)
    assert rec.fps == 15 and rec.episode_lengths == [6]
    fps, _ = _frames(out)
    assert fps == pytest.approx(15)


def test_a_policy_video_as_gif_with_a_step_cap(tmp_path):
    _moviepy()
    out = tmp_path / "flap.gif"
    rec = record_video(lambda obs: 1, "FlappyBird-v0", out, episodes=3, max_steps=5, fps=15)
    assert out.read_bytes()[:6] in (b"GIF87a", b"GIF89a")
    assert rec.episode_lengths == [5] and rec.fps == 15


def test_the_video_of_a_run(saved, tmp_path):
    _moviepy()
    run_dir = tmp_path / "run"
    config = {"env_id": "FlappyBird-v0", "eval_env_kwargs": {"reward_scheme": "original"},
              "vec_normalize": None}
    run_id = hashlib.sha256(json.dumps(config).encode()).hexdigest()[:16]
    with Store(run_dir, create=True) as store:
        store.init_protocol(name="video", protocol_hash="0" * 64, yaml_text="# video\n",
                            resolved={"env": {"id": "FlappyBird-v0"}}, source_path="video.yaml")
        store.register_runs([RunRecord(run_id, "es seed=0", "es", "ESAlgo", 0, 0, {}, None, config)])
    with pytest.raises(ConfigError, match="no run saved one: set `save_models: true`"):
        record_run_video(run_dir, run_id, tmp_path / "run.mp4")
    (run_dir / "models").mkdir()
    (run_dir / "models" / f"{run_id}.zip").write_bytes(saved["ESAlgo"].read_bytes())
    rec = record_run_video(run_dir, run_id, tmp_path / "run.mp4", max_steps=20)
    assert rec.path.stat().st_size > 0 and rec.env_id == "FlappyBird-v0"
    unknown = f"invalid run: got 'nope'; give a run id of this run directory \\({run_id}"
    with pytest.raises(ConfigError, match=unknown):
        record_run_video(run_dir, "nope", tmp_path / "run.mp4")


def test_a_vec_normalized_run_warns_that_its_statistics_are_not_kept(saved, tmp_path):
    _moviepy()
    run_dir = tmp_path / "run"
    config = {"env_id": "FlappyBird-v0", "eval_env_kwargs": {}, "vec_normalize": {"norm_obs": True}}
    with Store(run_dir, create=True) as store:
        store.init_protocol(name="video", protocol_hash="0" * 64, yaml_text="# video\n",
                            resolved={"env": {"id": "FlappyBird-v0"}}, source_path="video.yaml")
        store.register_runs([RunRecord("ppo0", "ppo seed=0", "ppo", "PPO", 0, 0, {}, None, config)])
    (run_dir / "models").mkdir()
    (run_dir / "models" / "ppo0.zip").write_bytes(saved["PPO"].read_bytes())
    with pytest.warns(UserWarning, match="run ppo0 trained on VecNormalize'd observations"):
        record_run_video(run_dir, "ppo0", tmp_path / "run.mp4", max_steps=5)


def test_an_env_instance_must_render_rgb_arrays(monkeypatch, tmp_path):
    monkeypatch.setattr("es_bench.video.moviepy_installed", lambda: True)  # the env is checked first
    with pytest.raises(ConfigError, match="invalid env render_mode: got None; make the env with"):
        record_video(lambda obs: 0, gym.make("FlappyBird-v0"), tmp_path / "clip.mp4")
    with pytest.raises(ConfigError, match="invalid env_kwargs: got"):
        record_video(lambda obs: 0, gym.make("FlappyBird-v0", render_mode="rgb_array"),
                     tmp_path / "clip.mp4", env_kwargs={"frame_skip": 2})
