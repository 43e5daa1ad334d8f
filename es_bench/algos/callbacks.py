"""SB3 callbacks during a generation: one ``on_step`` per lockstep step of the rollouts.

A Stable-Baselines3 algorithm calls ``callback.on_step()`` once per ``env.step()`` of its VecEnv,
after adding ``n_envs`` to ``num_timesteps``; ``EvalCallback(eval_freq=...)``,
``CheckpointCallback(save_freq=...)``, ``StopTrainingOnMaxEpisodes`` and the progress bar count
those calls. ``ESAlgo``'s rollouts step ``P * E`` lanes in lockstep (:mod:`es_bench.algos.rollouts`),
so after a generation's rollouts, and before its update, :class:`GenerationCallbacks` replays
them to the callbacks: one ``on_step`` per lockstep step ``t``, with ``num_timesteps`` advanced
by the number of lanes stepped at ``t`` (the episodes still running), ``dones`` marking the
lanes whose episode ended at ``t`` and their ``infos`` holding Monitor's
``{"episode": {"r", "l", "t"}}`` (the other lanes' infos are one shared, empty, read-only
dict, :data:`NO_INFO`). The counts come from the episode lengths
(:class:`StepLayout`), so after the generation ``num_timesteps`` has grown by exactly its env
steps.

A callback marked with :func:`per_generation` (or whose class sets
``es_bench_per_generation = True``) is instead called once per generation, after the update:
es_bench's protocol runner evaluates there.

A callback with a method ``es_bench_on_rollout_progress(num_timesteps)`` (see
:data:`ROLLOUT_PROGRESS_ATTR`) also hears of a generation while it plays: about once a second
(:data:`~es_bench.algos.rollouts.PULSE_SECONDS`), with ``num_timesteps`` the steps before the
generation plus those its episodes have played so far (``model.num_timesteps`` itself does not
move until the replay). es_bench's protocol runner beats its run's heartbeat there, so that a
generation longer than the stall timeout is not taken for a hang, and the progress bar moves.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar, overload

import numpy as np
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    ConvertCallback,
    ProgressBarCallback,
)

from es_bench.errors import bad_value

#: The attribute that makes ``ESAlgo`` call a callback once per generation, after the update.
PER_GENERATION_ATTR = "es_bench_per_generation"

#: The method ``ESAlgo`` calls, when a callback has it, while a generation plays (module docstring).
ROLLOUT_PROGRESS_ATTR = "es_bench_on_rollout_progress"

CallbackT = TypeVar("CallbackT", bound=BaseCallback)


@overload
def per_generation(callback: CallbackT) -> CallbackT: ...
@overload
def per_generation(callback: Callable[[dict[str, Any], dict[str, Any]], bool]) -> ConvertCallback: ...


def per_generation(callback: Any) -> BaseCallback:
    """Have ``ESAlgo`` call ``callback.on_step()`` once per generation, after its update.

    Per generation, ``num_timesteps`` grows by the generation's env steps at once and the
    locals hold every episode of the generation (``dones`` all ``True``). A ``False`` stops
    training with the generation's update applied. Other algorithms ignore the mark.

    Args:
        callback: Any SB3 callback (a ``CallbackList`` is marked as a whole), or a function
            ``(locals, globals) -> bool`` (wrapped in SB3's ``ConvertCallback``).

    Returns:
        The callback, marked.
    """
    if not isinstance(callback, BaseCallback):
        if not callable(callback):
            raise bad_value("callback", type(callback).__name__, "give an SB3 callback or a function")
        callback = ConvertCallback(callback)
    setattr(callback, PER_GENERATION_ATTR, True)
    return callback


def is_per_generation(callback: BaseCallback) -> bool:
    """Whether ``callback`` is called once per generation (see :func:`per_generation`)."""
    return bool(getattr(callback, PER_GENERATION_ATTR, False))


class _NoInfo(dict):
    """The ``info`` of a lane whose episode did not end at a step: empty, shared, read-only."""

    def _refuse(self, *_args: Any, **_kwargs: Any) -> Any:
        raise TypeError(
            "ESAlgo's per-step info of a lane whose episode did not end is shared and read-only: "
            "copy it first (dict(info))"
        )

    __setitem__ = __delitem__ = __ior__ = update = setdefault = pop = popitem = clear = _refuse  # type: ignore[assignment]


#: One object for every such lane and step: building ``P * E`` dicts per step would cost more
#: than the rollout step itself at large populations.
NO_INFO: dict[str, Any] = _NoInfo()


class ESProgressBarCallback(ProgressBarCallback):
    """SB3's progress bar in env steps (``num_timesteps``, not ``num_envs`` per call), ending at the total.

    The last generation may run past ``total_timesteps`` (a generation is never cut short):
    the bar stops at the total.
    """

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._last = self.model.num_timesteps
        self._end = int(self.locals["total_timesteps"])

    def _on_step(self) -> bool:
        self._advance(self.model.num_timesteps)
        return True

    def es_bench_on_rollout_progress(self, num_timesteps: int) -> None:
        """Move the bar while a generation plays (its replay then continues from there)."""
        self._advance(num_timesteps)

    def _advance(self, num_timesteps: int) -> None:
        now = min(num_timesteps, self._end)
        if now > self._last:
            self.pbar.update(now - self._last)
            self._last = now


@dataclass(frozen=True)
class StepLayout:
    """How a generation's episodes occupied lanes, step by step.

    Attributes:
        counts: ``(T,)`` int64, lanes stepped at lockstep step ``t`` (episodes running).
        lengths: ``(N,)`` int64 episode lengths (episodes in ``lengths.ravel()`` order).
        lane: ``(N,)`` lane of each episode (episodes in ``lengths.ravel()`` order).
        end: ``(N,)`` the lockstep step at which each episode ended.
        num_lanes: Lanes (the ``dones``/``infos`` length).
    """

    counts: np.ndarray
    lengths: np.ndarray
    lane: np.ndarray
    end: np.ndarray
    num_lanes: int

    @classmethod
    def lockstep(cls, lengths: np.ndarray) -> StepLayout:
        """Every episode on its own lane, all starting at step 0 (:class:`LockstepRollouts`)."""
        flat = np.asarray(lengths, dtype=np.int64).ravel()
        return cls._from(flat, np.zeros_like(flat), np.arange(flat.size), flat.size)

    @classmethod
    def slots(cls, lengths: np.ndarray, num_slots: int) -> StepLayout:
        """Episodes dealt in order to ``num_slots`` slots as they free up (:class:`VecEnvRollouts`).

        Slots freed at the same step take the next episodes in slot order, as the rollouts do.
        """
        flat = np.asarray(lengths, dtype=np.int64).ravel()
        n = flat.size
        start = np.zeros(n, dtype=np.int64)
        lane = np.zeros(n, dtype=np.int64)
        first = min(num_slots, n)
        lane[:first] = np.arange(first)
        heap = [(int(flat[k]) - 1, k) for k in range(first)]  # (end step, slot)
        heapq.heapify(heap)
        nxt = first
        while heap and nxt < n:
            end, slot = heapq.heappop(heap)
            start[nxt], lane[nxt] = end + 1, slot
            heapq.heappush(heap, (end + int(flat[nxt]), slot))
            nxt += 1
        return cls._from(flat, start, lane, num_slots)

    @classmethod
    def _from(cls, lengths: np.ndarray, start: np.ndarray, lane: np.ndarray, num_lanes: int) -> StepLayout:
        stop = start + lengths
        horizon = int(stop.max()) if stop.size else 0
        delta = np.bincount(start, minlength=horizon + 1) - np.bincount(stop, minlength=horizon + 1)
        return cls(np.cumsum(delta)[:horizon], lengths, lane, stop - 1, num_lanes)

    def finished(self) -> Iterator[np.ndarray]:
        """For each step ``t``, the episodes (indices) that ended at ``t``."""
        order = np.argsort(self.end, kind="stable")
        bounds = np.searchsorted(self.end[order], np.arange(self.counts.size + 1)).tolist()
        for t in range(self.counts.size):
            yield order[bounds[t] : bounds[t + 1]]


class GenerationCallbacks(CallbackList):
    """The callbacks of one ``learn`` call, split into per-step and per-generation ones.

    Every callback receives the training events (start, rollout start/end, end) in the order
    given; ``on_step`` goes to :attr:`per_step` callbacks through :meth:`on_env_steps` and to
    :attr:`per_generation` ones through :meth:`on_generation_end`. Nested callback lists are
    flattened (unless marked per generation) and SB3's ``ProgressBarCallback`` is replaced by
    :class:`ESProgressBarCallback`, which counts env steps.

    Args:
        callbacks: The callbacks (already flattened; see :meth:`build`).
    """

    def __init__(self, callbacks: list[BaseCallback]) -> None:
        super().__init__(callbacks)
        self.per_step = [c for c in callbacks if not is_per_generation(c) and not _is_noop(c)]
        self.per_generation = [c for c in callbacks if is_per_generation(c)]
        self.on_progress = [
            hook for c in callbacks if callable(hook := getattr(c, ROLLOUT_PROGRESS_ATTR, None))
        ]

    @classmethod
    def build(cls, callback: BaseCallback | None, progress_bar: bool = False) -> GenerationCallbacks:
        """Flatten ``callback`` (a callback, a ``CallbackList`` or ``None``) and add the progress bar."""
        flat = _flatten(callback) if callback is not None else []
        if progress_bar:
            flat.append(ESProgressBarCallback())
        return cls(flat)

    def on_env_steps(
        self, model: Any, layout: StepLayout, returns: np.ndarray, base: dict[str, Any], elapsed: float = 0.0
    ) -> bool:
        """Replay a generation's rollouts to the per-step callbacks; ``False`` if one stops training.

        Args:
            model: The model (its ``num_timesteps`` grows by ``layout.counts[t]`` before step ``t``).
            layout: Where the generation's episodes ran.
            returns: ``(N,)`` the episodes' returns (``lengths.ravel()`` order).
            base: The locals every step shares (``self``, ``total_timesteps``, ...).
            elapsed: Seconds since ``learn`` started (Monitor's ``"t"`` of the episodes).
        """
        callbacks = self.per_step
        n = layout.num_lanes
        lanes, lengths = layout.lane.tolist(), layout.lengths.tolist()
        rets = returns.tolist()
        for t, (count, done) in enumerate(zip(layout.counts.tolist(), layout.finished(), strict=True)):
            model.num_timesteps += count
            dones = np.zeros(n, dtype=bool)
            infos: list[dict[str, Any]] = [NO_INFO] * n
            for k in done.tolist():
                dones[lanes[k]] = True
                infos[lanes[k]] = {"episode": {"r": rets[k], "l": lengths[k], "t": elapsed}}
            step_locals = {**base, "step": t, "lanes_stepped": count, "dones": dones, "infos": infos}
            for cb in callbacks:
                cb.update_locals(step_locals)
            go_on = True
            for cb in callbacks:
                go_on = cb.on_step() and go_on
            if not go_on:
                return False
        return True

    def rollout_progress(self, num_timesteps: int) -> None:
        """Tell the callbacks that have :data:`ROLLOUT_PROGRESS_ATTR` how far a generation has played."""
        for hook in self.on_progress:
            hook(num_timesteps)

    def on_generation_end(self, locals_: dict[str, Any]) -> bool:
        """Call the per-generation callbacks once (after the update); ``False`` if one stops training."""
        go_on = True
        for cb in self.per_generation:
            cb.update_locals(locals_)
        for cb in self.per_generation:
            go_on = cb.on_step() and go_on
        return go_on


def _flatten(callback: BaseCallback) -> list[BaseCallback]:
    if isinstance(callback, CallbackList) and not is_per_generation(callback):
        return [c for child in callback.callbacks for c in _flatten(child)]
    if type(callback) is ProgressBarCallback:  # counts num_envs per call: 1 for ESAlgo's env
        return [ESProgressBarCallback()]
    return [callback]


def _is_noop(callback: BaseCallback) -> bool:
    """``ConvertCallback(None)`` (what SB3 makes of ``callback=None``) does nothing."""
    return isinstance(callback, ConvertCallback) and callback.callback is None


__all__ = [
    "NO_INFO",
    "PER_GENERATION_ATTR",
    "ROLLOUT_PROGRESS_ATTR",
    "ESProgressBarCallback",
    "GenerationCallbacks",
    "StepLayout",
    "is_per_generation",
    "per_generation",
]
