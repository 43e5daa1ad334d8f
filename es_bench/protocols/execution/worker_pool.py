"""The local executor's worker processes: a worker that dies or hangs fails its own run only.

:class:`WorkerPool` keeps ``jobs`` spawned worker processes, each running one run at a time
(:func:`~es_bench.protocols.execution.single_run.execute_run`) and sending its outcome back
over its own pipe. The master watches every worker's pipe and process:

* a worker that dies (the out-of-memory killer, a ``kill -9``, a crash in C code) fails the run
  it held, and that run only: the master records the failure in the store and starts a fresh
  worker for the next run, while the other workers go on undisturbed (a
  ``ProcessPoolExecutor`` would mark every remaining run failed);
* a worker whose run sends no heartbeat for
  :func:`~es_bench.protocols.execution.faults.kill_after` the stall timeout (a hang its own
  watchdog could not break), or runs past its run timeout plus the same grace, is killed, and
  its run fails with the reason;
* a failed run is submitted again, up to ``max_attempts`` tries, unless its error is one a
  retry would repeat (:func:`~es_bench.protocols.execution.faults.retryable`); a retried run
  resumes from its checkpoint when it has one;
* a run that cannot write the store (:class:`~es_bench.protocols.store.StoreError`: a full
  disk, ...) stops the whole pool: the master raises it, its workers are killed, and the runs
  they held stay ``running`` for the next ``es-bench run`` to resume.

Worker processes are tied to the parent's life (Linux ``PR_SET_PDEATHSIG``): a ``kill -9`` of
``es-bench run`` takes its workers down with it, so no orphan keeps writing while a rerun
redoes its run. Progress events and heartbeats come back over each worker's own pipe, sent by
the run's thread: a worker killed in the middle of a message breaks only its own pipe (a queue
shared by the workers would stay locked for all of them), and a hung run sends no heartbeat.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import signal
import sqlite3
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Any

from es_bench.protocols.execution.faults import (
    ENV_RUN_TIMEOUT,
    ENV_STALL_TIMEOUT,
    STARTUP_ALLOWANCE_SECONDS,
    FaultSettings,
    kill_after,
)
from es_bench.protocols.execution.single_run import RunOutcome, execute_run
from es_bench.protocols.execution.threads import set_threads
from es_bench.protocols.store import StaleAttemptError, StoreError, store_path
from es_bench.protocols.study.plan import RunSpec

EventFn = Callable[[dict[str, Any]], None]

#: Seconds the master waits for a worker's message or death before checking heartbeats.
POLL_SECONDS = 0.5
#: Seconds a worker gets to exit after being asked to, before it is killed.
STOP_SECONDS = 10.0

_CONN: Any = None


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: workers may outlive a killed parent
        pass


def _start_without_ctrl_c(process: Any) -> None:
    """Start a worker process with SIGINT blocked, as the worker inherits it (see :func:`_ignore_ctrl_c`).

    A Ctrl-C in the terminal goes to the whole process group: the master handles it (it kills
    the workers; their runs resume in the next ``es-bench run``), and a worker must not print a
    ``KeyboardInterrupt`` traceback over the progress bars, not even while it still imports its
    modules. Blocked, not ignored, in the master: a Ctrl-C during the start is delivered to it
    right after.
    """
    if not hasattr(signal, "pthread_sigmask"):  # not POSIX
        process.start()
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        process.start()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def _ignore_ctrl_c() -> None:
    """In a worker: ignore SIGINT (Ctrl-C is the master's), then unblock it (it was blocked at the start)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _put(event: dict[str, Any]) -> None:
    if _CONN is not None:
        _CONN.send(("event", event))


def _run_safely(spec: RunSpec, run_dir: str, session_id: int | None, faults: FaultSettings) -> RunOutcome:
    """``execute_run``, with what it lets through turned into an outcome (the worker lives on).

    Raises:
        StoreError: The store cannot be written (a full disk, ...): the master stops the session.
    """
    try:
        return execute_run(spec, run_dir, session_id, _put, faults=faults)
    except StaleAttemptError:
        return RunOutcome(spec.run_id, spec.label, "skipped")
    except StoreError:
        raise
    except Exception as exc:  # an unexpected error around the run: it fails, the worker takes the next
        message = " ".join(f"{type(exc).__name__}: {exc}".split())
        return RunOutcome(spec.run_id, spec.label, "failed", error=message)


def _worker_main(conn: Any, threads: int) -> None:
    """A worker process: run what the master sends, send back its events and outcome, until told to stop."""
    global _CONN
    _die_with_parent()
    _ignore_ctrl_c()
    _CONN = conn
    set_threads(threads)
    while True:
        try:
            task = conn.recv()
        except (EOFError, OSError):  # the master is gone
            return
        if task is None:
            return
        try:
            outcome = _run_safely(*task)
        except StoreError as exc:  # the master raises it: the session stops
            conn.send(("store_error", str(exc)))
            continue
        conn.send(("outcome", outcome))


def should_retry(outcome: RunOutcome, tries: int, max_attempts: int) -> bool:
    """Whether a run that ended with ``outcome`` on its ``tries``-th try is tried again."""
    return outcome.status == "failed" and outcome.retryable and tries < max_attempts


def retry_event(outcome: RunOutcome, tries: int, max_attempts: int) -> dict[str, Any]:
    """The progress event announcing that a failed run is tried again."""
    return {
        "event": "retry",
        "run_id": outcome.run_id,
        "label": outcome.label,
        "error": outcome.error,
        "try": tries,
        "max_attempts": max_attempts,
    }


def _death(exitcode: int | None) -> str:
    """How a process ended, in words."""
    if exitcode is None:
        return "it vanished"
    if exitcode < 0:
        name = signal.Signals(-exitcode).name if -exitcode in signal.valid_signals() else str(-exitcode)
        why = ": out of memory, or kill -9" if -exitcode == signal.SIGKILL else ""
        return f"killed by {name}{why}"
    return f"exit code {exitcode}"


class _Beats:
    """When each run last showed life (heartbeat or progress events), as its worker told the master."""

    def __init__(self) -> None:
        self.first: dict[str, float] = {}
        self.last: dict[str, float] = {}
        self.steps: dict[str, int] = {}

    def note(self, event: dict[str, Any]) -> None:
        """Record a heartbeat or progress event."""
        run_id = event.get("run_id")
        if run_id is None or event.get("event") not in ("heartbeat", "progress"):
            return
        now = time.monotonic()
        self.first.setdefault(run_id, now)
        self.last[run_id] = now
        if event.get("steps") is not None:
            self.steps[run_id] = int(event["steps"])

    def forget(self, run_id: str) -> None:
        """Start afresh for a new try of the run."""
        self.first.pop(run_id, None)
        self.last.pop(run_id, None)
        self.steps.pop(run_id, None)


@dataclass
class _Task:
    spec: RunSpec
    tries: int = 1


class _Worker:
    """One worker process, its pipe, and the run it holds."""

    def __init__(self, ctx: Any, threads: int) -> None:
        self.conn, child = ctx.Pipe()
        # not a daemon: an ES run's processes backend starts processes of its own
        self.process = ctx.Process(target=_worker_main, args=(child, threads), name="es-bench-worker")
        _start_without_ctrl_c(self.process)
        child.close()
        self.task: _Task | None = None
        self.submitted = 0.0

    def submit(self, task: _Task, run_dir: str, session_id: int | None, faults: FaultSettings) -> None:
        """Send the worker a run (if it died meanwhile, the master finds out from its process)."""
        self.task = task
        self.submitted = time.monotonic()
        try:
            self.conn.send((task.spec, run_dir, session_id, faults))
        except (OSError, ValueError):
            pass

    def receive(self, on_event: EventFn) -> RunOutcome | None:
        """Hand the events the worker sent to ``on_event``; return its outcome once it sent it.

        None while the run goes on, or when the worker died (mid-message, even).

        Raises:
            StoreError: The worker's run could not write the store (a full disk, ...).
        """
        try:
            while self.conn.poll():
                kind, payload = self.conn.recv()
                if kind == "outcome":
                    return payload
                if kind == "store_error":
                    raise StoreError(payload)
                on_event(payload)
        except (EOFError, OSError):
            pass
        return None

    def kill(self) -> None:
        if self.process.is_alive():
            self.process.kill()
        self.process.join(timeout=STOP_SECONDS)

    def stop(self) -> None:
        """Ask the worker to exit; kill it if it does not."""
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.process.join(timeout=STOP_SECONDS)
        self.kill()
        self.conn.close()

    def drop(self) -> None:
        """Release what is left of a dead worker."""
        self.process.join(timeout=1)
        self.conn.close()


class WorkerPool:
    """Run specs in ``jobs`` worker processes; each fault ends only the run it hit.

    Args:
        jobs: Worker processes.
        threads_per_run: torch threads per run.
        faults: Timeouts, attempts and checkpoints.
        on_event: Receives the runs' progress events (not heartbeats) and retry events.
    """

    def __init__(
        self, jobs: int, threads_per_run: int, faults: FaultSettings, on_event: EventFn | None = None
    ) -> None:
        self.jobs = jobs
        self.threads = threads_per_run
        self.faults = faults
        self.on_event = on_event
        self.beats = _Beats()

    def run(
        self, specs: Sequence[RunSpec], run_dir: str | Path, session_id: int | None
    ) -> Iterator[RunOutcome]:
        """Execute ``specs`` and yield each run's last outcome as it comes."""
        ctx = mp.get_context("spawn")
        slots: list[_Worker | None] = [None] * min(self.jobs, len(specs))
        todo = deque(_Task(s) for s in specs)
        run_dir = str(run_dir)
        interrupted = False
        try:
            while todo or any(w is not None and w.task is not None for w in slots):
                self._fill(slots, todo, ctx, run_dir, session_id)
                busy = [w for w in slots if w is not None and w.task is not None]
                wait([w.conn for w in busy] + [w.process.sentinel for w in busy], timeout=POLL_SECONDS)
                for i, worker in enumerate(slots):
                    if worker is None or worker.task is None:
                        continue
                    outcome = self._check(worker, run_dir, session_id)
                    if outcome is None:
                        continue
                    task, worker.task = worker.task, None
                    if not worker.process.is_alive():
                        worker.drop()
                        slots[i] = None
                    if should_retry(outcome, task.tries, self.faults.max_attempts):
                        self._emit(retry_event(outcome, task.tries, self.faults.max_attempts))
                        todo.append(_Task(task.spec, task.tries + 1))
                        continue
                    yield outcome
        except BaseException:  # Ctrl-C, or the consumer stopped: do not wait for the runs
            interrupted = True
            for worker in slots:
                if worker is not None:
                    worker.kill()  # their runs stay 'running' and resume in the next `es-bench run`
            raise
        finally:
            for worker in slots:
                if worker is not None and not interrupted:
                    worker.stop()

    def _fill(
        self,
        slots: list[_Worker | None],
        todo: deque[_Task],
        ctx: Any,
        run_dir: str,
        session_id: int | None,
    ) -> None:
        """Give each idle slot the next run (starting a fresh worker where the old one died)."""
        for i, worker in enumerate(slots):
            if not todo:
                return
            if worker is not None and worker.task is not None:
                continue
            if worker is None or not worker.process.is_alive():
                worker = slots[i] = _Worker(ctx, self.threads)
            task = todo.popleft()
            self.beats.forget(task.spec.run_id)
            worker.submit(task, run_dir, session_id, self.faults)

    def _check(self, worker: _Worker, run_dir: str, session_id: int | None) -> RunOutcome | None:
        """The outcome of the worker's run if it ended (sent, died or was killed), else None."""
        outcome = worker.receive(self._note)
        if outcome is not None:
            return outcome
        spec = worker.task.spec  # type: ignore[union-attr]
        if not worker.process.is_alive():
            worker.process.join(timeout=1)
            reason = f"its worker process died ({_death(worker.process.exitcode)})"
            return self._record_loss(spec, run_dir, session_id, reason)
        reason = self._overdue(worker)
        if reason is None:
            return None
        worker.kill()
        return self._record_loss(spec, run_dir, session_id, reason + "; its worker process was killed")

    def _overdue(self, worker: _Worker) -> str | None:
        """Why the worker's run is overdue (its watchdog did not end it), or None."""
        run_id = worker.task.spec.run_id  # type: ignore[union-attr]
        now = time.monotonic()
        first = self.beats.first.get(run_id)
        stall = self.faults.stall_timeout_seconds
        if first is None:  # not training yet: imports, env start-up
            waited = now - worker.submitted
            if stall is not None and waited > STARTUP_ALLOWANCE_SECONDS + kill_after(stall):
                return f"no sign of life {waited:.0f} s after it was sent to its worker"
            return None
        steps = self.beats.steps.get(run_id, 0)
        quiet = now - self.beats.last[run_id]
        if stall is not None and quiet > kill_after(stall):
            return (
                f"no heartbeat for {quiet:.0f} s after {steps:,} env steps (stall timeout {stall:g} s, "
                f"{ENV_STALL_TIMEOUT}): the env or the algorithm hung and ignored its watchdog"
            )
        limit = self.faults.run_timeout_seconds
        ran = now - first
        if limit is not None and ran > kill_after(limit):
            return (
                f"ran {ran:.0f} s after {steps:,} env steps, past its run timeout of {limit:g} s "
                f"({ENV_RUN_TIMEOUT}), ignoring its watchdog"
            )
        return None

    def _record_loss(self, spec: RunSpec, run_dir: str, session_id: int | None, reason: str) -> RunOutcome:
        """Record in the store that the run's worker was lost; return the run's outcome."""
        steps = self.beats.steps.get(spec.run_id)
        if steps and "env steps" not in reason:
            head, sep, tail = reason.partition(";")
            reason = f"{head} after about {steps:,} env steps{sep}{tail}"
        status, attempt, final = record_lost_run(store_path(run_dir), spec.run_id, session_id, reason)
        if status == "finished" and final is not None:  # it finished just before dying
            return RunOutcome(spec.run_id, spec.label, "finished", *final, attempt=attempt)
        return RunOutcome(spec.run_id, spec.label, "failed", error=reason, attempt=attempt, retryable=True)

    def _note(self, event: dict[str, Any]) -> None:
        """A worker's event: a sign of life, and (but for heartbeats) news for the display."""
        self.beats.note(event)
        if event.get("event") != "heartbeat":
            self._emit(event)

    def _emit(self, event: dict[str, Any]) -> None:
        if self.on_event is not None:
            try:
                self.on_event(event)
            except Exception:  # a display problem must never stop the study
                pass


def record_lost_run(
    db: Path, run_id: str, session_id: int | None, reason: str
) -> tuple[str, int | None, tuple[float, float, int] | None]:
    """Mark the run failed with ``reason`` if this session's attempt of it is still running.

    Done on a plain SQLite connection, not a :class:`~es_bench.protocols.store.Store`: opening
    a ``Store`` reads the file's header with an ordinary ``open()``, and closing that file in a
    process that holds another connection to the store (the master holds the runner's) drops
    that process's SQLite locks, so a worker closing its store then deletes the WAL under the
    master's feet. The statements are those of ``Store.fail_run``, guarded the same way.

    Returns:
        The run's status afterwards, the attempt it marked failed (None if none), and for a run
        that turned out finished its ``(final return, seconds, timesteps)``.
    """
    conn = sqlite3.connect(db, timeout=60.0, isolation_level=None)
    try:
        conn.execute("BEGIN IMMEDIATE")
        try:
            status, attempts, owner = conn.execute(
                "SELECT status, attempts, session_id FROM runs WHERE run_id = ?", (run_id,)
            ).fetchone()
            attempt = None
            if status == "running" and owner == session_id:
                attempt = int(attempts)
                conn.execute(
                    "UPDATE runs SET status='failed', finished_at=?, error=? WHERE run_id=?",
                    (time.time(), reason, run_id),
                )
                status = "failed"
            final = conn.execute(
                "SELECT final_return_mean, seconds, timesteps FROM final WHERE run_id = ?", (run_id,)
            ).fetchone()
            conn.execute("COMMIT")
        except BaseException:
            conn.execute("ROLLBACK")
            raise
    finally:
        conn.close()
    if status == "finished" and final is not None:
        return status, int(attempts), (float(final[0]), float(final[1]), int(final[2]))
    return status, attempt, None


__all__ = ["WorkerPool", "record_lost_run", "retry_event", "should_retry"]
