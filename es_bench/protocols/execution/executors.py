"""Executors: where runs execute.

``local`` runs them in this process (``jobs: 1``) or in a pool of ``jobs`` spawned worker
processes, each run writing its own results into the store.

Worker processes are tied to the parent's life (Linux ``PR_SET_PDEATHSIG``): a ``kill -9`` of
``es-bench run`` takes its workers down with it, so no orphan keeps writing while a rerun
redoes its run. Progress events from the workers come back over a queue.
"""

from __future__ import annotations

import ctypes
import multiprocessing as mp
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from es_bench.protocols.execution.ray_executor import RayExecutor
from es_bench.protocols.execution.single_run import RunOutcome, execute_run
from es_bench.protocols.execution.threads import set_threads
from es_bench.protocols.study.plan import RunSpec

EventFn = Callable[[dict[str, Any]], None]

_QUEUE: Any = None


def _die_with_parent() -> None:
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):  # not Linux: workers may outlive a killed parent
        pass


def _init_worker(threads: int, queue: Any) -> None:
    global _QUEUE
    _die_with_parent()
    _QUEUE = queue
    set_threads(threads)


def _put(event: dict[str, Any]) -> None:
    if _QUEUE is not None:
        _QUEUE.put(event)


def _worker_run(spec: RunSpec, run_dir: str, session_id: int | None) -> RunOutcome:
    return execute_run(spec, run_dir, session_id, _put)


class LocalExecutor:
    """Run on this machine, ``jobs`` runs at a time.

    Args:
        jobs: Parallel runs. 1 runs in this process (no start-up cost per run).
        threads_per_run: torch threads per run.
    """

    def __init__(self, jobs: int = 1, threads_per_run: int = 1) -> None:
        self.jobs = jobs
        self.threads_per_run = threads_per_run

    def run(
        self,
        specs: Sequence[RunSpec],
        run_dir: str | Path,
        session_id: int | None,
        on_event: EventFn | None = None,
    ) -> Iterator[RunOutcome]:
        """Execute ``specs`` and yield each outcome as it finishes."""
        if not specs:
            return
        if self.jobs == 1 or len(specs) == 1:
            set_threads(self.threads_per_run)
            for spec in specs:
                yield execute_run(spec, run_dir, session_id, on_event)
            return
        yield from self._pool(specs, str(run_dir), session_id, on_event)

    def _pool(
        self,
        specs: Sequence[RunSpec],
        run_dir: str,
        session_id: int | None,
        on_event: EventFn | None,
    ) -> Iterator[RunOutcome]:
        ctx = mp.get_context("spawn")
        queue = ctx.Queue()
        drain = threading.Thread(target=_drain, args=(queue, on_event), daemon=True)
        drain.start()
        pool = ProcessPoolExecutor(
            max_workers=min(self.jobs, len(specs)),
            mp_context=ctx,
            initializer=_init_worker,
            initargs=(self.threads_per_run, queue),
        )
        interrupted = False
        try:
            futures = {pool.submit(_worker_run, s, run_dir, session_id): s for s in specs}
            for fut in as_completed(futures):
                spec = futures[fut]
                try:
                    yield fut.result()
                except BrokenProcessPool:
                    yield RunOutcome(
                        spec.run_id,
                        spec.label,
                        "failed",
                        error="its worker process died (out of memory, or killed)",
                    )
        except BaseException:  # Ctrl-C, or the consumer stopped: do not wait for the runs
            interrupted = True
            for proc in list(getattr(pool, "_processes", {}).values()):
                proc.kill()  # their runs stay 'running' and are redone by the next run
            raise
        finally:
            pool.shutdown(wait=not interrupted, cancel_futures=True)
            queue.put(None)
            drain.join(timeout=5)


def _drain(queue: Any, on_event: EventFn | None) -> None:
    while True:
        event = queue.get()
        if event is None:
            return
        if on_event is not None:
            try:
                on_event(event)
            except Exception:  # a display problem must never stop the study
                pass


def make_executor(kind: str, jobs: int | None, threads_per_run: int, address: str | None = None) -> Any:
    """The executor ``kind``: ``"local"`` (:class:`LocalExecutor`) or ``"ray"`` (:class:`RayExecutor`)."""
    if kind == "ray":
        return RayExecutor(jobs, threads_per_run, address)
    return LocalExecutor(jobs or 1, threads_per_run)
