"""The Flappy id: ``es_bench/FlappyBird-v0`` too, and another package holding ``FlappyBird-v0``.

flappy-bird-gymnasium registers the bare ``FlappyBird-v0`` as well. Each import order runs in a
fresh interpreter (the registry is global); a stand-in package that registers the bare id the
same way keeps the tests meaningful where flappy-bird-gymnasium is not installed.
"""

import importlib.util
import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import gymnasium as gym
import pytest

import es_bench  # noqa: F401  (registers the envs)
from es_bench.envs import (
    FLAPPY_ID,
    FLAPPY_NAMESPACED_ID,
    EnvIdClashWarning,
    is_es_bench_env,
    reference_scores,
    registration,
    resolve_env_id,
    threshold_return,
)
from es_bench.envs.flappy.env import FlappyBirdEnv
from es_bench.errors import ConfigError

ES_ENTRY = "es_bench.envs.flappy.env:FlappyBirdEnv"
STAND_IN = "stand_in_flappy"
STAND_IN_ENTRY = f"{STAND_IN}:OtherFlappy"
REAL = "flappy_bird_gymnasium"
REAL_ENTRY = "flappy_bird_gymnasium:FlappyBirdEnv"
PACKAGES = [
    pytest.param(STAND_IN, STAND_IN_ENTRY, id="stand-in"),
    pytest.param(
        REAL, REAL_ENTRY, id="flappy-bird-gymnasium",
        marks=pytest.mark.skipif(importlib.util.find_spec(REAL) is None,
                                 reason="flappy-bird-gymnasium is not installed (the benchmark extra)"),
    ),
]

STAND_IN_SOURCE = '''
import gymnasium as gym
import numpy as np


class OtherFlappy(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (12,), np.float32)
    action_space = gym.spaces.Discrete(2)


gym.register(id="FlappyBird-v0", entry_point="stand_in_flappy:OtherFlappy")
'''

PROBE = '''
import json, warnings
warnings.simplefilter("default")
import gymnasium as gym
{imports}
from es_bench.envs import reference_scores, resolve_env_id

out = {{"bare_entry": str(gym.spec("FlappyBird-v0").entry_point),
        "namespaced_entry": str(gym.spec("es_bench/FlappyBird-v0").entry_point),
        "resolved": [resolve_env_id(i) for i in ("FlappyBird-v0", "es_bench:FlappyBird-v0",
                                                  "es_bench/FlappyBird-v0", "CartPole-v1")]}}
env = gym.make(out["resolved"][0])
out["made"] = type(env.unwrapped).__module__
try:
    reference_scores("FlappyBird-v0")
    out["bare_reference"] = "given"
except Exception as exc:
    out["bare_reference"] = type(exc).__name__ + ": " + str(exc)
out["namespaced_optimal"] = reference_scores("es_bench/FlappyBird-v0").optimal
resolve_env_id("FlappyBird-v0")
print(json.dumps(out))
'''


def _stand_in_dir(tmp_path: Path) -> Path:
    (tmp_path / f"{STAND_IN}.py").write_text(STAND_IN_SOURCE)
    return tmp_path


def _probe(imports: list[str], tmp_path: Path) -> tuple[dict, str]:
    code = textwrap.dedent(PROBE.format(imports="\n".join(f"import {m}" for m in imports)))
    path = f"{_stand_in_dir(tmp_path)}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"
    env = {**os.environ, "PYTHONPATH": path}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1]), proc.stderr


# --------------------------------------------------------------- without a clash
def test_both_ids_make_es_benchs_env():
    for env_id in (FLAPPY_ID, FLAPPY_NAMESPACED_ID):
        env = gym.make(env_id)
        assert isinstance(env.unwrapped, FlappyBirdEnv)
        assert env.spec.max_episode_steps == 1000
        assert is_es_bench_env(env_id)
    vec = gym.make_vec(FLAPPY_NAMESPACED_ID, num_envs=2)
    assert type(vec).__name__ == "FlappyBirdVectorEnv"


def test_resolve_keeps_ids_while_es_bench_holds_the_bare_one():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert resolve_env_id(FLAPPY_ID) == FLAPPY_ID
        assert resolve_env_id("es_bench:FlappyBird-v0") == "es_bench:FlappyBird-v0"
        assert resolve_env_id(FLAPPY_NAMESPACED_ID) == FLAPPY_NAMESPACED_ID
        assert resolve_env_id("es_bench/Hopper-v0") == "es_bench/Hopper-v0"


