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

At 64 birds a step costs the number of NumPy calls it makes, not the arithmetic, so the state
is laid out to need few calls: every integer of a bird is one row of one ``int64`` array (a new
episode is one row write), the pipes are kept ordered from the next pipe on (the next pipe is a
fixed column, not an index to look up), and the observation is one gather from one table.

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

# Columns of FlappyEngine._state (one row per bird). The pipes are ranked from the bird: rank 0
# is the next pipe (the first, in PLE's cyclic order, still ahead of the bird), rank 1 the one
# after it, rank 2 the one behind (the only one that can leave the screen).
_Y = 0  # bird y + Y_BIAS
_CODE = 1  # the bird's motion state code (physics.state_code)
_X = 2  # pipe codes of ranks 0, 1, 2 (3 columns)
_GAP = 5  # gap tops of ranks 0, 1, 2 (3 columns)
_SCORE = 8  # pipes passed in the episode
_FRAMES = 9  # frames played in the episode
_NEXT = 10  # PLE's index (0-2) of the next pipe
_COLUMNS = 11
_PIPES = slice(_X, _GAP + C.N_PIPES)  # the x and gap columns, rotated together
# the pipe columns after the next pipe is passed: ranks 1, 2, 0 become ranks 0, 1, 2
_ROTATED = np.array([1, 2, 0, 4, 5, 3])
_AFTER = (np.arange(C.N_PIPES) + 1) % C.N_PIPES  # PLE's index of the pipe after each pipe
_PIPE_COLS = np.arange(C.N_PIPES)
# the state column each observation feature is looked up from
_FEATURE_SOURCE = np.array([_Y, _CODE, _X, _GAP, _GAP, _X + 1, _GAP + 1, _GAP + 1])


def _int0(value: int) -> np.ndarray:
    """``value`` as a 0-d int64 array, the integer operand of the engine's array arithmetic.

    NumPy 2 adds about half a microsecond to every ufunc call with a Python ``int`` operand
    (it checks which dtype the "weak" scalar fits); a 0-d int64 array gives the same int64
    result without that check. At 64 birds the step's dozens of such calls add up.
    """
    return np.array(value, dtype=np.int64)


_ONE = _int0(1)
_TWO = _int0(2)
_N_PIPES = _int0(C.N_PIPES)
_ROW = _int0(T.ROW)
_CODE_STEP = _int0(T.CODE_STEP)
_RECYCLE_CHECK = _int0(T.RECYCLE_BELOW_CODE - T.CODE_STEP)  # see FlappyEngine._move_pipes
_PASSED_MAX = _int0(T.PASSED_MAX_CODE)


