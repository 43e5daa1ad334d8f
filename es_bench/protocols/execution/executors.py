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

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from es_bench.protocols.execution.faults import FaultSettings
from es_bench.protocols.execution.ray_executor import RayExecutor
from es_bench.protocols.execution.single_run import RunOutcome, execute_run
from es_bench.protocols.execution.threads import set_threads
from es_bench.protocols.execution.worker_pool import WorkerPool, retry_event, should_retry
from es_bench.protocols.study.plan import RunSpec

EventFn = Callable[[dict[str, Any]], None]


class LocalExecutor:
    """Run on this machine, ``jobs`` runs at a time.

    Args:
        jobs: Parallel runs. 1 runs in this process (no start-up cost per run; a hang is
            broken by the run's watchdog, but a crash of the process ends the session).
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
        if self.jobs == 1 or len(specs) == 1:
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
            outcome = execute_run(spec, run_dir, session_id, on_event, faults=self.faults)
            if not should_retry(outcome, tries, self.faults.max_attempts):
                return outcome
            if on_event is not None:
                on_event(retry_event(outcome, tries, self.faults.max_attempts))
            tries += 1


def make_executor(
    kind: str,
    jobs: int | None,
    threads_per_run: int,
    address: str | None = None,
    faults: FaultSettings | None = None,
) -> Any:
    """The executor ``kind``: ``"local"`` (:class:`LocalExecutor`) or ``"ray"`` (:class:`RayExecutor`).

    ``faults`` (default: :meth:`FaultSettings.from_env`) applies to the local executor; Ray
    tasks read the same environment variables.
    """
    if kind == "ray":
        return RayExecutor(jobs, threads_per_run, address)
    return LocalExecutor(jobs or 1, threads_per_run, faults)
