"""Seeing FlappyBird-v0 play: render_fps, play keys, the vector env's frames, headless pygame."""

import json
import os
import subprocess
import sys
import textwrap

import gymnasium as gym
import numpy as np
import pygame
import pytest

import es_bench  # noqa: F401  (registers the envs)
from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.env import FlappyBirdEnv
from es_bench.envs.flappy.vector import FlappyBirdVectorEnv
from es_bench.errors import ConfigError

FRAME_SHAPE = (C.SCREEN_HEIGHT, C.SCREEN_WIDTH, 3)


def _run(code: str, env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=120, env=env)


# ------------------------------------------------------------------ render_fps
def test_render_fps_is_one_frame_per_agent_step():
    # one agent step plays frame_skip = 4 game frames at 30 fps
    assert C.FPS == 30 and C.FRAME_SKIP == 4
    assert FlappyBirdEnv.metadata["render_fps"] == 7.5
    assert gym.make("FlappyBird-v0").metadata["render_fps"] == 7.5
    assert gym.make_vec("FlappyBird-v0", num_envs=2).metadata["render_fps"] == 7.5


@pytest.mark.parametrize(("frame_skip", "fps"), [(1, 30), (2, 15), (3, 10), (8, 3.75)])
def test_render_fps_follows_the_frame_skip(frame_skip, fps):
    env = gym.make("FlappyBird-v0", frame_skip=frame_skip)
    vec = gym.make_vec("FlappyBird-v0", num_envs=2, frame_skip=frame_skip)
    for value in (env.metadata["render_fps"], vec.metadata["render_fps"]):
        assert value == fps
        assert isinstance(value, int) == float(fps).is_integer()  # play() wants an int where exact
    assert FlappyBirdEnv.metadata["render_fps"] == 7.5  # the class default is untouched


def test_human_window_ticks_at_render_fps():
    env = gym.make("FlappyBird-v0", render_mode="human", frame_skip=2)
    env.reset(seed=0)
    assert env.unwrapped._renderer.fps == 15
    env.close()


# ------------------------------------------------------------------- play keys
def test_play_keys_map_space_and_up_to_flap():
    keys = gym.make("FlappyBird-v0", render_mode="rgb_array").unwrapped.get_keys_to_action()
    space, up = pygame.K_SPACE, pygame.K_UP
    assert keys == {(space,): 1, (up,): 1, tuple(sorted((space, up))): 1}
    assert all(key == tuple(sorted(key)) and key for key in keys)  # play() looks up sorted tuples


