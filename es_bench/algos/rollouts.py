"""The population's rollouts: ``P`` candidates x ``E`` episodes stepped in lockstep.

(Not the periodic evaluation of the trained policy: that is ``es_bench.protocols.evaluation``.)

:class:`LockstepRollouts` gives lane ``c * E + e`` to episode ``e`` of candidate ``c`` and
steps all lanes together, with one batched forward pass per step for the whole population
(see :mod:`es_bench.algos.batched`). The Python work per step is a fixed number of NumPy calls,
whatever ``P`` is. Every generation draws ``E`` episode seeds; episode ``e`` of every candidate
uses seed ``e`` (common random numbers: candidates are compared on the same episodes).

:class:`VecEnvRollouts` runs the same ``P * E`` episodes through a user-supplied SB3
``VecEnv`` with fewer slots, handing each slot the next episode when its current one ends.

Both return a :class:`PopulationResult`: returns and lengths per (candidate, episode), the
number of env steps (sum of episode lengths: steps of idle lanes are reported separately and
never counted as samples) and, when observation normalization is on, per-candidate observation
moments. NaN or infinite returns raise :class:`~es_bench.errors.NonFiniteReturnError` naming the
candidate and episode; when observation statistics are collected, a NaN or infinite observation
raises :class:`NonFiniteObservationError` naming the step, the lane, its candidate and episode
(it would poison the running mean and variance). Float observations are checked once per chunk
of :class:`ObsMoments`, on sums it computes anyway, so the check costs nothing per step.

While they play, both report their progress through an optional :class:`Pulse` (the env steps
played so far, at most every :data:`PULSE_SECONDS`): ``ESAlgo`` passes it on to its callbacks,
so that a generation of many long episodes (Breakout games that run to their step cap) shows
signs of life before it ends.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from es_bench.algos.batched import BatchedForward
from es_bench.algos.lanes import Lanes
from es_bench.errors import EsBenchError, NonFiniteReturnError, bad_value


class NonFiniteObservationError(EsBenchError, FloatingPointError):
    """An observation was NaN or infinite; es_bench refuses to learn from it.

    Attributes:
        step: Step of the episode (0: the reset observation), or -1 when unknown.
        lane: The lane (env) that produced it, or -1 when unknown.
    """

    def __init__(self, message: str, step: int = -1, lane: int = -1) -> None:
        super().__init__(message)
        self.step = step
        self.lane = lane


@dataclass(frozen=True)
class EvalSettings:
    """Picklable evaluation settings shared by every backend.

    Attributes:
        episodes_per_candidate: ``E``, episodes averaged into each candidate's fitness.
        normalize_obs: Apply ``clip((obs - mean) / sqrt(var + eps), -clip_obs, clip_obs)``.
        clip_obs: Clip bound of normalized observations.
        obs_norm_epsilon: ``eps`` above.
        max_episode_steps: Cap on episode length (truncation), ``None`` for none.
        collect_obs_stats: Return observation moments (for the running statistics).
    """

    episodes_per_candidate: int = 1
    normalize_obs: bool = False
    clip_obs: float = 10.0
    obs_norm_epsilon: float = 1e-8
    max_episode_steps: int | None = None
    collect_obs_stats: bool = False


@dataclass(frozen=True)
class EvalTask:
    """What one generation's evaluation needs besides the candidate parameters.

    Attributes:
        episode_seeds: ``E`` integer env seeds (episode ``e`` of every candidate uses ``[e]``).
        obs_mean: Mean used for observation normalization (``None`` when off).
        obs_var: Variance used for observation normalization (``None`` when off).
    """

    episode_seeds: np.ndarray
    obs_mean: np.ndarray | None = None
    obs_var: np.ndarray | None = None


@dataclass
class PopulationResult:
    """Outcome of evaluating a population (or a worker's slice of it).

    Attributes:
        returns: ``(P, E)`` float64 undiscounted episode returns.
        lengths: ``(P, E)`` int64 episode lengths (env steps).
        obs_sum: ``(P, *obs_shape)`` float64 sum of the observations each candidate's policy saw,
            or ``None``.
        obs_sumsq: Same for squared observations, or ``None``.
        idle_steps: Steps taken by lanes whose episode had ended (wasted, not samples).
        cpu_seconds: CPU time the evaluation took, summed over workers.
        critical_cpu_seconds: The largest CPU time of one worker (the parallel critical path).
    """

    returns: np.ndarray
    lengths: np.ndarray
    obs_sum: np.ndarray | None = None
    obs_sumsq: np.ndarray | None = None
    idle_steps: int = 0
    cpu_seconds: float = 0.0
    critical_cpu_seconds: float = 0.0

    @property
    def env_steps(self) -> int:
        """Number of env steps of the episodes (the samples ES used)."""
        return int(self.lengths.sum())

    @property
    def fitness(self) -> np.ndarray:
        """Mean return over each candidate's episodes, shape ``(P,)``."""
        return self.returns.mean(axis=1)

    def obs_moments(self) -> tuple[np.ndarray, np.ndarray, float] | None:
        """Return ``(mean, var, count)`` of all observations, or ``None``."""
        if self.obs_sum is None or self.obs_sumsq is None:
            return None
        count = float(self.lengths.sum())
        if count == 0:
            return None
        total = np.sum(self.obs_sum, axis=0)
        total_sq = np.sum(self.obs_sumsq, axis=0)
        mean = total / count
        var = np.maximum(total_sq / count - mean * mean, 0.0)
        return mean, var, count

    @staticmethod
    def concatenate(parts: list[PopulationResult]) -> PopulationResult:
        """Join worker slices (in candidate order) into one result."""
        has_obs = all(p.obs_sum is not None for p in parts)
        return PopulationResult(
            returns=np.concatenate([p.returns for p in parts], axis=0),
            lengths=np.concatenate([p.lengths for p in parts], axis=0),
            obs_sum=np.concatenate([p.obs_sum for p in parts], axis=0) if has_obs else None,
            obs_sumsq=np.concatenate([p.obs_sumsq for p in parts], axis=0) if has_obs else None,
            idle_steps=sum(p.idle_steps for p in parts),
            cpu_seconds=sum(p.cpu_seconds for p in parts),
            critical_cpu_seconds=max((p.critical_cpu_seconds for p in parts), default=0.0),
        )


class ActionHead:
    """Turn network outputs into env actions: argmax (Discrete) or clipped mean (Box)."""

    def __init__(self, action_space: spaces.Space) -> None:
        self.discrete = isinstance(action_space, spaces.Discrete)
        if self.discrete:
            self.start = int(action_space.start)
        else:
            self.shape = tuple(action_space.shape)
            self.low = action_space.low.astype(np.float32)
            self.high = action_space.high.astype(np.float32)
        self._buf: np.ndarray | None = None

    def __call__(self, out: np.ndarray) -> np.ndarray:
        """Map ``(N, A)`` outputs to ``N`` actions (a fresh array for Discrete, a reused buffer for Box)."""
        if self.discrete:
            a = np.argmax(out, axis=-1)
            return a + self.start if self.start else a
        x = out.reshape(out.shape[0], *self.shape)
        if self._buf is None or self._buf.shape != x.shape:
            self._buf = np.empty(x.shape, dtype=np.float32)
        # == np.clip(x, low, high), without np.clip's Python-level overhead
        np.minimum(x, self.high, out=self._buf)
        return np.maximum(self._buf, self.low, out=self._buf)


class ObsNormalizer:
    """``clip((obs - mean) / sqrt(var + eps), -clip, clip)`` as SB3's VecNormalize, then float32."""

    def __init__(self, mean: np.ndarray, var: np.ndarray, eps: float, clip: float) -> None:
        self.mean = np.asarray(mean, dtype=np.float64)
        self.std = np.sqrt(np.asarray(var, dtype=np.float64) + eps)
        self.clip = float(clip)
        self._buf: np.ndarray | None = None
        self._out: np.ndarray | None = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Normalize a batch of observations (float64 arithmetic, float32 result)."""
        if self._buf is None or self._buf.shape != obs.shape:
            self._buf = np.empty(obs.shape, dtype=np.float64)
            self._out = np.empty(obs.shape, dtype=np.float32)
        buf, out = self._buf, self._out
        np.subtract(obs, self.mean, out=buf)
        np.divide(buf, self.std, out=buf)
        np.minimum(buf, self.clip, out=buf)  # == np.clip, without its Python-level overhead
        np.maximum(buf, -self.clip, out=buf)
        out[...] = buf
        return out


def moments_chunk(num_lanes: int, obs_shape: tuple[int, ...]) -> int:
    """Steps :class:`ObsMoments` buffers before reducing: about 2**21 values, 16 to 256 steps.

    Args:
        num_lanes: Lanes of the *whole population* (``population_size * episodes``), not of one
            worker's slice: a lane's sums are accumulated chunk by chunk, so every process
            evaluating part of a population must use the same chunk length to get the same
            bits.
        obs_shape: Shape of one observation.
    """
    dim = int(np.prod(obs_shape)) if obs_shape else 1
    return int(np.clip(2**21 // max(1, num_lanes * dim), 16, 256))


class ObsMoments:
    """Per-lane sums of observations (and squares) over each lane's running steps.

    Observations are buffered in chunks and reduced along time with NumPy, so the cost per step
    is one copy; each lane's sums depend only on that lane's observations and on ``chunk``.

    With ``check_finite``, each chunk's sums are checked as they are folded in (a few values per
    lane, not per step): a NaN or infinite observation of an active lane raises
    :class:`NonFiniteObservationError` with its step and lane.

    Args:
        num_lanes: Number of lanes.
        obs_shape: Shape of one observation.
        chunk: Steps per chunk (default: :func:`moments_chunk` of ``num_lanes``).
        check_finite: Refuse NaN or infinite observations.
    """

    def __init__(
        self,
        num_lanes: int,
        obs_shape: tuple[int, ...],
        chunk: int | None = None,
        check_finite: bool = False,
    ) -> None:
        self.dim = int(np.prod(obs_shape)) if obs_shape else 1
        self.num_lanes = num_lanes
        if chunk is None:
            chunk = moments_chunk(num_lanes, obs_shape)
        self.chunk = chunk
        self.check_finite = check_finite
        self._buf = np.empty((chunk, num_lanes, self.dim), dtype=np.float64)
        self._mask = np.zeros((chunk, num_lanes, 1), dtype=bool)
        self._k = 0
        self._steps = 0  # steps folded into the sums before the buffered chunk
        self.sum = np.zeros((num_lanes, self.dim), dtype=np.float64)
        self.sumsq = np.zeros((num_lanes, self.dim), dtype=np.float64)

    def push(self, obs: np.ndarray, active: np.ndarray) -> None:
        """Record the observations fed to the policy at one step (only ``active`` lanes count)."""
        k = self._k
        self._buf[k] = obs.reshape(self.num_lanes, self.dim)
        self._mask[k, :, 0] = active
        self._k = k + 1
        if self._k == self.chunk:
            self.flush()

    def flush(self) -> None:
        """Fold the buffered chunk into the sums."""
        k = self._k
        if k == 0:
            return
        x = self._buf[:k]
        m = self._mask[:k]
        self.sum += np.sum(x, axis=0, where=m)
        self.sumsq += np.sum(x * x, axis=0, where=m)
        if self.check_finite and not np.isfinite(self.sumsq).all():
            raise self._non_finite(x, m)
        self._steps += k
        self._k = 0

    def _non_finite(self, x: np.ndarray, m: np.ndarray) -> NonFiniteObservationError:
        """The error for the first NaN/inf observation of an active lane in the chunk ``x``."""
        bad = np.argwhere(~np.isfinite(x) & m)  # (step, lane, element), in step order
        if bad.size == 0:
            lane = int(np.argwhere(~np.isfinite(self.sumsq))[0][0])
            return NonFiniteObservationError(
                f"observations of lane {lane} in steps {self._steps}-{self._steps + len(x) - 1} are too "
                "large to square (above 1e154)",
                self._steps,
                lane,
            )
        t, lane, element = (int(i) for i in bad[0])
        return NonFiniteObservationError(
            f"observation of lane {lane} at step {self._steps + t} is {x[t, lane, element]} "
            f"(element {element})",
            self._steps + t,
            lane,
        )


#: Least seconds between two progress reports of one evaluation (:class:`Pulse`).
PULSE_SECONDS = 1.0

#: The rollouts look at the clock once every this many steps (lockstep steps, or VecEnv steps).
PULSE_CHECK_STEPS = 8


class Pulse:
    """Progress reports from inside an evaluation: the env steps played so far, now and then.

    The rollouts call :meth:`due` every :data:`PULSE_CHECK_STEPS` steps and, when it is true,
    the pulse itself with the env steps their episodes have played so far in this evaluation
    (idle lanes' steps not counted). Calls are at least ``every_seconds`` apart.

    Args:
        report: Receives the env steps played so far (a count that only grows).
        every_seconds: Least seconds between two reports (default :data:`PULSE_SECONDS`).
    """

    __slots__ = ("_next", "every_seconds", "report")

    def __init__(self, report: Callable[[int], None], every_seconds: float | None = None) -> None:
        if every_seconds is None:
            every_seconds = PULSE_SECONDS
        if not every_seconds >= 0:
            raise bad_value("every_seconds", every_seconds, "give a number of seconds >= 0")
        self.report = report
        self.every_seconds = float(every_seconds)
        self._next = time.monotonic() + self.every_seconds

    def due(self) -> bool:
        """Whether the next report is due."""
        return time.monotonic() >= self._next

    def __call__(self, env_steps: int) -> None:
        """Report ``env_steps`` and start the wait for the next report."""
        self._next = time.monotonic() + self.every_seconds
        self.report(int(env_steps))


class LockstepRollouts:
    """Play ``num_candidates`` candidates x ``E`` episodes on ``num_candidates * E`` lanes in lockstep.

    Args:
        lanes: ``num_candidates * episodes_per_candidate`` lanes.
        forward: The batched forward of the policy.
        settings: Evaluation settings.
        num_candidates: Number of candidates these rollouts play (a worker's slice, or the
            whole population).
        candidate_offset: Global index of its first candidate (for error messages).
        total_population: Candidates of the whole population the slice belongs to (default:
            ``num_candidates``); sets the observation-moment chunk length
            (:func:`moments_chunk`), so that slices give the whole population's bits.
    """

    def __init__(
        self,
        lanes: Lanes,
        forward: BatchedForward,
        settings: EvalSettings,
        num_candidates: int,
        candidate_offset: int = 0,
        total_population: int | None = None,
    ) -> None:
        e = settings.episodes_per_candidate
        if lanes.num_lanes != num_candidates * e:
            raise bad_value(
                "lanes",
                f"{lanes.num_lanes} lanes",
                f"need num_candidates * episodes = {num_candidates * e}",
            )
        self.lanes = lanes
        self.forward = forward
        self.settings = settings
        self.num_candidates = num_candidates
        self.candidate_offset = candidate_offset
        self.head = ActionHead(lanes.action_space)
        self.obs_shape = tuple(lanes.observation_space.shape)
        total = num_candidates if total_population is None else total_population
        self.moments_chunk = moments_chunk(total * e, self.obs_shape)

    def evaluate(self, params: np.ndarray, task: EvalTask, pulse: Pulse | None = None) -> PopulationResult:
        """Run one episode per lane with the candidates ``params`` (``(P, num_params)``).

        Args:
            params: The candidates' flat parameters.
            task: The generation's episode seeds and observation statistics.
            pulse: Receives the env steps played so far while the episodes run (see :class:`Pulse`).

        Raises:
            NonFiniteReturnError: If a return is NaN or infinite.
            NonFiniteObservationError: If observation statistics are collected and an active
                lane's float observation is NaN or infinite.
        """
        cpu0 = time.process_time()
        st = self.settings
        p, e = self.num_candidates, st.episodes_per_candidate
        n = p * e
        if params.shape[0] != p:
            raise bad_value("params", f"{params.shape[0]} candidates", f"these rollouts play {p}")
        seeds = np.tile(np.asarray(task.episode_seeds, dtype=np.int64)[:e], p).tolist()
        self.forward.prepare(params)
        norm = None
        if st.normalize_obs:
            norm = ObsNormalizer(task.obs_mean, task.obs_var, st.obs_norm_epsilon, st.clip_obs)
        moments = None
        if st.collect_obs_stats:
            moments = ObsMoments(n, self.obs_shape, self.moments_chunk, check_finite=self.float_obs)

        returns = np.zeros(n, dtype=np.float64)
        lengths = np.zeros(n, dtype=np.int64)
        active = np.ones(n, dtype=bool)
        cap = st.max_episode_steps
        forward, head, lanes = self.forward, self.head, self.lanes
        obs_shape = self.obs_shape
        pe_shape = (p, e, *obs_shape)
        obs = lanes.reset(seeds)
        t = 0
        try:
            while True:
                if moments is not None:
                    moments.push(obs, active)
                x = norm(obs) if norm is not None else obs
                out = forward(x.reshape(pe_shape))
                actions = head(out.reshape(n, -1))
                obs, rew, done = lanes.step(actions, active)
                np.add(returns, rew, out=returns, where=active)
                lengths += active
                t += 1
                np.greater(active, done, out=active)  # active & ~done
                if cap is not None and t >= cap:
                    break
                if not active.any():
                    break
                if pulse is not None and not t % PULSE_CHECK_STEPS and pulse.due():
                    pulse(int(lengths.sum()))
            if moments is not None:
                moments.flush()
        except NonFiniteObservationError as exc:
            raise self._named(exc) from None
        idle = n * t - int(lengths.sum()) if lanes.steps_idle_lanes else 0
        self._check_finite(returns)
        result = PopulationResult(returns.reshape(p, e), lengths.reshape(p, e), idle_steps=idle)
        if moments is not None:
            result.obs_sum = moments.sum.reshape(p, e, -1).sum(axis=1).reshape(p, *obs_shape)
            result.obs_sumsq = moments.sumsq.reshape(p, e, -1).sum(axis=1).reshape(p, *obs_shape)
        result.cpu_seconds = result.critical_cpu_seconds = time.process_time() - cpu0
        return result

    @property
    def float_obs(self) -> bool:
        """Whether observations are floating point (integer ones cannot be NaN or infinite)."""
        return bool(np.issubdtype(self.lanes.observation_space.dtype, np.floating))

    def _named(self, exc: NonFiniteObservationError) -> NonFiniteObservationError:
        """``exc`` with the population's lane, candidate and episode (slices have an offset)."""
        e = self.settings.episodes_per_candidate
        lane = self.candidate_offset * e + exc.lane
        cand, episode = divmod(lane, e)
        detail = str(exc).replace(f"lane {exc.lane}", f"lane {lane} (candidate {cand}, episode {episode})", 1)
        return NonFiniteObservationError(
            f"{detail}; ES refuses NaN/inf observations, which would poison its running "
            "observation statistics: check the environment's observations",
            exc.step,
            lane,
        )

    def _check_finite(self, returns: np.ndarray) -> None:
        bad = np.flatnonzero(~np.isfinite(returns))
        if bad.size:
            lane = int(bad[0])
            e = self.settings.episodes_per_candidate
            cand = self.candidate_offset + lane // e
            raise NonFiniteReturnError(
                f"candidate {cand} returned {returns[lane]} in episode {lane % e}; ES refuses to "
                "update on NaN/inf returns: check the environment's rewards"
            )

    def close(self) -> None:
        """Close the lanes."""
        self.lanes.close()


class VecEnvRollouts:
    """Evaluate a population through an SB3 ``VecEnv`` (slots reassigned as episodes end).

    Episodes are dealt in candidate-major order; the VecEnv is seeded with the generation's first
    episode seed, then reset (its own auto-resets continue from there), so runs are reproducible
    but episodes are not paired across candidates. The VecEnv's own time limit applies.

    Args:
        venv: An SB3 ``VecEnv`` (e.g. from ``make_vec_env``), used as given.
        forward: The batched forward of the policy.
        settings: Evaluation settings (``max_episode_steps`` is not applied).
        num_candidates: Number of candidates (the whole population).
    """

    def __init__(
        self, venv: Any, forward: BatchedForward, settings: EvalSettings, num_candidates: int
    ) -> None:
        self.venv = venv
        self.forward = forward
        self.settings = settings
        self.num_candidates = num_candidates
        self.head = ActionHead(venv.action_space)
        self.obs_shape = tuple(venv.observation_space.shape)

    def evaluate(self, params: np.ndarray, task: EvalTask, pulse: Pulse | None = None) -> PopulationResult:
        """Run the ``P * E`` episodes with the candidates ``params`` (``pulse``: see :class:`Pulse`)."""
        cpu0 = time.process_time()
        st = self.settings
        p, e = self.num_candidates, st.episodes_per_candidate
        total = p * e
        venv = self.venv
        slots = venv.num_envs
        self.forward.prepare(params)
        norm = None
        if st.normalize_obs:
            norm = ObsNormalizer(task.obs_mean, task.obs_var, st.obs_norm_epsilon, st.clip_obs)
        d = int(np.prod(self.obs_shape))
        ep_sum = np.zeros((total, d)) if st.collect_obs_stats else None
        ep_sq = np.zeros((total, d)) if st.collect_obs_stats else None

        returns = np.zeros(total, dtype=np.float64)
        lengths = np.zeros(total, dtype=np.int64)
        slot_ep = np.full(slots, -1, dtype=np.int64)  # episode index per slot, -1 = idle
        first = min(slots, total)
        slot_ep[:first] = np.arange(first)
        next_ep = first
        idle = 0
        venv.seed(int(task.episode_seeds[0]))
        obs = venv.reset()
        t = 0
        while (slot_ep >= 0).any():
            t += 1
            if pulse is not None and not t % PULSE_CHECK_STEPS and pulse.due():
                pulse(int(lengths.sum()))
            busy = slot_ep >= 0
            eps_idx = slot_ep[busy]
            if ep_sum is not None:
                flat = obs.reshape(slots, d).astype(np.float64)[busy]
                if not np.isfinite(flat).all():
                    raise _vecenv_obs_error(flat, eps_idx, lengths, e)
                ep_sum[eps_idx] += flat
                ep_sq[eps_idx] += flat * flat
            x = norm(obs) if norm is not None else obs
            cand = np.where(busy, slot_ep, 0) // e
            actions = self.head(self.forward.gathered(x, cand))
            obs, rew, dones, _ = venv.step(actions)
            returns[eps_idx] += rew[busy]
            lengths[eps_idx] += 1
            idle += int((~busy).sum())
            for s in np.flatnonzero(busy & dones):
                if next_ep < total:
                    slot_ep[s] = next_ep
                    next_ep += 1
                else:
                    slot_ep[s] = -1
        bad = np.flatnonzero(~np.isfinite(returns))
        if bad.size:
            raise NonFiniteReturnError(
                f"candidate {int(bad[0]) // e} returned {returns[bad[0]]} in episode "
                f"{int(bad[0]) % e}; ES refuses to update on NaN/inf returns"
            )
        result = PopulationResult(returns.reshape(p, e), lengths.reshape(p, e), idle_steps=idle)
        if ep_sum is not None:
            result.obs_sum = ep_sum.reshape(p, e, d).sum(axis=1).reshape(p, *self.obs_shape)
            result.obs_sumsq = ep_sq.reshape(p, e, d).sum(axis=1).reshape(p, *self.obs_shape)
        result.cpu_seconds = result.critical_cpu_seconds = time.process_time() - cpu0
        return result

    def close(self) -> None:
        """Nothing to close: the VecEnv belongs to the caller."""


def _vecenv_obs_error(
    flat: np.ndarray, episodes: np.ndarray, lengths: np.ndarray, e: int
) -> NonFiniteObservationError:
    """The error for the first NaN/inf observation among the busy slots' ``flat`` observations."""
    row, element = (int(i) for i in np.argwhere(~np.isfinite(flat))[0])
    episode = int(episodes[row])
    step = int(lengths[episode])
    return NonFiniteObservationError(
        f"observation of episode {episode} (candidate {episode // e}, episode {episode % e}) at step "
        f"{step} is {flat[row, element]} (element {element}); ES refuses NaN/inf observations, which "
        "would poison its running observation statistics: check the environment's observations",
        step,
        episode,
    )


__all__ = [
    "PULSE_CHECK_STEPS",
    "PULSE_SECONDS",
    "ActionHead",
    "EvalSettings",
    "EvalTask",
    "LockstepRollouts",
    "NonFiniteObservationError",
    "ObsMoments",
    "ObsNormalizer",
    "PopulationResult",
    "Pulse",
    "VecEnvRollouts",
    "moments_chunk",
]
