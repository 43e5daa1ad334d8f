"""Pure-Python engine for one bird: the rules of :mod:`.rules`, applied frame by frame.

NumPy costs about a microsecond per operation however small the array, so a single bird runs
several times faster on Python floats. Each frame calls the rule functions of :mod:`.rules` and
:func:`~es_bench.envs.flappy.physics.bird_frame`; the batched engine
(:class:`~es_bench.envs.flappy.engine.FlappyEngine`) plays from look-up tables built from the
same functions and draws the same gaps from the same generator.
``tests/envs/test_flappy_vector.py`` runs the scalar and vector envs side by side from the same
seeds and actions for thousands of steps and compares every observation, reward and flag, so
the tables cannot drift from the rules silently.

Pipes keep their cyclic order and are at least :data:`~es_bench.envs.flappy.rules.MIN_PIPE_SPACING`
apart, so in a frame only the next pipe (the first ahead of the bird) can kill the bird or score,
and only the pipe before it can be recycled: a frame checks just those two.
"""

from __future__ import annotations

import numpy as np

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.features import OBS_CENTRE, OBS_HALF_RANGE
from es_bench.envs.flappy.physics import bird_frame
from es_bench.envs.flappy.rules import (
    BIRD_START,
    RECYCLED_PIPE_X,
    bird_dies,
    draw_gaps,
    pipe_ahead,
    pipe_recycles,
    pipe_scores,
    step_reward,
)

_C0, _C1, _C2, _C3, _C4, _C5, _C6, _C7 = (float(v) for v in OBS_CENTRE)
_H0, _H1, _H2, _H3, _H4, _H5, _H6, _H7 = (float(v) for v in OBS_HALF_RANGE)
_AFTER = tuple((k + 1) % C.N_PIPES for k in range(C.N_PIPES))  # cyclic successor of a pipe
_SPEED = C.PIPE_SPEED
assert C.N_PIPES == 3  # _frame moves the three pipes without a loop


class ScalarFlappyEngine:
    """State and rules of one Flappy Bird game.

    Attributes:
        y, vel, thrust, flapped: The bird (see :func:`~es_bench.envs.flappy.physics.bird_frame`).
        pipe_x, pipe_gap_top: Pipe centre x and gap top of the 3 pipes (lists).
        next_pipe: Index of the next pipe: the first, in cyclic order, still ahead of the bird.
        alive, score, frames: Whether the bird is alive, pipes passed and frames played in the
            current episode.
    """

    def __init__(self, frame_skip: int = C.FRAME_SKIP, reward_scheme: str = "paper"):
        """Create the engine; call :meth:`reset` before stepping."""
        self.frame_skip = frame_skip
        self.reward_scheme = reward_scheme
        self.y, self.vel, self.thrust, self.flapped = BIRD_START
        self.pipe_x = list(C.PIPE_INITIAL_X)
        self.pipe_gap_top = [0] * C.N_PIPES
        self.next_pipe = 0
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
        self.y, self.vel, self.thrust, self.flapped = BIRD_START
        self.pipe_x = list(C.PIPE_INITIAL_X)
        self.next_pipe = 0
        if self._next + C.N_PIPES > len(self._gaps):  # a new episode needs its 3 gaps in one block
            self._gaps = self._draw()
            self._next = 0
        self.pipe_gap_top = [self._take() for _ in range(C.N_PIPES)]
        self.alive = True
        self.score = 0
        self.frames = 0

    def _draw(self) -> list[int]:
        assert self._rng is not None
        return draw_gaps(self._rng, C.GAP_BUFFER).tolist()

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
        frames_alive = 0
        frame = self._frame
        for _ in range(self.frame_skip):
            if not self.alive:
                break
            pipes += frame(flap)
            frames_alive += self.alive
        died = not self.alive
        self.score += pipes
        return step_reward(self.reward_scheme, pipes, died, frames_alive), died

    def _frame(self, flap: bool) -> int:
        """Play one frame (see :mod:`.rules` for the order); returns the pipes it scored."""
        y = self.y
        px = self.pipe_x
        n = self.next_pipe
        x = px[n]
        # PLE checks collisions on the previous frame's positions, then moves the bird
        dead = bird_dies(y, x, self.pipe_gap_top[n])
        passed = 1 if pipe_scores(x) else 0
        if pipe_recycles(px[n - 1]):  # the pipe before the next one (index -1: the last pipe)
            px[n - 1] = RECYCLED_PIPE_X
            self.pipe_gap_top[n - 1] = self._take()
        self.y, self.vel, self.thrust, self.flapped = bird_frame(
            y, self.vel, self.thrust, self.flapped, flap)
        px[0] -= _SPEED
        px[1] -= _SPEED
        px[2] -= _SPEED
        if not pipe_ahead(px[n]):
            self.next_pipe = _AFTER[n]
        if dead:
            self.alive = False
        self.frames += 1
        return passed

    def game_state(self) -> list[float]:
        """PLE's 8 features in pixel units (see :mod:`.features`)."""
        px, gaps = self.pipe_x, self.pipe_gap_top
        n1 = self.next_pipe
        n2 = _AFTER[n1]
        g1, g2 = gaps[n1], gaps[n2]
        return [self.y, self.vel, px[n1] - C.BIRD_X, float(g1), float(g1 + C.PIPE_GAP),
                px[n2] - C.BIRD_X, float(g2), float(g2 + C.PIPE_GAP)]

    def observation(self, normalize: bool) -> np.ndarray:
        """The observation as float32, scaled by :func:`~.features.normalize_features` when ``normalize``."""
        r = self.game_state()
        if normalize:  # normalize_features, element by element (the same float64 arithmetic)
            r = [(r[0] - _C0) / _H0, (r[1] - _C1) / _H1, (r[2] - _C2) / _H2, (r[3] - _C3) / _H3,
                 (r[4] - _C4) / _H4, (r[5] - _C5) / _H5, (r[6] - _C6) / _H6, (r[7] - _C7) / _H7]
        return np.array(r, dtype=np.float32)
