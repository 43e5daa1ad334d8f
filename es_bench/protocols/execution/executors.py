"""Executors: where runs execute.

``local`` runs them in this process (``jobs: 1``) or in ``jobs`` spawned worker processes
(:class:`~es_bench.protocols.execution.worker_pool.WorkerPool`: a worker that dies or hangs
fails its own run only), each run writing its own results into the store. Either way a failed
run is tried again, up to ``max_attempts`` tries of
:class:`~es_bench.protocols.execution.faults.FaultSettings`, unless its error is one a retry
would repeat; a retry resumes from the run's checkpoint when it has one.

Worker processes are tied to the parent's life (Linux ``PR_SET_PDEATHSIG``): a ``kill -9`` of
``es-bench run`` takes its workers down with it, so no orphan keeps writing while a rerun
redoes its run. Progress events from the workers come back over each worker's pipe.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from es_bench.protocols.execution.faults import FaultSettings
from es_bench.protocols.execution.ray_executor import RayExecutor
from es_bench.protocols.execution.single_run import RunOutcome, execute_run
from es_bench.protocols.execution.threads import set_threads
from es_bench.protocols.execution.worker_pool import WorkerPool, record_lost_run, retry_event, should_retry
from es_bench.protocols.store import store_path
from es_bench.protocols.study.plan import RunSpec

EventFn = Callable[[dict[str, Any]], None]
#: The exit code of an ``es-bench run`` stopped by a run that ignored its watchdog (1: runs failed).
EXIT_STUCK = 1


class LocalExecutor:
    """Run on this machine, ``jobs`` runs at a time.

    Args:
        jobs: Parallel runs. 1 runs in this process (no start-up cost per run; a hang is
            broken by the run's watchdog, but a crash of the process ends the session, and so
            does a hang that ignores the watchdog: :func:`give_up_on`).
        threads_per_run: torch threads per run.
        faults: Timeouts, attempts and checkpoints (default: :meth:`FaultSettings.from_env`).
    """

    def __init__(self, jobs: int = 1, threads_per_run: int = 1, faults: FaultSettings | None = None) -> None:
        self.jobs = jobs
        self.threads_per_run = threads_per_run
        self.faults = FaultSettings.from_env() if faults is None else faults

    def run(
        self,
        specs: Sequence[RunSpec],
        run_dir: str | Path,
        session_id: int | None,
        on_event: EventFn | None = None,
    ) -> Iterator[RunOutcome]:
        """Execute ``specs`` and yield each run's last outcome as it finishes."""
        if not specs:
            return
        if self.jobs == 1:  # more: a pool even for one run, which its worker process contains
            set_threads(self.threads_per_run)
            for spec in specs:
                yield self._in_process(spec, run_dir, session_id, on_event)
            return
        pool = WorkerPool(self.jobs, self.threads_per_run, self.faults, on_event)
        yield from pool.run(specs, run_dir, session_id)

    def _in_process(
        self, spec: RunSpec, run_dir: str | Path, session_id: int | None, on_event: EventFn | None
    ) -> RunOutcome:
        """Run ``spec`` here, trying again while it fails in a way a retry may fix."""
        tries = 1
        while True:
            stuck = give_up_on(spec, run_dir, session_id)
            outcome = execute_run(spec, run_dir, session_id, on_event, faults=self.faults, on_stuck=stuck)
            if not should_retry(outcome, tries, self.faults.max_attempts):
                return outcome
            if on_event is not None:
                on_event(retry_event(outcome, tries, self.faults.max_attempts))
            tries += 1


def give_up_on(spec: RunSpec, run_dir: str | Path, session_id: int | None) -> Callable[[str], None]:
    """What an in-process run's watchdog does when the run ignores it: fail the run, end the process.

    The run holds this process's main thread for good (an env that swallows the watchdog's
    exception, or is stuck where no signal reaches), so nothing else can run here: the run is
    marked failed in the store (finished runs are kept), one line says why on stderr, and the
    process exits with :data:`EXIT_STUCK`. With ``--jobs 2`` or more the run's worker process is
    killed instead and the other runs go on.
    """

    def stuck(reason: str) -> None:
        message = (
            f"{spec.label}: {reason}; it is marked failed and this es-bench run stops (--jobs 1 runs "
            "in this process): fix the env, or rerun with --jobs 2, whose worker processes contain "
            "such a hang"
        )
        try:
            record_lost_run(store_path(run_dir), spec.run_id, session_id, message)
        finally:
            print(f"es-bench: error: {message}", file=sys.stderr, flush=True)
            os._exit(EXIT_STUCK)

    return stuck


def make_executor(
    kind: str,
    jobs: int | None,
    threads_per_run: int,
    address: str | None = None,
    faults: FaultSettings | None = None,
) -> Any:
    """The executor ``kind``: ``"local"`` (:class:`LocalExecutor`) or ``"ray"`` (:class:`RayExecutor`).

    ``faults`` (default: :meth:`FaultSettings.from_env`; ``es-bench run`` gives
    :meth:`FaultSettings.from_protocol`) applies to the local executor; Ray tasks read the
    environment variables alone.
    """
    if kind == "ray":
        return RayExecutor(jobs, threads_per_run, address)
    return LocalExecutor(jobs or 1, threads_per_run, faults)
