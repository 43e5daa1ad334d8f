"""The batched Flappy Bird engine behind the vector env (``gym.make_vec("FlappyBird-v0")``).

One :class:`FlappyEngine` holds the state of ``num_envs`` birds as NumPy arrays and advances all
of them by one agent step in one call. The rules are those of :mod:`es_bench.envs.flappy.rules`
(and :func:`es_bench.envs.flappy.physics.bird_frame` for the bird's motion), which the scalar
env applies frame by frame in pure Python (:mod:`es_bench.envs.flappy.scalar_engine`);
``tests/envs/test_flappy_vector.py`` checks that the two agree bit for bit.

An agent step repeats its action for ``frame_skip`` frames (as PLE's ``frame_skip`` does, so a
flap action flaps on every frame) and stops early when the bird dies. The engine computes a
whole step at once from look-up tables built from those rules
(:mod:`es_bench.envs.flappy.tables`): bird y, pipe positions and the bird's motion state are
small integers, and the death checks of all frames of a step are bit masks.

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
from es_bench.envs.flappy import tables as T
from es_bench.envs.flappy.features import N_FEATURES, normalize_features
from es_bench.envs.flappy.physics import state_code
from es_bench.envs.flappy.rules import BIRD_START, draw_gaps

DEFAULT_GAP_BLOCKS = 4  # blocks drawn per refill: a quarter of the random-draw calls


class FlappyEngine:
    """State and rules of ``num_envs`` independent Flappy Bird games.

    Attributes:
        alive: Whether each bird is alive.
        score: Pipes passed in the current episode.
        frames: Frames played in the current episode.
        invincible: Analysis only: birds never die (used to count the pipes of an episode).

    The bird and pipe state is stored as integer codes (see :mod:`.tables`); the properties
    :attr:`y`, :attr:`vel`, :attr:`thrust`, :attr:`flapped` and :attr:`pipe_x` give it in
    PLE's units.
    """

    def __init__(
        self,
        num_envs: int,
        frame_skip: int = C.FRAME_SKIP,
        reward_scheme: str = "paper",
        gap_blocks: int = DEFAULT_GAP_BLOCKS,
    ):
        """Create the engine (call :meth:`reset` before stepping).

        Args:
            num_envs: Number of birds simulated together.
            frame_skip: PLE frames per agent step (the action repeats on each), at most
                :data:`~es_bench.envs.flappy.tables.MAX_VECTOR_FRAME_SKIP`.
            reward_scheme: ``"paper"`` (+0.1 per step survived, +1 per pipe, -1 on death) or
                ``"original"`` (+0.1 per frame survived, +1 per pipe, -5 on death).
            gap_blocks: Blocks of ``GAP_BUFFER`` gaps drawn at a time. The gap sequence a seed
                gives does not depend on it (blocks are always drawn one after another, and a
                new episode that finds fewer than 3 gaps left in its block skips to the next
                block, as the scalar engine does).
        """
        self.num_envs = n = int(num_envs)
        self.frame_skip = int(frame_skip)
        self.reward_scheme = reward_scheme
        self._t = T.step_tables(self.frame_skip)
        self._reward = T.reward_table(self.frame_skip, reward_scheme)
        self._scored = 1 << self.frame_skip  # reward index offset of a step that scored a pipe
        # whether the rules' step reward is "reward without the pipe, plus 1", bit for bit
        # (the paper scheme): then the reward needs one look-up fewer
        self._pipe_adds = bool(np.array_equal(self._reward[self._scored:],
                                              self._reward[: self._scored] + 1.0))
        self._yb = np.full(n, T.START_Y, dtype=np.int64)
        self._start_code = _START_CODE
        self._code = np.full(n, self._start_code, dtype=np.intp)
        self._xb = np.tile(np.asarray(T.INITIAL_CODES, dtype=np.int64), (n, 1))
        self.pipe_gap_top = np.zeros((n, C.N_PIPES), dtype=np.int64)
        self.alive = np.ones(n, dtype=bool)
        self.score = np.zeros(n, dtype=np.int64)
        self.frames = np.zeros(n, dtype=np.int64)
        self.invincible = False
        self.gap_blocks = int(gap_blocks)
        self._gap_buffer = np.zeros((n, C.GAP_BUFFER * self.gap_blocks), dtype=np.int16)
        self._gap_next = np.zeros(n, dtype=np.int64)
        # where a new episode takes its 3 gaps from, for every value of _gap_next: there, or at
        # the next block when fewer than 3 are left in this one (the scalar engine's rule)
        width = self._gap_buffer.shape[1]
        pos = np.arange(width + 1)
        block_end = (pos // C.GAP_BUFFER + 1) * C.GAP_BUFFER
        self._start_gap_pos = np.where(pos + C.N_PIPES > block_end, block_end, pos)
        self._initial_codes = np.asarray(T.INITIAL_CODES, dtype=np.int64)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._rows3 = np.arange(n) * C.N_PIPES
        self._next_pipe = np.zeros(n, dtype=np.intp)  # index of the next pipe (cyclic order)
        self._after_next = (np.arange(C.N_PIPES) + 1) % C.N_PIPES
        self._before = (np.arange(C.N_PIPES) - 1) % C.N_PIPES
        self._pipe_cols = np.arange(C.N_PIPES)[None, :]

    # ------------------------------------------------------------- state views
    @property
    def y(self) -> np.ndarray:
        """Bird centre y (pixels, down is positive), float64 ``(num_envs,)``."""
        return (self._yb - T.Y_BIAS).astype(np.float64)

    @property
    def vel(self) -> np.ndarray:
        """Bird vertical velocity (pixels per frame), float64 ``(num_envs,)``."""
        return _VEL_OF_CODE[self._code]

    @property
    def thrust(self) -> np.ndarray:
        """Whether a thrust was applied on the previous frame (PLE's ``thrust_time > 0``)."""
        return (self._code >> 1) & 1 == 1

    @property
    def flapped(self) -> np.ndarray:
        """Whether a flap is armed (PLE's ``flapped``)."""
        return self._code & 1 == 1

    @property
    def pipe_x(self) -> np.ndarray:
        """Pipe centre x, float64 ``(num_envs, 3)``: the exact values PLE's arithmetic gives."""
        return T.pipe_positions()[self._xb]

    def set_bird_state(self, y: np.ndarray, vel: np.ndarray, thrust: np.ndarray,
                       flapped: np.ndarray) -> None:
        """Set every bird's motion state (used by the planner); ``y`` must be integers."""
        self._yb = np.rint(np.asarray(y, dtype=np.float64)).astype(np.int64) + T.Y_BIAS
        self._code = state_code(np.asarray(vel, dtype=np.float64), np.asarray(thrust, bool),
                                np.asarray(flapped, bool))

    def copy_pipes(self, src: FlappyEngine, src_row: int | slice, dst_rows: int | slice) -> None:
        """Copy the pipes, gap sequence and episode counters of ``src`` rows (used by the planner)."""
        self._xb[dst_rows] = src._xb[src_row]
        self.pipe_gap_top[dst_rows] = src.pipe_gap_top[src_row]
        self._gap_buffer[dst_rows] = src._gap_buffer[src_row]
        self._gap_next[dst_rows] = src._gap_next[src_row]
        self._next_pipe[dst_rows] = src._next_pipe[src_row]
        self.score[dst_rows] = src.score[src_row]
        self.frames[dst_rows] = src.frames[src_row]

    # ------------------------------------------------------------------ reset
    def reset(
        self, indices: Sequence[int] | np.ndarray, rngs: Sequence[np.random.Generator] | None = None
    ) -> None:
        """Start new episodes in the given sub-envs.

        A sub-env given a new generator (a new seed) starts a fresh gap sequence from it; one
        given the generator it already had carries on with its gap sequence, so an autoreset
        costs no random draw until its buffer of gaps is used up.

        Args:
            indices: Sub-env indices to reset.
            rngs: One generator per index; the sub-env keeps drawing its gaps from it.
                ``None`` keeps each sub-env's current generator (an autoreset).
        """
        if rngs is not None:
            for i, rng in zip(indices, rngs, strict=True):
                if rng is not self._rngs[i]:
                    self._rngs[i] = rng
                    self._refill(int(i))
        idx = np.asarray(indices, dtype=np.intp)
        if idx.size == 0:
            return
        self._yb[idx] = T.START_Y
        self._code[idx] = self._start_code  # velocity 0, a flap armed: PLE starts with a flap
        self._xb[idx] = self._initial_codes
        self._next_pipe[idx] = 0
        self.pipe_gap_top[idx] = self._take_start_gaps(idx)
        self.alive[idx] = True
        self.score[idx] = 0
        self.frames[idx] = 0

    def _refill(self, i: int) -> None:
        rng = self._rngs[i]
        assert rng is not None
        # one draw of k blocks gives the same numbers as k draws of one block
        self._gap_buffer[i] = draw_gaps(rng, self._gap_buffer.shape[1])
        self._gap_next[i] = 0

    def _take_start_gaps(self, idx: np.ndarray) -> np.ndarray:
        """The 3 gaps of a new episode; a block with fewer than 3 left is skipped."""
        pos = self._start_gap_pos[self._gap_next[idx]]
        last = self._gap_buffer.shape[1] - C.N_PIPES  # the last start with 3 gaps in the buffer
        if pos.max() > last:  # rare: once every gap_blocks * GAP_BUFFER gaps per bird
            short = pos > last
            for i in idx[short]:
                self._refill(int(i))
            pos[short] = 0
        gaps = self._gap_buffer[idx[:, None], pos[:, None] + self._pipe_cols]
        self._gap_next[idx] = pos + C.N_PIPES
        return gaps

    def _take_gaps(self, idx: np.ndarray) -> np.ndarray:
        pos = self._gap_next[idx]
        if pos.max() >= self._gap_buffer.shape[1]:  # rare: a bird used up its buffer of gaps
            for i in idx[pos >= self._gap_buffer.shape[1]]:
                self._refill(int(i))
            pos = self._gap_next[idx]
        self._gap_next[idx] = pos + 1
        return self._gap_buffer[idx, pos]

    # ------------------------------------------------------------------- step
    def step(
        self, flap: np.ndarray, mask: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance every live bird by one agent step (``frame_skip`` frames).

        Only the next pipe can be in the collision or scoring window during one step (pipes
        are 144 px apart), so a bird's death frame is the lowest set bit of
        ``(gap[case, y - gap_top] & window[pipe]) | bounds[case, y]`` (see :mod:`.tables`); a
        bird that dies stops after its death frame, as PLE stops playing frames after a death.

        Args:
            flap: Boolean array, ``True`` where the action is 1 (flap).
            mask: Optional boolean array; birds where it is ``False`` are left untouched.

        Returns:
            ``(reward, died, passed)``: float64 rewards of this step (0 for birds that did not
            play), whether each bird died in this step, and whether it passed a pipe.
        """
        t = self._t
        live = self.alive if mask is None else self.alive & mask
        partial = not live.all()
        case = self._code * 2 + flap
        n1 = self._rows3 + self._next_pipe
        x_next = self._xb.ravel()[n1]
        if self.invincible:
            dead = np.zeros(self.num_envs, dtype=t.played.dtype)
        else:
            at_y = case * T.ROW + self._yb
            at_gap = at_y - self.pipe_gap_top.ravel()[n1]
            dead = (t.gap[at_gap] & t.window[x_next]) | t.bounds[at_y]
        played = t.played[dead]
        died = dead != 0
        passed = t.score_frame[x_next] < played
        if self._pipe_adds:  # rules.step_reward, tabulated
            reward = self._reward[dead] + passed
        else:
            reward = self._reward[dead + passed * self._scored]
        if partial:
            played = np.where(live, played, 0)
            died &= live
            passed &= live
            reward = np.where(live, reward, 0.0)
        after = case * (self.frame_skip + 1) + played
        self._yb += t.dy[after]
        self._code = t.code[after]
        self._move_pipes(played, n1)
        self.alive = self.alive & ~died if partial else ~died
        self.frames += played
        self.score += passed
        return reward, died, passed

    def _move_pipes(self, played: np.ndarray, next_flat: np.ndarray) -> None:
        """Move pipes by the frames played, recycling the one that left the screen (PLE order).

        Pipes keep their cyclic order, so the only pipe that can leave the screen is the one
        behind the next pipe. It leaves on the first checked frame that sees ``x < -52``; a pipe
        that moved ``p`` frames was checked last one frame earlier, at its code plus 10, and a
        pipe that did not move has ``x >= -56`` (so no test of ``played > 0`` is needed).
        """
        xb = self._xb
        xb -= (T.CODE_STEP * played)[:, None]
        flat = xb.ravel()
        prev_flat = self._rows3 + self._before[self._next_pipe]
        recycle = flat[prev_flat] < T.RECYCLE_BELOW_CODE - T.CODE_STEP
        if recycle.any():
            rows = np.flatnonzero(recycle)
            at = prev_flat[rows]
            # its code at the start of the step was flat[at] + CODE_STEP * played; it is recycled at
            # frame first = max((start - RECYCLE_BELOW_CODE) // CODE_STEP + 1, 0) and then moves
            # played - first frames, which is min((RECYCLE_BELOW_CODE - 1 - flat[at]) // CODE_STEP,
            # played) (the same integers, in fewer NumPy calls)
            moved = np.minimum((T.RECYCLE_BELOW_CODE - 1 - flat[at]) // T.CODE_STEP, played[rows])
            flat[at] = T.RECYCLE_CODE - T.CODE_STEP * moved
            self.pipe_gap_top.ravel()[at] = self._take_gaps(rows)
        # the next pipe is the first, in cyclic order, whose right edge is ahead of the bird
        passed = flat[next_flat] <= T.PASSED_MAX_CODE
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
        raw features): every feature is a function of one stored integer (bird y, state code,
        pipe code, gap top), so its float32 values come from look-up tables computed with
        that same formula.
        """
        lut = _feature_tables(normalize)
        n1 = self._rows3 + self._next_pipe
        n2 = self._rows3 + self._after_next[self._next_pipe]
        xb = self._xb.ravel()
        gap = self.pipe_gap_top.ravel()
        out = np.empty((self.num_envs, N_FEATURES), dtype=np.float32)
        out[:, 0] = lut.y[self._yb]
        out[:, 1] = lut.vel[self._code]
        out[:, 2] = lut.dist[xb[n1]]
        out[:, 3:5] = lut.gap[gap[n1]]
        out[:, 5] = lut.dist[xb[n2]]
        out[:, 6:8] = lut.gap[gap[n2]]
        return out

    def observe_new_episodes(self, obs: np.ndarray, idx: np.ndarray, normalize: bool) -> None:
        """Write the observations of the sub-envs ``idx``, just :meth:`reset`, into rows of ``obs``.

        The same values :meth:`observation` gives them, with fewer NumPy calls: a new episode's
        bird and first two pipes are at their start, only the gaps differ.
        """
        lut = _feature_tables(normalize)
        gaps = self.pipe_gap_top[idx]
        rows = np.empty((len(idx), N_FEATURES), dtype=np.float32)
        rows[:] = lut.start
        rows[:, 3:5] = lut.gap[gaps[:, 0]]
        rows[:, 6:8] = lut.gap[gaps[:, 1]]
        obs[idx] = rows


_VEL_OF_CODE = T.vel_of_code()
_START_CODE = int(state_code(*(np.array([v]) for v in BIRD_START[1:]))[0])  # a new bird's state code


@dataclass(frozen=True)
class _FeatureTables:
    y: np.ndarray  # stored bird y -> feature 0
    vel: np.ndarray  # state code -> feature 1
    dist: np.ndarray  # pipe code -> features 2 and 5
    top: np.ndarray  # gap top -> features 3 and 6
    bottom: np.ndarray  # gap top -> features 4 and 7
    gap: np.ndarray  # gap top -> features (3, 4) and (6, 7), shape (n, 2)
    start: np.ndarray  # features 0, 1, 2 and 5 of a new episode (the others are 0)


@lru_cache(maxsize=2)
def _feature_tables(normalize: bool) -> _FeatureTables:
    """float32 feature values of every stored integer (see ``FlappyEngine.observation``)."""
    size = max(T.ROW, T.X_CODES)
    raw = np.zeros((size, N_FEATURES))
    raw[: T.ROW, 0] = np.arange(T.ROW) - T.Y_BIAS
    raw[: T.N_CODES, 1] = _VEL_OF_CODE
    raw[: T.X_CODES, 2] = T.pipe_positions() - C.BIRD_X
    raw[: T.X_CODES, 5] = raw[: T.X_CODES, 2]
    tops = np.arange(C.PIPE_GAP_TOP_MAX + 1, dtype=np.float64)
    raw[: tops.size, 3] = raw[: tops.size, 6] = tops
    raw[: tops.size, 4] = raw[: tops.size, 7] = tops + C.PIPE_GAP
    table = (normalize_features(raw) if normalize else raw).astype(np.float32)
    dist = table[: T.X_CODES, 2].copy()
    start = np.zeros(N_FEATURES, dtype=np.float32)
    start[0] = table[T.START_Y, 0]
    start[1] = table[_START_CODE, 1]
    start[2], start[5] = dist[T.INITIAL_CODES[0]], dist[T.INITIAL_CODES[1]]
    return _FeatureTables(y=table[: T.ROW, 0].copy(), vel=table[: T.N_CODES, 1].copy(),
                          dist=dist, top=table[: tops.size, 3].copy(),
                          bottom=table[: tops.size, 4].copy(),
                          gap=np.ascontiguousarray(table[: tops.size, 3:5]), start=start)