class FlappyEngine:
    """State and rules of ``num_envs`` independent Flappy Bird games.

    Attributes:
        alive: Whether each bird is alive.
        invincible: Analysis only: birds never die (used to count the pipes of an episode).

    The bird and pipe state is stored as integer codes (see :mod:`.tables`), one row of
    ``_state`` per bird (see the column constants above); the properties :attr:`score`,
    :attr:`frames`, :attr:`y`, :attr:`vel`, :attr:`thrust`, :attr:`flapped`, :attr:`pipe_x`
    and :attr:`pipe_gap_top` give it in PLE's units and PLE's pipe order.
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
        self._after_stride = _int0(self.frame_skip + 1)  # see tables.StepTables.dy
        self._init_state(n)
        self._init_gaps(n, int(gap_blocks))
        self.alive = np.ones(n, dtype=bool)
        self.invincible = False

    def _init_state(self, n: int) -> None:
        """The state array of ``n`` new birds and the views the step works on."""
        self._start_row = np.zeros(_COLUMNS, dtype=np.int64)  # a new episode, gaps aside
        self._start_row[[_Y, _CODE]] = T.START_Y, _START_CODE  # velocity 0, a flap armed (PLE)
        self._start_row[_X:_X + C.N_PIPES] = T.INITIAL_CODES  # next pipe: PLE's pipe 0
        self._state = np.tile(self._start_row, (n, 1))
        s = self._state
        # views, written in place (the arrays are never replaced)
        self._yb, self._code = s[:, _Y], s[:, _CODE]
        self._x, self._x_next, self._x_behind = s[:, _X:_X + C.N_PIPES], s[:, _X], s[:, _X + 2]
        self._pipe_x_columns = (self._x_next, s[:, _X + 1], self._x_behind)
        self._gaps, self._gap_next, self._gap_behind = s[:, _GAP:_GAP + C.N_PIPES], s[:, _GAP], s[:, _GAP + 2]
        self._pipes = s[:, _PIPES]
        self._score, self._frames, self._next_slot = s[:, _SCORE], s[:, _FRAMES], s[:, _NEXT]
        # the observation is lut.values[flat state[_obs_index] + _obs_offset] (see observation)
        self._flat_state = s.ravel()
        self._obs_index = np.arange(n)[:, None] * _COLUMNS + _FEATURE_SOURCE
        self._obs_offset = np.tile(_FEATURE_OFFSETS, (n, 1))  # full shape: no broadcasting

    def _init_gaps(self, n: int, gap_blocks: int) -> None:
        """Every bird's buffer of gaps (filled from its generator at its first reset)."""
        self.gap_blocks = gap_blocks
        width = C.GAP_BUFFER * gap_blocks
        self._gap_buffer = np.zeros((n, width), dtype=np.int16)
        self._gap_flat = self._gap_buffer.ravel()  # a view: _refill writes rows in place
        # _gap_triples[p]: the 3 gaps from _gap_flat[p] on (a view, one gather for a new episode)
        self._gap_triples = np.lib.stride_tricks.sliding_window_view(self._gap_flat, C.N_PIPES)
        self._gap_row_start = np.arange(n) * width  # where each bird's buffer starts in _gap_flat
        self._gap_width = _int0(width)
        self._gap_pos = np.zeros(n, dtype=np.int64)  # each bird's next gap in its buffer
        # where a new episode takes its 3 gaps from, for every value of _gap_pos: there, or at
        # the next block when fewer than 3 are left in this one (the scalar engine's rule)
        pos = np.arange(width + 1)
        block_end = (pos // C.GAP_BUFFER + 1) * C.GAP_BUFFER
        self._start_gap_pos = np.where(pos + C.N_PIPES > block_end, block_end, pos)
        self._last_start = _int0(width - C.N_PIPES)  # the last start with 3 gaps in the buffer
        self._rngs: list[np.random.Generator | None] = [None] * n

    # ------------------------------------------------------------- state views
    @property
    def score(self) -> np.ndarray:
        """Pipes passed in the current episode, int64 ``(num_envs,)`` (a view of the state)."""
        return self._score

    @property
    def frames(self) -> np.ndarray:
        """Frames played in the current episode, int64 ``(num_envs,)`` (a view of the state)."""
        return self._frames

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
        """Pipe centre x, float64 ``(num_envs, 3)`` in PLE's pipe order (the exact floats PLE gives)."""
        return T.pipe_positions()[self._in_pipe_order(self._x)]

    @property
    def pipe_gap_top(self) -> np.ndarray:
        """Pipe gap top y, int64 ``(num_envs, 3)`` in PLE's pipe order (a copy)."""
        return self._in_pipe_order(self._gaps)

    def _in_pipe_order(self, ranked: np.ndarray) -> np.ndarray:
        """Columns of the pipe ranks (next pipe first) put back in PLE's pipe order."""
        rank_of_pipe = (_PIPE_COLS[None, :] - self._next_slot[:, None]) % C.N_PIPES
        return np.take_along_axis(ranked, rank_of_pipe, axis=1)

    def set_bird_state(self, y: np.ndarray, vel: np.ndarray, thrust: np.ndarray,
                       flapped: np.ndarray) -> None:
        """Set every bird's motion state (used by the planner); ``y`` must be integers."""
        self._yb[:] = np.rint(np.asarray(y, dtype=np.float64)).astype(np.int64) + T.Y_BIAS
        self._code[:] = state_code(np.asarray(vel, dtype=np.float64), np.asarray(thrust, bool),
                                   np.asarray(flapped, bool))

    def copy_pipes(self, src: FlappyEngine, src_row: int | slice, dst_rows: int | slice) -> None:
        """Copy the pipes, gap sequence and episode counters of ``src`` rows (used by the planner)."""
        self._state[dst_rows, _X:] = src._state[src_row, _X:]  # pipes, score, frames, next pipe
        self._gap_buffer[dst_rows] = src._gap_buffer[src_row]
        self._gap_pos[dst_rows] = src._gap_pos[src_row]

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
        gaps = self._take_start_gaps(idx)
        self._state[idx] = self._start_row  # bird, pipe x, counters, next pipe: one write
        self._gaps[idx] = gaps
        self.alive[idx] = True

    def _refill(self, i: int) -> None:
        rng = self._rngs[i]
        assert rng is not None
        # one draw of k blocks gives the same numbers as k draws of one block
        self._gap_buffer[i] = draw_gaps(rng, self._gap_buffer.shape[1])
        self._gap_pos[i] = 0

    def _take_start_gaps(self, idx: np.ndarray) -> np.ndarray:
        """The 3 gaps of a new episode; a block with fewer than 3 left is skipped."""
        pos = self._start_gap_pos[self._gap_pos[idx]]
        if np.count_nonzero(pos > self._last_start):  # rare: once every gap_blocks * GAP_BUFFER gaps
            short = pos > self._last_start
            for i in idx[short]:
                self._refill(int(i))
            pos[short] = 0
        self._gap_pos[idx] = pos + _N_PIPES
        return self._gap_triples[self._gap_row_start[idx] + pos]

    def _take_gaps(self, idx: np.ndarray) -> np.ndarray:
        """The next gap of each bird ``idx`` (a recycled pipe's), refilling used-up buffers."""
        pos = self._gap_pos[idx]
        if np.count_nonzero(pos >= self._gap_width):  # rare: a bird used up its buffer of gaps
            for i in idx[pos >= self._gap_width]:
                self._refill(int(i))
            pos = self._gap_pos[idx]
        self._gap_pos[idx] = pos + _ONE
        return self._gap_flat[self._gap_row_start[idx] + pos]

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
        partial = np.count_nonzero(live) < self.num_envs
        case = self._code * _TWO + flap
        x_next = self._x_next
        if self.invincible:
            dead = np.zeros(self.num_envs, dtype=t.played.dtype)
        else:
            at_y = case * _ROW + self._yb
            dead = (t.gap[at_y - self._gap_next] & t.window[x_next]) | t.bounds[at_y]
        played = t.played[dead]
        died = dead.astype(bool)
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
        after = case * self._after_stride + played
        self._yb += t.dy[after]
        self._code[:] = t.code[after]
        self._move_pipes(played)
        self.alive = self.alive & ~died if partial else ~died
        self._frames += played
        self._score += passed
        return reward, died, passed

    def _move_pipes(self, played: np.ndarray) -> None:
        """Move pipes by the frames played, recycling the one that left the screen (PLE order).

        Pipes keep their cyclic order, so the only pipe that can leave the screen is the one
        behind the next pipe. It leaves on the first checked frame that sees ``x < -52``; a pipe
        that moved ``p`` frames was checked last one frame earlier, at its code plus 10, and a
        pipe that did not move has ``x >= -56`` (so no test of ``played > 0`` is needed).
        """
        shift = _CODE_STEP * played
        for x in self._pipe_x_columns:  # cheaper than one broadcast over the (n, 3) view
            x -= shift
        recycled = (self._x_behind < _RECYCLE_CHECK).nonzero()[0]
        if len(recycled):  # some bird's pipe on nearly every step
            self._recycle(recycled, played)
        # the next pipe is the first, in cyclic order, whose right edge is ahead of the bird
        passed = (self._x_next <= _PASSED_MAX).nonzero()[0]
        if len(passed):
            self._rank_pipes_after_passing(passed)

    def _recycle(self, rows: np.ndarray, played: np.ndarray) -> None:
        """Move the pipe behind the bird in ``rows`` back to the right, with a new gap.

        Its code at the start of the step was ``x + CODE_STEP * played``; it is recycled at
        frame ``max((start - RECYCLE_BELOW_CODE) // CODE_STEP + 1, 0)`` and then moves the rest
        of the step, ``min((RECYCLE_BELOW_CODE - 1 - x) // CODE_STEP, played)`` frames (the same
        integers, in fewer NumPy calls; the first term is tabulated, see _FRAMES_AFTER_RECYCLING).
        """
        frames_after = _FRAMES_AFTER_RECYCLING[self._x_behind[rows] + _FRAMES_AFTER_RECYCLING_SHIFT]
        moved = np.minimum(frames_after, played[rows])
        self._x_behind[rows] = _RECYCLED_CODE[moved]
        self._gap_behind[rows] = self._take_gaps(rows)

    def _rank_pipes_after_passing(self, rows: np.ndarray) -> None:
        """The birds ``rows`` passed their next pipe: it goes to rank 2, the others move up."""
        self._pipes[rows] = self._pipes[rows][:, _ROTATED]
        self._next_slot[rows] = _AFTER[self._next_slot[rows]]

    # ----------------------------------------------------------- observation
    def game_state(self) -> np.ndarray:
        """PLE's 8 ``getGameState`` features in pixel units, shape ``(num_envs, 8)``.

        Columns: player y, player velocity, next pipe horizontal distance (pipe centre minus
        bird x), next pipe gap top y, next pipe gap bottom y, then the same three for the pipe
        after it. "Next" pipes are the two nearest pipes whose right edge is still ahead of the
        bird's x (PLE's rule): ranks 0 and 1.
        """
        px = T.pipe_positions()
        out = np.empty((self.num_envs, N_FEATURES), dtype=np.float64)
        out[:, 0] = self.y
        out[:, 1] = self.vel
        out[:, 2] = px[self._x_next] - C.BIRD_X
        out[:, 3] = self._gap_next
        out[:, 4] = out[:, 3] + C.PIPE_GAP
        out[:, 5] = px[self._x[:, 1]] - C.BIRD_X
        out[:, 6] = self._gaps[:, 1]
        out[:, 7] = out[:, 6] + C.PIPE_GAP
        return out

    def observation(self, normalize: bool) -> np.ndarray:
        """The observations as a new C-contiguous float32 ``(num_envs, 8)`` array.

        Equal, bit for bit, to ``normalize_features(game_state()).astype(np.float32)`` (or the
        raw features): every feature is a function of one stored integer (bird y, state code,
        pipe code, gap top), so its float32 values come from look-up tables computed with
        that same formula. The tables are laid end to end in one array, so the 8 features of
        every bird are one gather: state integer plus the offset of the feature's table.
        """
        lut = _feature_tables(normalize)
        return lut.values[self._flat_state[self._obs_index] + self._obs_offset]


_VEL_OF_CODE = T.vel_of_code()
_START_CODE = int(state_code(*(np.array([v]) for v in BIRD_START[1:]))[0])  # a new bird's state code
# (RECYCLE_BELOW_CODE - 1 - x) // CODE_STEP at _FRAMES_AFTER_RECYCLING_SHIFT + x (FlappyEngine._recycle;
# a table look-up is cheaper than the floor division). A pipe behind the bird starts a step at a
# code >= RECYCLE_BELOW_CODE - CODE_STEP >= 0 (else it was recycled) and moves at most
# MAX_VECTOR_FRAME_SKIP frames, so x >= -CODE_STEP * MAX_VECTOR_FRAME_SKIP: the shift covers it.
assert T.RECYCLE_BELOW_CODE - T.CODE_STEP >= 0
_FRAMES_AFTER_RECYCLING_SHIFT = _int0(T.CODE_STEP * T.MAX_VECTOR_FRAME_SKIP)
_FRAMES_AFTER_RECYCLING = (T.RECYCLE_BELOW_CODE - 1 - np.arange(-T.CODE_STEP * T.MAX_VECTOR_FRAME_SKIP,
                                                                T.X_CODES)) // T.CODE_STEP
# a recycled pipe's code after it moved 0, 1, ... frames (see FlappyEngine._recycle)
_RECYCLED_CODE = T.RECYCLE_CODE - T.CODE_STEP * np.arange(T.MAX_VECTOR_FRAME_SKIP + 1)

# The feature tables, laid end to end (see _feature_tables): their sizes and where each starts.
_TABLE_SIZES = {"y": T.ROW, "vel": T.N_CODES, "dist": T.X_CODES,
                "top": C.PIPE_GAP_TOP_MAX + 1, "bottom": C.PIPE_GAP_TOP_MAX + 1}
_TABLE_START = {name: sum(list(_TABLE_SIZES.values())[:k]) for k, name in enumerate(_TABLE_SIZES)}
# the table of each feature (in _FEATURE_SOURCE's order)
_FEATURE_OFFSETS = np.array([_TABLE_START[name] for name in
                             ("y", "vel", "dist", "top", "bottom", "dist", "top", "bottom")])


@dataclass(frozen=True)
class _FeatureTables:
    values: np.ndarray  # float32: the tables of _TABLE_SIZES end to end (see _TABLE_START)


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
    columns = {"y": 0, "vel": 1, "dist": 2, "top": 3, "bottom": 4}
    values = np.concatenate([table[: _TABLE_SIZES[name], col] for name, col in columns.items()])
    return _FeatureTables(values=values)
