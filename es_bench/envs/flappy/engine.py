"""The batched Flappy Bird engine that serves both the scalar and the vector env.

One :class:`FlappyEngine` holds the state of ``num_envs`` birds as NumPy arrays and advances all
of them in one call, frame by frame, with PLE's FlappyBird rules (see
:mod:`es_bench.envs.flappy.constants`). The scalar env is this engine with ``num_envs=1``, so the
scalar and vector envs cannot drift apart.

Per PLE frame, in PLE's order:

1. a flap (if the action is 1 and ``y > -48``) sets ``vel = 0`` and arms the thrust;
2. collisions are checked on the positions of the previous frame: a pipe with
   ``31 < x < 100`` kills the bird unless ``gap_top < y <= gap_top + 76``; a pipe with
   ``83 <= x < 87`` scores +1 (exactly once per pipe, since pipes move 4 px per frame);
   a pipe with ``x < -52`` is recycled to ``x = 397.6`` with a new gap;
   ``y >= 380.48`` (ground) or ``y <= 0`` (ceiling) kills the bird;
3. the bird moves: gravity ``vel += 1`` while ``vel < 10`` and no thrust is active; an armed
   thrust adds ``-9`` once (so a flap gives ``vel = -8``), the frame after it has no gravity;
   then ``y += vel``;
4. pipes move ``x -= 4``.

An agent step repeats its action for ``frame_skip`` frames (as PLE's ``frame_skip`` does, so a
flap action flaps on every frame) and stops early when the bird dies.

Differences from PLE, on purpose: velocity and thrust are reset at every episode start (PLE keeps
the velocity of the previous episode); gaps are drawn from each sub-env's own
``numpy.random.Generator`` in blocks of :data:`~es_bench.envs.flappy.constants.GAP_BUFFER`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from es_bench.envs.flappy import constants as C

REWARD_SCHEMES = ("paper", "original")
N_FEATURES = 8


class FlappyEngine:
    """State and rules of ``num_envs`` independent Flappy Bird games.

    Attributes:
        y: Bird centre y (pixels, down is positive), shape ``(num_envs,)``.
        vel: Bird vertical velocity (pixels per frame), shape ``(num_envs,)``.
        thrust: Whether a thrust was applied on the previous frame (PLE's ``thrust_time > 0``).
        flapped: Whether a flap is armed (PLE's ``flapped``).
        pipe_x: Pipe centre x, shape ``(num_envs, 3)``.
        pipe_gap_top: Pipe gap top y, shape ``(num_envs, 3)``.
        alive: Whether each bird is alive.
        score: Pipes passed in the current episode.
        frames: Frames played in the current episode.
    """

    def __init__(
        self,
        num_envs: int,
        frame_skip: int = C.FRAME_SKIP,
        reward_scheme: str = "paper",
        gap_blocks: int = 1,
    ):
        """Create the engine (call :meth:`reset` before stepping).

        Args:
            num_envs: Number of birds simulated together.
            frame_skip: PLE frames per agent step (the action repeats on each).
            reward_scheme: ``"paper"`` (+0.1 per step survived, +1 per pipe, -1 on death) or
                ``"original"`` (+0.1 per frame survived, +1 per pipe, -5 on death).
            gap_blocks: Blocks of ``GAP_BUFFER`` gaps drawn at a time. The gap sequence a seed
                gives does not depend on it (blocks are always drawn one after another); the
                planner uses a large value so that no refill happens within an episode.
        """
        self.num_envs = int(num_envs)
        self.frame_skip = int(frame_skip)
        self.reward_scheme = reward_scheme
        n = self.num_envs
        self.y = np.full(n, C.BIRD_START_Y)
        self.vel = np.zeros(n)
        self.thrust = np.zeros(n, dtype=bool)
        self.flapped = np.zeros(n, dtype=bool)
        self.pipe_x = np.tile(np.asarray(C.PIPE_INITIAL_X), (n, 1))
        self.pipe_gap_top = np.zeros((n, C.N_PIPES), dtype=np.int64)
        self.alive = np.ones(n, dtype=bool)
        self.score = np.zeros(n, dtype=np.int64)
        self.frames = np.zeros(n, dtype=np.int64)
        self.gap_blocks = int(gap_blocks)
        self.invincible = False  # analysis only: birds never die (used to count reachable pipes)
        self._gap_buffer = np.zeros((n, C.GAP_BUFFER * self.gap_blocks), dtype=np.int64)
        self._gap_next = np.zeros(n, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._rows = np.arange(n)

    # ------------------------------------------------------------------ reset
    def reset(self, indices: Sequence[int] | np.ndarray, rngs: Sequence[np.random.Generator]) -> None:
        """Start new episodes in the given sub-envs.

        Args:
            indices: Sub-env indices to reset.
            rngs: One generator per index; the sub-env keeps drawing its gaps from it.
        """
        for i, rng in zip(indices, rngs, strict=True):
            self._rngs[i] = rng
            self._gap_buffer[i] = self._draw_gaps(rng)
            self._gap_next[i] = 0
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size == 0:
            return
        self.y[idx] = C.BIRD_START_Y
        self.vel[idx] = 0.0
        self.thrust[idx] = False
        self.flapped[idx] = True  # PLE starts every episode with a flap
        self.pipe_x[idx] = C.PIPE_INITIAL_X
        for k in range(C.N_PIPES):
            self.pipe_gap_top[idx, k] = self._take_gaps(idx)
        self.alive[idx] = True
        self.score[idx] = 0
        self.frames[idx] = 0

    def _draw_gaps(self, rng: np.random.Generator) -> np.ndarray:
        blocks = [rng.integers(C.PIPE_GAP_TOP_MIN, C.PIPE_GAP_TOP_MAX + 1, size=C.GAP_BUFFER)
                  for _ in range(self.gap_blocks)]
        return np.concatenate(blocks)

    def _take_gaps(self, idx: np.ndarray) -> np.ndarray:
        exhausted = idx[self._gap_next[idx] >= self._gap_buffer.shape[1]]
        for i in exhausted:  # rare: once every GAP_BUFFER pipes per bird
            rng = self._rngs[i]
            assert rng is not None
            self._gap_buffer[i] = self._draw_gaps(rng)
            self._gap_next[i] = 0
        gaps = self._gap_buffer[idx, self._gap_next[idx]]
        self._gap_next[idx] += 1
        return gaps

    # ------------------------------------------------------------------- step
    def step(
        self, flap: np.ndarray, mask: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every live bird by one agent step (``frame_skip`` frames).

        Args:
            flap: Boolean array, ``True`` where the action is 1 (flap).
            mask: Optional boolean array; birds where it is ``False`` are left untouched.

        Returns:
            ``(reward, died, pipes)``: float64 rewards of this step, whether each bird died in
            this step, and the number of pipes passed in this step.
        """
        flap = np.asarray(flap, dtype=bool)
        pipes = np.zeros(self.num_envs, dtype=np.int64)
        frames_survived = np.zeros(self.num_envs, dtype=np.int64)
        was_alive = self.alive.copy() if mask is None else self.alive & mask
        for _ in range(self.frame_skip):
            active = self.alive & was_alive
            if not active.any():
                break
            passed = self._frame(flap, active)
            pipes += passed
            frames_survived += self.alive & was_alive
        died = was_alive & ~self.alive
        if self.reward_scheme == "paper":
            reward = np.where(died, -1.0, 0.1) + pipes
        else:
            reward = 0.1 * frames_survived + pipes + np.where(died, -5.0, 0.0)
        reward = np.where(was_alive, reward, 0.0)
        self.score += pipes
        return reward, died, pipes

    def _frame(self, flap: np.ndarray, active: np.ndarray) -> np.ndarray:
        """Play one PLE frame for the ``active`` birds; returns pipes passed in it."""
        all_active = bool(active.all())
        y, vel, thrust, flapped = self.y, self.vel, self.thrust, self.flapped
        px, gap = self.pipe_x, self.pipe_gap_top

        # 1. input
        do_flap = flap & (y > C.FLAP_MIN_Y) & active
        vel = np.where(do_flap, 0.0, vel)
        flapped = flapped | do_flap

        # 2. collisions, scoring and recycling on the previous frame's positions
        in_window = (px > C.PIPE_HIT_MIN_X) & (px < C.PIPE_HIT_MAX_X)
        yy = y[:, None]
        outside_gap = (yy <= gap) | (yy > gap + C.GAP_SAFE_BOTTOM_OFFSET)
        hit_pipe = (in_window & outside_gap).any(axis=1)
        passed = ((px >= C.SCORE_MIN_X) & (px < C.SCORE_MAX_X)).sum(axis=1)
        dead = hit_pipe | (y >= C.GROUND_DEATH_Y) | (y <= C.CEILING_DEATH_Y)
        if self.invincible:
            dead = np.zeros_like(dead)

        recycle = (px < C.PIPE_RECYCLE_BELOW_X) & active[:, None]
        if recycle.any():
            rows, cols = np.nonzero(recycle)
            order = np.argsort(rows, kind="stable")  # at most one pipe per bird per frame
            rows, cols = rows[order], cols[order]
            px = px.copy()
            px[rows, cols] = C.PIPE_RECYCLE_X
            gap[rows, cols] = self._take_gaps(rows)

        # 3. bird physics (PLE's BirdPlayer.update)
        gravity = (vel < C.MAX_DROP_SPEED) & ~thrust
        vel = vel + np.where(gravity, C.GRAVITY, 0.0)
        do_thrust = flapped & ~thrust
        vel = vel - np.where(do_thrust, C.FLAP_POWER, 0.0)
        new_thrust = do_thrust
        new_flapped = flapped & do_thrust
        new_y = y + vel

        # 4. pipes
        new_px = px - C.PIPE_SPEED

        if all_active:
            self.y, self.vel, self.thrust, self.flapped, self.pipe_x = (
                new_y, vel, new_thrust, new_flapped, new_px)
        else:
            self.y = np.where(active, new_y, self.y)
            self.vel = np.where(active, vel, self.vel)
            self.thrust = np.where(active, new_thrust, self.thrust)
            self.flapped = np.where(active, new_flapped, self.flapped)
            self.pipe_x = np.where(active[:, None], new_px, self.pipe_x)
        self.alive = self.alive & ~(dead & active)
        self.frames += active
        return np.where(active, passed, 0)

    # ----------------------------------------------------------- observation
    def game_state(self) -> np.ndarray:
        """PLE's 8 ``getGameState`` features in pixel units, shape ``(num_envs, 8)``.

        Columns: player y, player velocity, next pipe horizontal distance (pipe centre minus
        bird x), next pipe gap top y, next pipe gap bottom y, then the same three for the pipe
        after it. "Next" pipes are the two nearest pipes whose right edge is still ahead of the
        bird's x (PLE's rule).
        """
        ahead = self.pipe_x + C.PIPE_WIDTH / 2 > C.BIRD_X
        key = np.where(ahead, self.pipe_x, np.inf)
        order = np.argsort(key, axis=1, kind="stable")[:, :2]
        rows = self._rows[:, None]
        nx = self.pipe_x[rows, order]
        top = self.pipe_gap_top[rows, order].astype(np.float64)
        out = np.empty((self.num_envs, N_FEATURES), dtype=np.float64)
        out[:, 0] = self.y
        out[:, 1] = self.vel
        out[:, 2] = nx[:, 0] - C.BIRD_X
        out[:, 3] = top[:, 0]
        out[:, 4] = top[:, 0] + C.PIPE_GAP
        out[:, 5] = nx[:, 1] - C.BIRD_X
        out[:, 6] = top[:, 1]
        out[:, 7] = top[:, 1] + C.PIPE_GAP
        return out


# Raw feature bounds (used for the observation space and the [-1, 1] scaling).
RAW_LOW = np.array([-64.0, -9.0, -60.0, 25.0, 125.0, -60.0, 25.0, 125.0])
RAW_HIGH = np.array([448.0, 10.0, 700.0, 192.0, 292.0, 700.0, 192.0, 292.0])
# Scaling: (raw - centre) / half-range over the range the features take in play.
_SCALE_LOW = np.array([0.0, -9.0, -26.0, 25.0, 125.0, -26.0, 25.0, 125.0])
_SCALE_HIGH = np.array([404.48, 10.0, 571.0, 192.0, 292.0, 571.0, 192.0, 292.0])
OBS_CENTRE = (_SCALE_LOW + _SCALE_HIGH) / 2
OBS_HALF_RANGE = (_SCALE_HIGH - _SCALE_LOW) / 2


def normalize_features(raw: np.ndarray) -> np.ndarray:
    """Scale raw pixel-unit features to about ``[-1, 1]`` (exactly so over the play range)."""
    return (raw - OBS_CENTRE) / OBS_HALF_RANGE


def feature_bounds(normalize: bool) -> tuple[np.ndarray, np.ndarray]:
    """Low/high bounds of the observation space (float32), raw or normalized."""
    if normalize:
        return (normalize_features(RAW_LOW).astype(np.float32),
                normalize_features(RAW_HIGH).astype(np.float32))
    return RAW_LOW.astype(np.float32), RAW_HIGH.astype(np.float32)
