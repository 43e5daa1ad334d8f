"""Faults contained: a run that hangs, overruns or fails is its own failure, tried again a few times.

Three guards, set by :class:`FaultSettings`:

* **stall timeout**: a run beats a :class:`Heartbeat` at every callback (each env step of
  DQN/PPO; for ES, while a generation plays and at its end: see
  :data:`es_bench.algos.callbacks.ROLLOUT_PROGRESS_ATTR`), at every step of an evaluation and
  around each checkpoint.
  When it has not beaten for ``stall_timeout_seconds``, its :class:`Watchdog` raises
  :class:`RunTimeout` in the run's thread (a signal, so a hung ``sleep``, socket or pipe read is
  interrupted too), and the run fails with a one-line message naming how long it was stuck and
  after how many env steps. In a worker pool, the master also kills a worker whose run has sent
  no heartbeat for the timeout plus a grace period (:func:`kill_after`): a hang that swallows
  the exception, or holds the interpreter in C code, still ends;
* **run timeout**: ``run_timeout_seconds`` caps the wall time of one attempt the same way (off
  by default: a run's budget bounds it);
* **attempts**: a failed run is tried again, up to ``max_attempts`` tries in one ``es-bench
  run``, unless it failed on an es_bench error (bad input, NaN/inf returns or observations),
  which a retry would only repeat. A retried run resumes from its checkpoint when it has one.

The defaults are module constants; a protocol's ``executor:`` section sets them for its study
(``stall_timeout_seconds``, ``run_timeout_seconds``, ``attempts``, ``checkpoint_every_seconds``:
:meth:`FaultSettings.from_protocol`), and the environment variables :data:`ENV_VARS` override
both (``off`` turns a timeout or the checkpoints off), for every run of an ``es-bench run`` and
its worker processes: environment, then protocol, then default. None of them is in a run id or
the protocol hash, so changing one never changes what a store holds.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import FrameType
from typing import Any

from es_bench.errors import ConfigError, EsBenchError
from es_bench.protocols.study import schema

#: A run with no heartbeat for this long has hung (one env step, one DQN/PPO update or one Ray
#: slice of an ES generation taking longer is legitimate only on very large models or envs).
DEFAULT_STALL_TIMEOUT_SECONDS = schema.DEFAULT_STALL_TIMEOUT_SECONDS
#: Wall-time cap of one attempt (None: none; the run's budget bounds it).
DEFAULT_RUN_TIMEOUT_SECONDS: float | None = None
#: Tries of a failing run in one ``es-bench run`` (the first one included).
DEFAULT_MAX_ATTEMPTS = schema.DEFAULT_ATTEMPTS
#: Seconds between two checkpoints of a run (None: no checkpoints).
DEFAULT_CHECKPOINT_EVERY_SECONDS: float | None = schema.DEFAULT_CHECKPOINT_EVERY_SECONDS
#: A worker relays its heartbeat to the master at most this often.
HEARTBEAT_RELAY_SECONDS = 1.0
#: Time a pool worker may take from receiving a run to its first heartbeat (imports, env start).
STARTUP_ALLOWANCE_SECONDS = 300.0

ENV_STALL_TIMEOUT = "ES_BENCH_STALL_TIMEOUT_SECONDS"
ENV_RUN_TIMEOUT = "ES_BENCH_RUN_TIMEOUT_SECONDS"
ENV_MAX_ATTEMPTS = "ES_BENCH_RUN_ATTEMPTS"
ENV_CHECKPOINT_EVERY = "ES_BENCH_CHECKPOINT_EVERY_SECONDS"
#: The environment variables that override the defaults.
ENV_VARS = (ENV_STALL_TIMEOUT, ENV_RUN_TIMEOUT, ENV_MAX_ATTEMPTS, ENV_CHECKPOINT_EVERY)

#: The signal the watchdog interrupts a run's thread with.
WATCHDOG_SIGNAL = signal.SIGUSR2
_OFF = ("off", "none", "")


@dataclass(frozen=True)
class FaultSettings:
    """How runs are guarded: timeouts, attempts and checkpoints.

    Attributes:
        stall_timeout_seconds: A run without a heartbeat for this long fails (None: never).
        run_timeout_seconds: An attempt running longer than this fails (None: never).
        max_attempts: Tries of a failing run in one ``es-bench run`` (>= 1).
        checkpoint_every_seconds: Seconds between checkpoints (0: at every chance; None: off).
    """

    stall_timeout_seconds: float | None = DEFAULT_STALL_TIMEOUT_SECONDS
    run_timeout_seconds: float | None = DEFAULT_RUN_TIMEOUT_SECONDS
    max_attempts: int = DEFAULT_MAX_ATTEMPTS
    checkpoint_every_seconds: float | None = DEFAULT_CHECKPOINT_EVERY_SECONDS

    @classmethod
    def from_env(
        cls, environ: Mapping[str, str] | None = None, base: FaultSettings | None = None
    ) -> FaultSettings:
        """``base`` (default: the defaults), overridden by the :data:`ENV_VARS` that are set.

        Raises:
            ConfigError: If a variable holds no valid value.
        """
        env = os.environ if environ is None else environ
        base = cls() if base is None else base
        return cls(
            stall_timeout_seconds=_seconds(env, ENV_STALL_TIMEOUT, base.stall_timeout_seconds, zero_ok=False),
            run_timeout_seconds=_seconds(env, ENV_RUN_TIMEOUT, base.run_timeout_seconds, zero_ok=False),
            max_attempts=_attempts(env, base.max_attempts),
            checkpoint_every_seconds=_seconds(
                env, ENV_CHECKPOINT_EVERY, base.checkpoint_every_seconds, zero_ok=True
            ),
        )

    @classmethod
    def from_protocol(
        cls, executor: schema.Executor, environ: Mapping[str, str] | None = None
    ) -> FaultSettings:
        """A protocol's ``executor:`` settings, overridden by the :data:`ENV_VARS` that are set.

        Raises:
            ConfigError: If a variable holds no valid value.
        """
        given = cls(
            stall_timeout_seconds=executor.stall_timeout_seconds,
            run_timeout_seconds=executor.run_timeout_seconds,
            max_attempts=executor.attempts,
            checkpoint_every_seconds=executor.checkpoint_every_seconds,
        )
        return cls.from_env(environ, base=given)


def _seconds(env: Mapping[str, str], name: str, default: float | None, *, zero_ok: bool) -> float | None:
    """A number of seconds from ``env[name]`` (``off``: None), or ``default`` when unset."""
    raw = env.get(name)
    if raw is None:
        return default
    if raw.strip().lower() in _OFF:
        return None
    try:
        value = float(raw)
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or value < 0 or (value == 0 and not zero_ok):
        bound = ">= 0" if zero_ok else "> 0"
        raise ConfigError(f"invalid {name}: got {raw!r}; use a finite number of seconds {bound}, or 'off'")
    return value


def _attempts(env: Mapping[str, str], default: int = DEFAULT_MAX_ATTEMPTS) -> int:
    """``ES_BENCH_RUN_ATTEMPTS`` as an integer >= 1, or ``default`` when unset."""
    raw = env.get(ENV_MAX_ATTEMPTS)
    if raw is None:
        return default
    if not raw.strip().isdigit() or int(raw) < 1:
        raise ConfigError(f"invalid {ENV_MAX_ATTEMPTS}: got {raw!r}; use an integer >= 1 (1: no retry)")
    return int(raw)


def kill_after(stall_timeout: float) -> float:
    """Seconds without a heartbeat after which a pool's master kills the worker: the timeout plus grace.

    The grace (half the timeout, at least 5 s) lets the run's own watchdog fail it cleanly first.
    """
    return stall_timeout + max(5.0, 0.5 * stall_timeout)


def retryable(exc: BaseException) -> bool:
    """Whether a run that raised ``exc`` may succeed when tried again.

    es_bench's own errors (bad hyperparameters, missing packages, NaN/inf returns or
    observations) come back the same on every try; anything else (a timeout, a crash, a
    flaky env) may not.
    """
    return not isinstance(exc, EsBenchError)


class RunTimeout(BaseException):
    """Raised in a run's thread by its :class:`Watchdog`: the run hung, or ran past its time limit.

    A ``BaseException``, so that an env or a library catching ``Exception`` does not swallow it.
    """


class Heartbeat:
    """The proof of life of a run: beaten at each callback, evaluation step and checkpoint.

    Args:
        run_id: The run.
        relay: Receives ``{"event": "heartbeat", ...}`` at most every
            :data:`HEARTBEAT_RELAY_SECONDS` (a pool worker's event queue), or None.
    """

    def __init__(self, run_id: str, relay: Callable[[dict[str, Any]], None] | None = None) -> None:
        self.run_id = run_id
        self.relay = relay
        self.last = time.monotonic()
        self.steps = 0
        self._sent = -math.inf

    def beat(self, steps: int | None = None) -> None:
        """Note that the run is alive (at ``steps`` env steps, when known)."""
        now = time.monotonic()
        self.last = now
        if steps is not None:
            self.steps = int(steps)
        if self.relay is not None and now - self._sent >= HEARTBEAT_RELAY_SECONDS:
            self._sent = now
            self.relay({"event": "heartbeat", "run_id": self.run_id, "steps": self.steps})


class Watchdog:
    """Fail a run that stops beating its heartbeat, or runs too long: a context manager.

    Inside the ``with`` block, a thread checks the heartbeat; past a limit it raises
    :class:`RunTimeout` in the thread that entered the block through :data:`WATCHDOG_SIGNAL`
    (again every few seconds if the run swallows it). Signals reach only the main thread, so
    elsewhere (a run executed in a helper thread) the watchdog does nothing and the pool's
    master is the only guard.

    A run that swallows the exception (or is stuck where no signal reaches) would block its
    thread for good: when ``on_stuck`` is given, it is called (in the watchdog's thread) with the
    reason once the run has ignored the watchdog for the grace of :func:`kill_after`, the same
    time after which a pool's master kills a worker. ``es-bench run --jobs 1`` gives a callback
    that records the run failed and ends the process.

    Args:
        heartbeat: The run's heartbeat.
        settings: The timeouts (``None`` ones are off).
        on_stuck: Called with the reason when the run ignores the watchdog, or None.
    """

    def __init__(
        self,
        heartbeat: Heartbeat,
        settings: FaultSettings,
        on_stuck: Callable[[str], None] | None = None,
    ) -> None:
        self.heartbeat = heartbeat
        self.on_stuck = on_stuck
        self.stall = settings.stall_timeout_seconds
        self.limit = settings.run_timeout_seconds
        self.active = (self.stall is not None or self.limit is not None) and (
            threading.current_thread() is threading.main_thread()
        )
        self._armed = False
        self._reason: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._previous: Any = None
        self._started = time.monotonic()

    def __enter__(self) -> Watchdog:
        if not self.active:
            return self
        self._started = time.monotonic()
        self.heartbeat.beat()
        self._previous = signal.signal(WATCHDOG_SIGNAL, self._on_signal)
        self._armed = True
        self._thread = threading.Thread(target=self._watch, name="es-bench-watchdog", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._armed = False  # first: a signal still in flight is ignored from here on
        if not self.active:
            return
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        signal.signal(WATCHDOG_SIGNAL, self._previous)

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self._armed and self._reason is not None:
            raise RunTimeout(self._reason)

    def _watch(self) -> None:
        poll = min(1.0, min(x for x in (self.stall, self.limit) if x is not None) / 4)
        main = threading.main_thread().ident
        resend = noticed = give_up = math.inf
        while not self._stop.wait(poll):
            now = time.monotonic()
            if self._reason is None:
                self._reason = self.overdue(now)
                resend = noticed = now
                if self._reason is not None:
                    hit = self.stall if self._reason.startswith("no progress") else self.limit
                    give_up = now + kill_after(float(hit or 0)) - float(hit or 0)
            if self._reason is not None and now >= resend and self._armed:
                signal.pthread_kill(main, WATCHDOG_SIGNAL)
                resend = now + max(2.0, poll)
            if self.on_stuck is not None and self._armed and now >= give_up:
                self.on_stuck(f"{self._reason}; the run ignored its watchdog for {now - noticed:.0f} s")
                return

    def overdue(self, now: float) -> str | None:
        """Why the run is overdue at ``now`` (monotonic seconds), or None while it is not."""
        hb = self.heartbeat
        quiet = now - hb.last
        if self.stall is not None and quiet > self.stall:
            return (
                f"no progress for {quiet:.1f} s after {hb.steps:,} env steps (stall timeout "
                f"{self.stall:g} s, {ENV_STALL_TIMEOUT}): the env or the algorithm hung; raise the "
                "timeout if one generation or evaluation legitimately takes longer"
            )
        ran = now - self._started
        if self.limit is not None and ran > self.limit:
            return (
                f"ran {ran:.1f} s, past its run timeout of {self.limit:g} s ({ENV_RUN_TIMEOUT}), "
                f"after {hb.steps:,} env steps; raise the timeout or lower the run's budget"
            )
        return None


__all__ = [
    "DEFAULT_CHECKPOINT_EVERY_SECONDS",
    "DEFAULT_MAX_ATTEMPTS",
    "DEFAULT_RUN_TIMEOUT_SECONDS",
    "DEFAULT_STALL_TIMEOUT_SECONDS",
    "ENV_VARS",
    "FaultSettings",
    "Heartbeat",
    "RunTimeout",
    "Watchdog",
    "kill_after",
    "retryable",
]
