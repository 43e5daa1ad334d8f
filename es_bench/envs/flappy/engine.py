"""The batched Flappy Bird engine that serves both the scalar and the vector env.

One :class:`FlappyEngine` holds the state of ``num_envs`` birds as NumPy arrays and advances all
of them in one call, frame by frame, with PLE's FlappyBird rules (see
:mod:`es_bench.envs.flappy.constants`). The scalar env is this engine with ``num_envs=1``, so the
scalar and vector envs cannot drift apart.

Per PLE frame, in PLE's order (the bird's motion itself is :func:`es_bench.envs.flappy.physics.bird_frame`):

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
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from es_bench.envs.flappy import constants as C
from es_bench.envs.flappy.physics import state_code, step_table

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
        self._code = state_code(self.vel, np.zeros(n, bool), np.zeros(n, bool))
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
        self._rows3 = self._rows * C.N_PIPES
        self._next_pipe = np.zeros(n, dtype=np.intp)  # index of the next pipe (cyclic order)
        self._after_next = (np.arange(C.N_PIPES) + 1) % C.N_PIPES
        self._before = (np.arange(C.N_PIPES) - 1) % C.N_PIPES
        self._table = step_table(self.frame_skip)
        self._start_code = int(state_code(np.zeros(1), np.zeros(1, bool), np.ones(1, bool))[0])
        self._pipe_cols = np.arange(C.N_PIPES)[None, :]
        self._frame_index = np.arange(self.frame_skip)[None, :]
        self._frame_offsets = C.PIPE_SPEED * self._frame_index

    @property
    def thrust(self) -> np.ndarray:
        """Whether a thrust was applied on the previous frame (PLE's ``thrust_time > 0``)."""
        return (self._code >> 1) & 1 == 1

    @property
    def flapped(self) -> np.ndarray:
        """Whether a flap is armed (PLE's ``flapped``)."""
        return self._code & 1 == 1

    def set_bird_state(self, y: np.ndarray, vel: np.ndarray, thrust: np.ndarray,
                       flapped: np.ndarray) -> None:
        """Set every bird's motion state (used by the planner)."""
        self.y = np.asarray(y, dtype=np.float64).copy()
        self.vel = np.asarray(vel, dtype=np.float64).copy()
        self._code = state_code(self.vel, np.asarray(thrust, bool), np.asarray(flapped, bool))

    # ------------------------------------------------------------------ reset
    def reset(
        self, indices: Sequence[int] | np.ndarray, rngs: Sequence[np.random.Generator] | None = None
    ) -> None:
        """Start new episodes in the given sub-envs.

        A sub-env given a new generator (a new seed) starts a fresh gap sequence from it; one
        given the generator it already had carries on with its gap sequence, so an autoreset
        costs no random draw until the current block of gaps is used up.

        Args:
            indices: Sub-env indices to reset.
            rngs: One generator per index; the sub-env keeps drawing its gaps from it.
                ``None`` keeps each sub-env's current generator (an autoreset).
        """
        for i, rng in zip(indices, rngs or (), strict=rngs is not None):
            if rng is not self._rngs[i]:
                self._rngs[i] = rng
                self._gap_buffer[i] = self._draw_gaps(rng)
                self._gap_next[i] = 0
        idx = np.asarray(indices, dtype=np.int64)
        if idx.size == 0:
            return
        self.y[idx] = C.BIRD_START_Y
        self.vel[idx] = 0.0
        self._code[idx] = self._start_code  # velocity 0, a flap armed: PLE starts with a flap
        self.pipe_x[idx] = C.PIPE_INITIAL_X
        self._next_pipe[idx] = 0
        self.pipe_gap_top[idx] = self._take_start_gaps(idx)
        self.alive[idx] = True
        self.score[idx] = 0
        self.frames[idx] = 0

    def _draw_gaps(self, rng: np.random.Generator) -> np.ndarray:
        blocks = [rng.integers(C.PIPE_GAP_TOP_MIN, C.PIPE_GAP_TOP_MAX + 1, size=C.GAP_BUFFER)
                  for _ in range(self.gap_blocks)]
        return np.concatenate(blocks)

    def _take_start_gaps(self, idx: np.ndarray) -> np.ndarray:
        """The 3 gaps of a new episode; a buffer with fewer than 3 left is refilled first."""
        size = self._gap_buffer.shape[1]
        short = idx[self._gap_next[idx] + C.N_PIPES > size]
        for i in short:  # rare
            rng = self._rngs[i]
            assert rng is not None
            self._gap_buffer[i] = self._draw_gaps(rng)
            self._gap_next[i] = 0
        cols = self._gap_next[idx, None] + self._pipe_cols
        gaps = self._gap_buffer[idx[:, None], cols]
        self._gap_next[idx] += C.N_PIPES
        return gaps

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

        The whole step is computed at once: the bird's motion over the step comes from
        :func:`~es_bench.envs.flappy.physics.step_table`; only the next pipe can be in the
        collision or scoring window during one step (pipes are at least 144 px apart), so the
        checks of all frames are done on ``(num_envs, frame_skip)`` arrays; a bird that dies
        stops at its death frame, exactly as PLE stops playing frames after a death.

        Args:
            flap: Boolean array, ``True`` where the action is 1 (flap).
            mask: Optional boolean array; birds where it is ``False`` are left untouched.

        Returns:
            ``(reward, died, pipes)``: float64 rewards of this step, whether each bird died in
            this step, and the number of pipes passed in this step.
        """
        fs = self.frame_skip
        n = self.num_envs
        live = self.alive if mask is None else self.alive & mask
        case = self._code * 2 + np.asarray(flap, dtype=bool)
        table = self._table
        y0 = self.y
        n1 = self._rows3 + self._next_pipe
        nx0 = self.pipe_x.ravel()[n1]
        gap = self.pipe_gap_top.ravel()[n1]
        span = C.PIPE_SPEED * (fs - 1)  # how far the pipes move between the first and last check

        # Fast screen on whole-step bounds: the lowest and highest y the step's checks see.
        lo = y0 + table.y_min[case]
        hi = y0 + table.y_max[case]
        nx_last = nx0 - span
        touches = (nx0 > C.PIPE_HIT_MIN_X) & (nx_last < C.PIPE_HIT_MAX_X)
        inside = (nx_last > C.PIPE_HIT_MIN_X) & (nx0 < C.PIPE_HIT_MAX_X)  # every check in window
        risky = ((hi >= C.GROUND_DEATH_Y) | (lo <= C.CEILING_DEATH_Y) | (touches & ~inside)
                 | (inside & ((lo <= gap) | (hi > gap + C.GAP_SAFE_BOTTOM_OFFSET))))
        risky &= live
        if self.invincible:
            risky[:] = False
        # a pipe scores on the one check that sees 83 <= x < 87; it exists iff x0 in [83, 87 + span)
        pipes = ((nx0 >= C.SCORE_MIN_X) & (nx0 < C.SCORE_MAX_X + span) & live).astype(np.int64)
        died = np.zeros(n, dtype=bool)
        death_frame = np.full(n, fs - 1)

        if risky.any():  # frame-by-frame checks for the few birds that may die this step
            idx = np.flatnonzero(risky)
            ys = y0[idx, None] + table.dy_start[case[idx]]
            nx = nx0[idx, None] - self._frame_offsets
            g = gap[idx, None]
            dead_f = (((nx > C.PIPE_HIT_MIN_X) & (nx < C.PIPE_HIT_MAX_X)
                       & ((ys <= g) | (ys > g + C.GAP_SAFE_BOTTOM_OFFSET)))
                      | (ys >= C.GROUND_DEATH_Y) | (ys <= C.CEILING_DEATH_Y))
            dies = dead_f.any(axis=1)
            if dies.any():
                d_idx = idx[dies]
                d_frame = dead_f[dies].argmax(axis=1)
                died[d_idx] = True
                death_frame[d_idx] = d_frame
                nxd = nx[dies]
                counted = self._frame_index <= d_frame[:, None]  # frames played, death included
                pipes[d_idx] = ((nxd >= C.SCORE_MIN_X) & (nxd < C.SCORE_MAX_X) & counted).sum(axis=1)
        # bird state after the step, assuming every bird plays all frames ...
        vel0, code0 = self.vel, self._code
        self.y = y0 + table.dy_end[case]
        self.vel = table.vel_end[case]
        self._code = table.code_end[case]
        played = np.full(n, fs)
        # ... then patch the birds that died (stopped at their death frame) or did not play
        odd = np.flatnonzero(died | ~live)
        if odd.size:
            p_odd = np.where(live[odd], death_frame[odd] + 1, 0)
            played[odd] = p_odd
            last = np.maximum(p_odd - 1, 0)
            c_odd = case[odd]
            moved = p_odd > 0
            self.y[odd] = np.where(moved, y0[odd] + table.dy_after[c_odd, last], y0[odd])
            self.vel[odd] = np.where(moved, table.vel_after[c_odd, last], vel0[odd])
            self._code[odd] = np.where(moved, table.code_after[c_odd, last], code0[odd])
        self._move_pipes(played, n1)
        self.alive = self.alive & ~died
        self.frames += played
        self.score += pipes

        if self.reward_scheme == "paper":
            reward = np.where(died, -1.0, 0.1) + pipes
        else:  # +0.1 per frame that ends alive: the frames before the death frame
            survived = np.where(died, death_frame, played)
            reward = 0.1 * survived + pipes + np.where(died, -5.0, 0.0)
        return np.where(live, reward, 0.0), died, pipes

    def _move_pipes(self, played: np.ndarray, next_flat: np.ndarray) -> None:
        """Move pipes by the frames played, recycling the one that left the screen (PLE order).

        Pipes keep their cyclic order, so the only pipe that can leave the screen is the one
        behind the next pipe.
        """
        pf = played.astype(np.float64)
        prev_flat = self._rows3 + self._before[self._next_pipe]
        flat_x = self.pipe_x.ravel()
        x0 = flat_x[prev_flat]
        # recycled at the first played frame f whose check sees x0 - 4f < -52
        recycle = (x0 - C.PIPE_SPEED * (pf - 1) < C.PIPE_RECYCLE_BELOW_X) & (played > 0)
        px = self.pipe_x - C.PIPE_SPEED * pf[:, None]
        if recycle.any():
            rows = np.flatnonzero(recycle)
            xr = x0[rows]
            first = np.where(xr + 52.0 >= 0, np.floor((xr + 52.0) / C.PIPE_SPEED) + 1, 0.0)
            remaining = pf[rows] - first  # frames after (and including) the recycling one
            new_x = np.full(rows.size, C.PIPE_RECYCLE_X)
            for _ in range(int(remaining.max())):  # sequential subtraction, as PLE does
                new_x = np.where(remaining > 0, new_x - C.PIPE_SPEED, new_x)
                remaining = remaining - 1
            px.ravel()[prev_flat[rows]] = new_x
            self.pipe_gap_top.ravel()[prev_flat[rows]] = self._take_gaps(rows)
        self.pipe_x = px
        # the next pipe is the first, in cyclic order, whose right edge is ahead of the bird
        passed = px.ravel()[next_flat] <= C.PIPE_HIT_MIN_X
        self._next_pipe = np.where(passed, self._after_next[self._next_pipe], self._next_pipe)

    # ----------------------------------------------------------- observation
    def game_state(self) -> np.ndarray:
        """PLE's 8 ``getGameState`` features in pixel units, shape ``(num_envs, 8)``.

        Columns: player y, player velocity, next pipe horizontal distance (pipe centre minus
        bird x), next pipe gap top y, next pipe gap bottom y, then the same three for the pipe
        after it. "Next" pipes are the two nearest pipes whose right edge is still ahead of the
        bird's x (PLE's rule); pipes keep their cyclic order, so they are found by index.
        """
        n1 = self._rows3 + self._next_pipe
        n2 = self._rows3 + self._after_next[self._next_pipe]
        px = self.pipe_x.ravel()
        gap = self.pipe_gap_top.ravel()
        out = np.empty((self.num_envs, N_FEATURES), dtype=np.float64)
        out[:, 0] = self.y
        out[:, 1] = self.vel
        out[:, 2] = px[n1] - C.BIRD_X
        out[:, 3] = gap[n1]
        out[:, 4] = out[:, 3] + C.PIPE_GAP
        out[:, 5] = px[n2] - C.BIRD_X
        out[:, 6] = gap[n2]
        out[:, 7] = out[:, 6] + C.PIPE_GAP
        return out

    def observation(self, normalize: bool) -> np.ndarray:
        """The observations as a C-contiguous float32 ``(num_envs, 8)`` array.

        Equal, bit for bit, to ``normalize_features(game_state()).astype(np.float32)`` (or the
        raw features): bird y, velocity and gap heights are integers, so their float32 values
        come from look-up tables computed with that same formula; only the pipe distances are
        computed each time.
        """
        lut = _feature_tables(normalize)
        n1 = self._rows3 + self._next_pipe
        n2 = self._rows3 + self._after_next[self._next_pipe]
        px = self.pipe_x.ravel()
        gap = self.pipe_gap_top.ravel()
        g1, g2 = gap[n1], gap[n2]
        out = np.empty((N_FEATURES, self.num_envs), dtype=np.float32)
        out[0] = lut.y[self.y.astype(np.intp) + _Y_OFFSET]
        out[1] = lut.vel[self.vel.astype(np.intp) - _VEL_MIN]
        d1 = px[n1] - C.BIRD_X
        d2 = px[n2] - C.BIRD_X
        if normalize:
            d1 = (d1 - OBS_CENTRE[2]) / OBS_HALF_RANGE[2]
            d2 = (d2 - OBS_CENTRE[5]) / OBS_HALF_RANGE[5]
        out[2] = d1
        out[3] = lut.top[g1]
        out[4] = lut.bottom[g1]
        out[5] = d2
        out[6] = lut.top[g2]
        out[7] = lut.bottom[g2]
        return np.ascontiguousarray(out.T)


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


_Y_OFFSET = 128  # bird y is an integer in about [-20, 420]
_Y_SIZE = 1024
_VEL_MIN = -8


@dataclass(frozen=True)
class _FeatureTables:
    y: np.ndarray
    vel: np.ndarray
    top: np.ndarray
    bottom: np.ndarray


@lru_cache(maxsize=2)
def _feature_tables(normalize: bool) -> _FeatureTables:
    """float32 feature values of every integer y, velocity and gap top (see ``observation``)."""
    ys = np.arange(_Y_SIZE, dtype=np.float64) - _Y_OFFSET
    vels = np.arange(_VEL_MIN, int(C.MAX_DROP_SPEED) + 1, dtype=np.float64)
    tops = np.arange(C.PIPE_GAP_TOP_MAX + 1, dtype=np.float64)
    raw = np.zeros((N_FEATURES, _Y_SIZE))
    raw[0] = ys
    raw[1, : vels.size] = vels
    raw[3, : tops.size] = tops
    raw[4, : tops.size] = tops + C.PIPE_GAP
    table = normalize_features(raw.T).T if normalize else raw
    table = table.astype(np.float32)
    return _FeatureTables(y=table[0].copy(), vel=table[1, : vels.size].copy(),
                          top=table[3, : tops.size].copy(), bottom=table[4, : tops.size].copy())