def test_both_ids_share_the_reference_scores():
    assert reference_scores(FLAPPY_NAMESPACED_ID) == reference_scores(FLAPPY_ID)
    assert threshold_return(FLAPPY_NAMESPACED_ID, 0.25) == threshold_return(FLAPPY_ID, 0.25)


# ------------------------------------------------- a foreign bare id, in-process
@pytest.fixture
def foreign_bare_id(monkeypatch):
    """The registry as after `import flappy_bird_gymnasium` (restored afterwards)."""
    spec = gym.envs.registration.EnvSpec(FLAPPY_ID, entry_point=STAND_IN_ENTRY)
    monkeypatch.setitem(gym.registry, FLAPPY_ID, spec)
    monkeypatch.setattr(registration, "_warned_about", set())
    return spec


def test_register_envs_leaves_a_foreign_bare_id_alone(foreign_bare_id):
    with pytest.warns(EnvIdClashWarning):
        registration.register_envs()
    assert gym.registry[FLAPPY_ID] is foreign_bare_id
    assert is_es_bench_env(FLAPPY_NAMESPACED_ID) and not is_es_bench_env(FLAPPY_ID)


def test_the_warning_names_both_entry_points_and_the_namespaced_id_once(foreign_bare_id):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        for _ in range(3):
            assert resolve_env_id(FLAPPY_ID) == FLAPPY_NAMESPACED_ID
            assert resolve_env_id("es_bench:FlappyBird-v0") == FLAPPY_NAMESPACED_ID
            registration.register_envs()
    clashes = [w for w in caught if issubclass(w.category, EnvIdClashWarning)]
    assert len(clashes) == 1
    assert str(clashes[0].message) == (
        f"'FlappyBird-v0' is registered by another package (entry point {STAND_IN_ENTRY!r}), "
        f"not by es_bench (entry point {ES_ENTRY!r}): gym.make('FlappyBird-v0') builds that "
        "package's env, es_bench's reference scores are not applied to it and es_bench protocols "
        "use 'es_bench/FlappyBird-v0'; write 'es_bench/FlappyBird-v0' to get es_bench's env"
    )
    assert clashes[0].filename == __file__  # points at the caller, not into es_bench


@pytest.mark.filterwarnings("ignore::es_bench.envs.EnvIdClashWarning")
def test_references_are_refused_for_the_foreign_env(foreign_bare_id):
    for env_id in (FLAPPY_ID, "es_bench:FlappyBird-v0"):
        with pytest.raises(ConfigError) as info:
            reference_scores(env_id)
        message = str(info.value)
        assert STAND_IN_ENTRY in message and "'es_bench/FlappyBird-v0'" in message
        assert "\n" not in message
        with pytest.raises(ConfigError):
            threshold_return(env_id, 0.25)
    assert reference_scores(FLAPPY_NAMESPACED_ID).optimal == 205.0


# ----------------------------------------- both import orders, in subprocesses
@pytest.mark.parametrize(("package", "entry_point"), PACKAGES)
def test_other_package_imported_first(package, entry_point, tmp_path):
    out, stderr = _probe([package, "es_bench"], tmp_path)
    _check_clash(out, stderr, entry_point)


@pytest.mark.parametrize(("package", "entry_point"), PACKAGES)
def test_other_package_imported_second(package, entry_point, tmp_path):
    out, stderr = _probe(["es_bench", package], tmp_path)
    _check_clash(out, stderr, entry_point)


def _check_clash(out: dict, stderr: str, entry_point: str) -> None:
    assert out["bare_entry"] == entry_point
    assert out["namespaced_entry"] == ES_ENTRY
    assert out["resolved"] == [FLAPPY_NAMESPACED_ID, FLAPPY_NAMESPACED_ID, FLAPPY_NAMESPACED_ID,
                               "CartPole-v1"]
    assert out["made"] == "es_bench.envs.flappy.env"
    assert out["bare_reference"].startswith("ConfigError: no reference scores for env 'FlappyBird-v0'")
    assert out["namespaced_optimal"] == 205.0
    assert stderr.count("EnvIdClashWarning") == 1, stderr
    assert f"(entry point {entry_point!r})" in stderr and f"(entry point {ES_ENTRY!r})" in stderr


def test_alone_es_bench_does_not_warn(tmp_path):
    out, stderr = _probe(["es_bench"], tmp_path)
    assert out["bare_entry"] == out["namespaced_entry"] == ES_ENTRY
    assert out["resolved"][:3] == [FLAPPY_ID, "es_bench:FlappyBird-v0", FLAPPY_NAMESPACED_ID]
    assert out["bare_reference"] == "given"
    assert "EnvIdClashWarning" not in stderr
