"""The scalar ``FlappyBird-v0`` environment: one bird on the pure-Python engine."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.features import feature_bounds
from es_bench.envs.flappy.options import RENDER_MODES, check_options, render_fps
from es_bench.envs.flappy.render import FlappyRenderer, keys_to_action
from es_bench.envs.flappy.scalar_engine import ScalarFlappyEngine


class FlappyBirdEnv(gym.Env[np.ndarray, np.int64]):
    """Flappy Bird with PLE's physics, as used by the ES-vs-DQN study.

    One bird runs on :class:`~es_bench.envs.flappy.scalar_engine.ScalarFlappyEngine` (pure
    Python); ``gym.make_vec`` runs many on the batched NumPy engine
    (:class:`~es_bench.envs.flappy.engine.FlappyEngine`). Both play by the rules of
    :mod:`es_bench.envs.flappy.rules`, and a test keeps them identical.

    ## Description
    A bird flies through an endless row of pipes. The game is a re-implementation of the PyGame
    Learning Environment (PLE) ``FlappyBird`` game, the engine the paper used, with PLE's
    constants (screen 288x512, 30 fps, gravity 1 px/frame² up to 10 px/frame, flap velocity -8,
    pipes 52 px wide moving 4 px/frame with a 100 px gap whose top is uniform in {25..192}).
    See :mod:`es_bench.envs.flappy.rules` for the frame-by-frame rules.

    ## Action Space
    ``Discrete(2)``: ``0`` = do nothing, ``1`` = flap. Each action is repeated for
    ``frame_skip`` frames (PLE's frame skip: a flap action flaps on every frame), so one agent
    step moves the pipes ``4 * frame_skip`` pixels.

    ## Observation Space
    ``Box(8,)`` float32, PLE's ``getGameState`` features:

    | index | feature                              | raw range (px)   |
    |-------|--------------------------------------|------------------|
    | 0     | bird y (down is positive)            | 0 .. 404         |
    | 1     | bird vertical velocity (px/frame)    | -8 .. 10         |
    | 2     | next pipe: centre x minus bird x     | -26 .. 571       |
    | 3     | next pipe: gap top y                 | 25 .. 192        |
    | 4     | next pipe: gap bottom y              | 125 .. 292       |
    | 5     | pipe after next: centre x minus bird x | -26 .. 571     |
    | 6     | pipe after next: gap top y           | 25 .. 192        |
    | 7     | pipe after next: gap bottom y        | 125 .. 292       |

    With ``normalize_obs=True`` (default) each feature is mapped linearly from its raw range to
    [-1, 1] (``es_bench.envs.flappy.features.normalize_features``); values slightly outside
    occur only on the frame of a death. ``normalize_obs=False`` gives the raw pixel units.

    ## Rewards
    ``reward_scheme="paper"`` (default, the paper's text): +0.1 for every agent step that ends
    alive, +1 per pipe passed, -1 on the step the bird dies (instead of the +0.1).
    ``reward_scheme="original"`` (the original study's code): +0.1 per frame survived, +1 per
    pipe passed, -5 on death. A pipe scores exactly once, when the bird reaches it.

    ## Starting State
    Bird at (57, 256) with velocity 0, starting with a flap (as PLE does); pipes at x = 340,
    484 and 628 with random gaps. Unlike PLE, the velocity is reset between episodes.

    ## Episode End
    Terminated when the bird hits a pipe, the ground (y >= 380.48) or the ceiling (y <= 0).
    Truncated by the registered ``TimeLimit`` after ``max_episode_steps=1000`` agent steps
    (4000 frames); :func:`es_bench.envs.flappy.reference.optimal_return` gives the optimal
    return under that cap.

    ## Arguments
    ``gym.make("FlappyBird-v0", frame_skip=4, reward_scheme="paper", normalize_obs=True,
    render_mode=None)``; ``render_mode`` is ``"rgb_array"`` (512x288x3 frames) or ``"human"``
    (a pygame window). ``info`` has ``score`` (pipes passed this episode) and
    ``frames`` (frames played). The native vector version is
    ``gym.make_vec("FlappyBird-v0", num_envs=N)``. The same env is registered as
    ``es_bench/FlappyBird-v0``, an id no other package can take.

    ## Rendering
    A rendered frame is the state after an agent step, so ``metadata["render_fps"]`` is the
    game's 30 frames per second divided by ``frame_skip``: 7.5 at the default frame skip, so
    that a video (``gymnasium.wrappers.RecordVideo``, ``es_bench.video.record_video``) or the
    ``human`` window plays at the game's real speed. :meth:`get_keys_to_action` maps space and
    the up arrow to flap, for ``gymnasium.utils.play.play`` (pass ``fps=``: ``play`` accepts
    only an integer).

    ## Version History
    * v0: initial release (es_bench 0.1.0).
    """

    metadata = {"render_modes": list(RENDER_MODES), "render_fps": render_fps(C.FRAME_SKIP)}

    def __init__(
        self,
        frame_skip: int = C.FRAME_SKIP,
        reward_scheme: str = "paper",
        normalize_obs: bool = True,
        render_mode: str | None = None,
    ):
        """Create the env; see the class docstring for the arguments."""
        check_options(frame_skip, reward_scheme, render_mode)
        self.frame_skip = frame_skip
        self.reward_scheme = reward_scheme
        self.normalize_obs = bool(normalize_obs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": render_fps(frame_skip)}
        low, high = feature_bounds(self.normalize_obs)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space = spaces.Discrete(2)
        self.engine = ScalarFlappyEngine(frame_skip=frame_skip, reward_scheme=reward_scheme)
        self._renderer = None

    def _info(self) -> dict[str, Any]:
        return {"score": self.engine.score, "frames": self.engine.frames}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new episode; ``seed`` re-seeds the gap generator (Gymnasium semantics)."""
        super().reset(seed=seed)
        self.engine.reset(self.np_random)
        if self.render_mode == "human":
            self.render()
        return self.engine.observation(self.normalize_obs), self._info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Play ``frame_skip`` frames with ``action`` (0 = no-op, 1 = flap)."""
        engine = self.engine
        if not engine.alive:
            raise RuntimeError("step() called after the episode ended; call reset() first")
        if action == 1:
            flap = True
        elif action == 0:
            flap = False
        else:
            raise ValueError(
                f"invalid action {action!r}; FlappyBird-v0 actions are 0 (no-op) or 1 (flap)")
        reward, died = engine.step(flap)
        if self.render_mode == "human":
            self.render()
        obs = engine.observation(self.normalize_obs)
        return obs, reward, died, False, {"score": engine.score, "frames": engine.frames}

    def render(self) -> np.ndarray | None:
        """Draw the current frame (``rgb_array``: return it; ``human``: show it)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        if self._renderer is None:
            self._renderer = FlappyRenderer(self.render_mode, self.metadata["render_fps"])
        e = self.engine
        return self._renderer.draw(e.y, e.pipe_x, e.pipe_gap_top, e.score)

    def get_keys_to_action(self) -> dict[tuple[int, ...], int]:
        """Keys for ``gymnasium.utils.play.play``: space or the up arrow flaps (1), else no-op (0)."""
        return keys_to_action()

    def close(self) -> None:
        """Close the pygame window, if any."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
