"""Pure-Python engine for one bird: the same rules as the batched engine, without NumPy overhead.

NumPy costs about a microsecond per operation however small the array, so a single bird runs
several times faster on Python floats. This class mirrors
:class:`~es_bench.envs.flappy.engine.FlappyEngine` rule for rule and draws the same gaps from
the same generator; ``tests/envs/test_flappy_vector.py`` runs the scalar and vector envs side
by side from the same seeds and actions for thousands of steps and compares every observation,
reward and flag, so the two cannot drift apart silently.
"""

from __future__ import annotations

import numpy as np

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.engine import OBS_CENTRE, OBS_HALF_RANGE
from es_bench.envs.flappy.physics import bird_frame

_CENTRE = [float(v) for v in OBS_CENTRE]
_HALF = [float(v) for v in OBS_HALF_RANGE]


class ScalarFlappyEngine:
    """State and rules of one Flappy Bird game (see the batched engine for the rules)."""

    def __init__(self, frame_skip: int = C.FRAME_SKIP, reward_scheme: str = "paper"):
        """Create the engine; call :meth:`reset` before stepping."""
        self.frame_skip = frame_skip
        self.reward_scheme = reward_scheme
        self.y = C.BIRD_START_Y
        self.vel = 0.0
        self.thrust = False
        self.flapped = False
        self.pipe_x = list(C.PIPE_INITIAL_X)
        self.pipe_gap_top = [0] * C.N_PIPES
        self.alive = True
        self.score = 0
        self.frames = 0
        self._gaps: list[int] = []
        self._next = 0
        self._rng: np.random.Generator | None = None

    def reset(self, rng: np.random.Generator) -> None:
        """Start a new episode drawing gaps from ``rng``.

        A new generator (a new seed) starts a fresh gap sequence; the same generator carries on
        with the current one, as in the batched engine.
        """
        if rng is not self._rng:
            self._rng = rng
            self._gaps = self._draw()
            self._next = 0
        self.y = C.BIRD_START_Y
        self.vel = 0.0
        self.thrust = False
        self.flapped = True
        self.pipe_x = list(C.PIPE_INITIAL_X)
        if self._next + C.N_PIPES > len(self._gaps):  # a new episode needs its 3 gaps in one block
            self._gaps = self._draw()
            self._next = 0
        self.pipe_gap_top = [self._take() for _ in range(C.N_PIPES)]
        self.alive = True
        self.score = 0
        self.frames = 0

    def _draw(self) -> list[int]:
        assert self._rng is not None
        return self._rng.integers(C.PIPE_GAP_TOP_MIN, C.PIPE_GAP_TOP_MAX + 1,
                                  size=C.GAP_BUFFER).tolist()

    def _take(self) -> int:
        if self._next >= len(self._gaps):
            self._gaps = self._draw()
            self._next = 0
        gap = self._gaps[self._next]
        self._next += 1
        return gap

    def step(self, flap: bool) -> tuple[float, bool]:
        """Play one agent step; returns ``(reward, died)``."""
        pipes = 0
        survived = 0
        for _ in range(self.frame_skip):
            if not self.alive:
                break
            pipes += self._frame(flap)
            survived += self.alive
        died = not self.alive
        if self.reward_scheme == "paper":
            reward = (-1.0 if died else 0.1) + pipes
        else:
            reward = 0.1 * survived + pipes + (-5.0 if died else 0.0)
        self.score += pipes
        return reward, died

    def _frame(self, flap: bool) -> int:
        y = self.y
        # PLE checks collisions on the previous frame's positions, then moves the bird
        dead = y >= C.GROUND_DEATH_Y or y <= C.CEILING_DEATH_Y
        passed = 0
        px = self.pipe_x
        gaps = self.pipe_gap_top
        for k in range(C.N_PIPES):
            x = px[k]
            if C.PIPE_HIT_MIN_X < x < C.PIPE_HIT_MAX_X:
                g = gaps[k]
                if y <= g or y > g + C.GAP_SAFE_BOTTOM_OFFSET:
                    dead = True
            if C.SCORE_MIN_X <= x < C.SCORE_MAX_X:
                passed += 1
            if x < C.PIPE_RECYCLE_BELOW_X:
                px[k] = C.PIPE_RECYCLE_X
                gaps[k] = self._take()
        self.y, self.vel, self.thrust, self.flapped = bird_frame(
            y, self.vel, self.thrust, self.flapped, flap)
        for k in range(C.N_PIPES):
            px[k] -= C.PIPE_SPEED
        if dead:
            self.alive = False
        self.frames += 1
        return passed

    def game_state(self) -> list[float]:
        """PLE's 8 features in pixel units (same definition as the batched engine)."""
        ahead = [(x, g) for x, g in zip(self.pipe_x, self.pipe_gap_top, strict=True)
                 if x + C.PIPE_WIDTH / 2 > C.BIRD_X]
        ahead.sort(key=lambda p: p[0])
        (x1, g1), (x2, g2) = ahead[0], ahead[1]
        return [self.y, self.vel, x1 - C.BIRD_X, float(g1), float(g1 + C.PIPE_GAP),
                x2 - C.BIRD_X, float(g2), float(g2 + C.PIPE_GAP)]

    def observation(self, normalize: bool) -> np.ndarray:
        """The observation as float32, scaled to about [-1, 1] when ``normalize``."""
        raw = self.game_state()
        if normalize:
            raw = [(v - c) / h for v, c, h in zip(raw, _CENTRE, _HALF, strict=True)]
        return np.array(raw, dtype=np.float32)
