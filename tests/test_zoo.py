"""es_bench.zoo: rl-baselines3-zoo with ES and es_bench's envs (docs/zoo.md).

rl_zoo3 patches Gymnasium's TimeLimit when imported, so everything that imports it runs in a
subprocess (``python -m es_bench.zoo ...``, as a user runs it); this process never imports it.
"""

from __future__ import annotations

import importlib.util
import inspect
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import es_bench  # registers the envs
from es_bench.algos import ESAlgo
from es_bench.zoo import ALGO, HYPERPARAMS_DIR, conf_file_for, hyperparams_file, load_presets
from es_bench.zoo.algo import ZooESAlgo
from es_bench.zoo.launcher import main, train_arguments
from es_bench.zoo.sampler import convert_es_params, sample_es_params

optuna = pytest.importorskip("optuna")
from stable_baselines3 import DQN, PPO  # noqa: E402

# find_spec, not importorskip: importing rl_zoo3 here would patch this process's TimeLimit
pytestmark = pytest.mark.skipif(importlib.util.find_spec("rl_zoo3") is None, reason="needs rl_zoo3")

ROOT = Path(__file__).resolve().parents[1]
PRESET_FILES = sorted(HYPERPARAMS_DIR.glob("*.yml"))
#: Keys rl_zoo3 consumes itself before building the model (ExperimentManager._preprocess_hyperparams).
ZOO_KEYS = {"n_timesteps", "n_envs", "env_kwargs", "env_wrapper", "frame_stack", "normalize", "policy"}
ALGO_CLASSES = {"es": ESAlgo, "dqn": DQN, "ppo": PPO}


