"""es_bench/HalfCheetah-v0, Hopper-v0, Walker2d-v0: Gymnasium's v5 tasks with kwargs passed on."""

import re
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check
from stable_baselines3.common.env_checker import check_env as sb3_check

import es_bench  # noqa: F401
from es_bench.errors import ConfigError, MissingDependencyError

pytest.importorskip("mujoco")  # optional engine (the "mujoco" extra; installed by the "test" extra)

from es_bench.envs.mujoco import (
    HALF_CHEETAH_ID,
    HOPPER_ID,
    MAX_EPISODE_STEPS,
    TASKS,
    WALKER2D_ID,
    forward_mujoco_warning,
)

SHAPES = {HALF_CHEETAH_ID: (17, 6), HOPPER_ID: (11, 3), WALKER2D_ID: (17, 6)}
V5_CLASS = {HALF_CHEETAH_ID: "HalfCheetahEnv", HOPPER_ID: "HopperEnv", WALKER2D_ID: "Walker2dEnv"}
# gymnasium.utils.env_checker's notes on infinite Box bounds (after its colour code)
INFINITE_BOUND_NOTES = [
    r".*" + re.escape("WARN: A Box observation space minimum value is -infinity. This is probably too low."),
    r".*" + re.escape("WARN: A Box observation space maximum value is infinity. This is probably too high."),
]


@pytest.mark.parametrize("env_id", list(TASKS))
def test_spaces_and_registration(env_id):
    assert gym.spec(env_id).max_episode_steps == MAX_EPISODE_STEPS == 1000
    env = gym.make(env_id)
    assert type(env.unwrapped).__name__ == V5_CLASS[env_id]
    assert type(env.unwrapped).__module__.endswith("_v5")
    n_obs, n_act = SHAPES[env_id]
    assert env.observation_space.shape == (n_obs,) and env.observation_space.dtype == np.float64
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (n_act,), np.float32)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float64 and obs in env.observation_space


@pytest.mark.parametrize("env_id", list(TASKS))
def test_gymnasium_and_sb3_env_checkers(env_id):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test ...
        # ... except the notes on infinite bounds: Gymnasium's v5 observation spaces are
        # Box(-inf, inf) by design (joint velocities and positions have no bound)
        for note in INFINITE_BOUND_NOTES:
            warnings.filterwarnings("ignore", message=note, category=UserWarning)
        gym_check(gym.make(env_id).unwrapped, skip_render_check=True)
        sb3_check(gym.make(env_id), warn=True)


def test_paper_kwargs_are_passed_through():
    env = gym.make(HOPPER_ID, ctrl_cost_weight=0.01, reset_noise_scale=0.1, healthy_reward=2.0)
    base = env.unwrapped
    assert (base._ctrl_cost_weight, base._reset_noise_scale, base._healthy_reward) == (0.01, 0.1, 2.0)
    env = gym.make(HALF_CHEETAH_ID, forward_reward_weight=2.0)
    assert env.unwrapped._forward_reward_weight == 2.0
    assert env.spec.kwargs == {"forward_reward_weight": 2.0}


def test_unknown_kwarg_is_a_config_error_with_a_suggestion():
    with pytest.raises(ConfigError, match="got 'ctrl_cost'; did you mean 'ctrl_cost_weight'"):
        gym.make(WALKER2D_ID, ctrl_cost=0.1)


def test_missing_mujoco_gives_the_install_hint(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'es-bench\[mujoco\]'"):
        gym.make(HOPPER_ID)


def test_half_cheetah_episode_is_truncated_at_1000_steps():
    env = gym.make(HALF_CHEETAH_ID)
    env.reset(seed=0)
    env.action_space.seed(0)
    steps, truncated = 0, False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated
        steps += 1
    assert steps == 1000


def test_seeded_reset_is_deterministic():
    env = gym.make(WALKER2D_ID)
    a, _ = env.reset(seed=4)
    b, _ = env.reset(seed=4)
    np.testing.assert_array_equal(a, b)


def test_half_cheetah_build_does_not_print_the_settotalmass_deprecation(capfd):
    # MuJoCo 4 prints it to stdout from C each time Gymnasium's half_cheetah.xml is compiled
    gym.make(HALF_CHEETAH_ID).close()
    captured = capfd.readouterr()
    assert "settotalmass" not in captured.out + captured.err


def test_other_mujoco_warnings_become_python_warnings():
    with pytest.warns(RuntimeWarning, match=r"^MuJoCo: Nan, Inf or huge value in QACC"):
        forward_mujoco_warning("Nan, Inf or huge value in QACC at DOF 0.")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        forward_mujoco_warning("compiler attribute 'settotalmass' is deprecated and will be removed")


def test_a_warning_handler_the_user_set_is_kept():
    import mujoco

    before = mujoco.get_mju_user_warning()
    received = []
    mujoco.set_mju_user_warning(received.append)
    try:
        gym.make(HALF_CHEETAH_ID).close()
    finally:
        mujoco.set_mju_user_warning(before)
    assert any("settotalmass" in message for message in received)