def test_gymnasium_play_flaps_on_space():
    """gymnasium.utils.play.play with the env's keys: no key is a no-op, space flaps."""
    code = """
        import json
        import gymnasium as gym
        import pygame
        from gymnasium.utils.play import play
        import es_bench

        actions = []

        def callback(prev_obs, obs, action, reward, terminated, truncated, info):
            actions.append(int(action))
            if len(actions) == 1:
                pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_SPACE))
            else:
                pygame.event.post(pygame.event.Event(pygame.QUIT))

        play(gym.make("FlappyBird-v0", render_mode="rgb_array"), fps=60, callback=callback, seed=0)
        print(json.dumps(actions))
    """
    proc = _run(code, {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"})
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == [0, 1]


# --------------------------------------------------------------- vector render
def test_vector_render_equals_the_scalar_frames_at_the_same_state():
    n, seed = 4, 7
    venv = gym.make_vec("FlappyBird-v0", num_envs=n, render_mode="rgb_array", normalize_obs=False)
    envs = [gym.make("FlappyBird-v0", render_mode="rgb_array", normalize_obs=False) for _ in range(n)]
    vobs, _ = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        env.reset(seed=seed + i)
    restart = np.zeros(n, dtype=bool)
    rng = np.random.default_rng(0)
    ended = scored = 0
    for _ in range(120):
        frames = venv.render()
        assert isinstance(frames, list) and len(frames) == n
        for frame, env in zip(frames, envs, strict=True):
            assert frame.shape == FRAME_SHAPE and frame.dtype == np.uint8
            assert np.array_equal(frame, env.render())
        # flap when low in the next gap, with noise: passes pipes and dies now and then
        actions = ((vobs[:, 0] > vobs[:, 3] + 40 + 30 * rng.random(n)) & (vobs[:, 1] >= 0)).astype(np.int64)
        vobs, _, term, trunc, info = venv.step(actions)
        for i, env in enumerate(envs):
            if restart[i]:  # NEXT_STEP: the vector sub-env restarts and ignores the action
                env.reset()
            else:
                env.step(int(actions[i]))
        restart = term | trunc
        ended += int(restart.sum())
        scored = max(scored, int(info["score"].max()))
    assert ended >= 2 and scored >= 1  # frames with a death and a score label were compared


def test_vector_render_modes_are_cartpoles():
    assert FlappyBirdVectorEnv.metadata["render_modes"] == ["rgb_array"]
    with pytest.raises(ConfigError, match=r"invalid render_mode: got 'human'; .*HumanRendering"):
        gym.make_vec("FlappyBird-v0", num_envs=2, render_mode="human")


def test_vector_render_without_mode_warns_and_before_reset_fails():
    venv = gym.make_vec("FlappyBird-v0", num_envs=2)
    venv.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode='rgb_array'"):
        assert venv.render() is None
    with pytest.raises(RuntimeError, match=r"call reset\(\) first"):
        gym.make_vec("FlappyBird-v0", num_envs=2, render_mode="rgb_array").render()


def test_vector_close_releases_the_renderer():
    venv = gym.make_vec("FlappyBird-v0", num_envs=2, render_mode="rgb_array")
    venv.reset(seed=0)
    venv.render()
    venv.close()
    assert venv.unwrapped._renderer is None


# ------------------------------------------------------------ headless pygame
def test_rgb_array_starts_no_audio_and_no_display():
    """On a headless machine pygame.init() opened the mixer, and ALSA printed errors."""
    code = """
        import json
        import gymnasium as gym
        import es_bench

        env = gym.make("FlappyBird-v0", render_mode="rgb_array")
        env.reset(seed=0)
        frame = env.render()
        venv = gym.make_vec("FlappyBird-v0", num_envs=2, render_mode="rgb_array")
        venv.reset(seed=0)
        frames = venv.render()
        breakout = None
        try:
            import ale_py  # noqa: F401
        except ImportError:
            pass
        else:  # ALE turns on its SDL sound and screen for "human" only
            atari = gym.make("es_bench/BreakoutRAM-v0", render_mode="rgb_array")
            atari.reset(seed=0)
            ale = atari.unwrapped.ale
            breakout = [list(atari.render().shape), ale.getBool("sound"), ale.getBool("display_screen")]
        import pygame
        print(json.dumps({"shape": list(frame.shape), "n": len(frames), "mixer": pygame.mixer.get_init(),
                          "display": pygame.display.get_init(), "font": pygame.font.get_init(),
                          "breakout": breakout}))
    """
    unset = {"SDL_AUDIODRIVER", "SDL_VIDEODRIVER", "DISPLAY", "PYGAME_HIDE_SUPPORT_PROMPT"}
    proc = _run(code, {k: v for k, v in os.environ.items() if k not in unset})
    assert proc.returncode == 0, proc.stderr
    assert "ALSA" not in proc.stderr and "XDG_RUNTIME_DIR" not in proc.stderr, proc.stderr
    assert "pygame" not in proc.stdout.lower().split("{")[0]  # no "Hello from the pygame community"
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    breakout = out.pop("breakout")
    assert out == {"shape": list(FRAME_SHAPE), "n": 2, "mixer": None, "display": False, "font": True}
    assert breakout in (None, [[210, 160, 3], False, False])  # None: ale-py is not installed