def _zoo(*args: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    proc = subprocess.run(
        [sys.executable, "-m", "es_bench.zoo", *args],
        cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


# ---------------------------------------------------------------- presets
def test_es_bench_ships_es_dqn_and_ppo_presets() -> None:
    assert [p.name for p in PRESET_FILES] == ["dqn.yml", "es.yml", "ppo.yml"]


@pytest.mark.parametrize("path", PRESET_FILES, ids=lambda p: p.name)
def test_every_preset_names_a_registered_env_and_valid_arguments(path: Path) -> None:
    algo = ALGO_CLASSES[path.stem]
    accepted = set(inspect.signature(algo.__init__).parameters) | ZOO_KEYS
    for env_id, params in load_presets(path).items():
        if env_id not in ("atari", "default"):
            assert env_id in gym.registry, f"{path.name}: {env_id} is not registered"
        assert "n_timesteps" in params and "policy" in params, (path.name, env_id)
        unknown = set(params) - accepted
        assert not unknown, f"{path.name}: {env_id}: {algo.__name__} takes no {sorted(unknown)}"
        if path.stem == "es":
            assert "normalize" not in params  # ESAlgo normalises itself; VecNormalize is refused


FLAPPY = {"FlappyBird-v0", "es_bench/FlappyBird-v0"}
BREAKOUT = {"es_bench/Breakout-v0", "es_bench/BreakoutRAM-v0"}
MUJOCO = {"es_bench/Hopper-v0", "es_bench/Walker2d-v0", "es_bench/HalfCheetah-v0"}


def test_the_presets_cover_es_benchs_ids() -> None:
    assert set(load_presets(hyperparams_file("es"))) == FLAPPY | BREAKOUT | MUJOCO | {"atari", "default"}
    assert set(load_presets(hyperparams_file("dqn"))) == FLAPPY | BREAKOUT
    assert set(load_presets(hyperparams_file("ppo"))) == BREAKOUT | MUJOCO


def test_es_flappy_preset_is_the_paper_protocols_es() -> None:
    protocol = yaml.safe_load((ROOT / "protocols/paper/flappy.yaml").read_text())["algorithms"]["es"]
    preset = load_presets(hyperparams_file("es"))["FlappyBird-v0"]
    assert preset["population_size"] == 16 and preset["sigma"] == 0.05
    assert preset["learning_rate"] == 0.005
    for key in ("population_size", "sigma", "learning_rate", "episodes_per_candidate", "antithetic",
                "fitness_shaping", "optimizer", "normalize_observations", "clip_obs", "weight_decay"):
        assert preset[key] == protocol["hyperparams"][key], key
    assert protocol["policy_kwargs"] == {"net_arch": [64, 64], "activation_fn": "Tanh"}
    assert preset["policy_kwargs"] == "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"


def test_breakout_presets_do_not_preprocess_twice() -> None:
    for algo in ("es", "dqn", "ppo"):
        for env_id in ("es_bench/Breakout-v0", "es_bench/BreakoutRAM-v0"):
            params = load_presets(hyperparams_file(algo))[env_id]
            assert "frame_stack" not in params, (algo, env_id)
            assert "AtariWrapper" not in str(params.get("env_wrapper")), (algo, env_id)


def test_a_bad_preset_file_is_a_one_line_error(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yml"
    bad.write_text("- just\n- a list\n")
    with pytest.raises(es_bench.ConfigError, match="expected a mapping") as info:
        load_presets(bad)
    assert "\n" not in str(info.value)


# ---------------------------------------------------------------- launcher
def test_es_always_gets_es_bench_presets_and_dqn_ppo_only_for_listed_envs() -> None:
    assert conf_file_for(ALGO, "CartPole-v1") == HYPERPARAMS_DIR / "es.yml"
    assert conf_file_for("dqn", "es_bench/BreakoutRAM-v0") == HYPERPARAMS_DIR / "dqn.yml"
    assert conf_file_for("ppo", "es_bench/Hopper-v0") == HYPERPARAMS_DIR / "ppo.yml"
    assert conf_file_for("dqn", "CartPole-v1") is None  # rl_zoo3's own tuned preset
    assert conf_file_for("a2c", "FlappyBird-v0") is None


def test_train_arguments_add_the_conf_file_unless_one_is_given() -> None:
    es_yml = str(HYPERPARAMS_DIR / "es.yml")
    args = ["--algo", "es", "--env", "FlappyBird-v0", "-n", "100"]
    assert train_arguments(args) == ["--conf-file", es_yml, *args]
    mine = ["--algo", "es", "--env", "FlappyBird-v0", "-conf", "my.yml"]
    assert train_arguments(mine) == mine
    cartpole = ["--algo", "dqn", "--env", "CartPole-v1"]
    assert train_arguments(cartpole) == cartpole
    assert train_arguments(["--algo=dqn", "--env=es_bench/Breakout-v0"])[:2] == [
        "--conf-file", str(HYPERPARAMS_DIR / "dqn.yml")
    ]


def test_an_unknown_command_is_a_one_line_error(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fly", "--algo", "es"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown command 'fly'" in err and "train" in err
    assert main([]) == 2


# ---------------------------------------------------------------- sampler
def test_the_sampler_returns_esalgo_kwargs_that_build_a_model() -> None:
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for _ in range(5):
        trial = study.ask()
        kwargs = sample_es_params(trial, 0, 1, {})
        assert set(kwargs) == {"sigma", "learning_rate", "population_size"}
        assert 0.005 <= kwargs["sigma"] <= 0.3 and 1e-4 <= kwargs["learning_rate"] <= 0.1
        assert kwargs["population_size"] in (8, 16, 32, 64, 128)
        assert convert_es_params(trial.params) == kwargs  # what rl_zoo3's --trial-id loads
        model = ESAlgo("MlpPolicy", "FlappyBird-v0", backend="serial", seed=0, **kwargs)
        assert model.es.population_size == kwargs["population_size"]
        study.tell(trial, 0.0)


# ---------------------------------------------------------------- ZooESAlgo
def test_zoo_esalgo_load_takes_rl_zoo3s_seed(tmp_path: Path) -> None:
    model = ESAlgo("MlpPolicy", "FlappyBird-v0", backend="serial", seed=3)
    model.save(tmp_path / "m.zip")
    loaded = ZooESAlgo.load(tmp_path / "m.zip", seed=0, learning_rate=0.0)  # as rl_zoo3's enjoy
    obs = np.zeros((5, *model.observation_space.shape), dtype=np.float32)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0],
                                  model.predict(obs, deterministic=True)[0])


# ---------------------------------------------------------------- end to end
def test_train_es_through_the_zoo_saves_a_model_esalgo_loads(tmp_path: Path) -> None:
    _zoo("train", "--algo", "es", "--env", "FlappyBird-v0", "-n", "300", "--seed", "0",
         "--eval-freq", "-1", "--log-interval", "-2", "-f", str(tmp_path / "logs"), cwd=tmp_path)
    run = tmp_path / "logs" / "es" / "FlappyBird-v0_1"
    config = yaml.load((run / "FlappyBird-v0" / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(config)["population_size"] == 16 and dict(config)["sigma"] == 0.05
    model = ESAlgo.load(run / "FlappyBird-v0.zip")
    assert model.num_timesteps >= 300 and model.population_size == 16
    assert [m.out_features for m in model.policy.modules() if hasattr(m, "out_features")][:2] == [64, 64]
    env = gym.make("FlappyBird-v0")
    obs, _ = env.reset(seed=0)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(int(action))


@pytest.mark.slow
def test_enjoy_and_record_video_of_es_through_the_zoo(tmp_path: Path) -> None:
    logs = str(tmp_path / "logs")
    _zoo("train", "--algo", "es", "--env", "FlappyBird-v0", "-n", "2000", "--seed", "0",
         "--eval-freq", "500", "--save-freq", "500", "--eval-episodes", "2", "-f", logs, cwd=tmp_path)
    run = tmp_path / "logs" / "es" / "FlappyBird-v0_1"
    assert (run / "best_model.zip").is_file() and list(run.glob("rl_model_*_steps.zip"))
    out = _zoo("enjoy", "--algo", "es", "--env", "FlappyBird-v0", "-f", logs, "--no-render", "-n", "200",
               cwd=tmp_path).stdout
    assert "Mean reward:" in out
    _zoo("record_video", "--algo", "es", "--env", "FlappyBird-v0", "-f", logs, "-n", "50",
         "-o", str(tmp_path / "videos"), cwd=tmp_path)
    assert list((tmp_path / "videos").glob("*.mp4"))


def test_optimize_es_through_the_zoo(tmp_path: Path) -> None:
    out = _zoo("train", "--algo", "es", "--env", "FlappyBird-v0", "-n", "2000", "-optimize",
               "--n-trials", "2", "--n-evaluations", "2", "--eval-episodes", "2", "--no-optim-plots",
               "--seed", "0", "-f", str(tmp_path / "opt"), cwd=tmp_path).stdout
    value = float(out.split("Best trial:")[1].split("Value:")[1].split()[0])
    assert np.isfinite(value)  # the trials' evaluations ran (per-env-step callbacks)
    assert "population_size_pow" in out


@pytest.mark.slow
def test_dqn_through_the_zoo_on_breakout_ram(tmp_path: Path) -> None:
    pytest.importorskip("ale_py")
    _zoo("train", "--algo", "dqn", "--env", "es_bench/BreakoutRAM-v0", "-n", "300", "-params",
         "learning_starts:100", "buffer_size:1000", "--eval-freq", "-1", "--seed", "0",
         "-f", str(tmp_path / "logs"), cwd=tmp_path)
    run = tmp_path / "logs" / "dqn" / "es_bench-BreakoutRAM-v0_1"
    model = DQN.load(run / "es_bench-BreakoutRAM-v0.zip")
    assert model.num_timesteps == 300 and model.observation_space.shape == (128,)
    assert [m.out_features for m in model.q_net.modules() if hasattr(m, "out_features")][:2] == [256, 256]
