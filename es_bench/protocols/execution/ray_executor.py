"""Executor ``ray``: the runs of a protocol as Ray tasks, on one machine or a cluster.

``es-bench run PROTOCOL --executor ray [--address ADDRESS]`` uses :class:`RayExecutor` instead
of the local executor; everything else is unchanged:

* **one writer**: only the driver (the ``es-bench run`` process) opens the SQLite store. A Ray
  task runs :func:`~es_bench.protocols.execution.single_run.execute_run` exactly as the local executor does,
  but with a stand-in store that relays every write (evaluation rows as they happen, then the
  final row + thresholds, or the failure) to the driver through a Ray queue, and with a
  scratch run directory whose files (``models/<run_id>.zip``) come back to the driver. Nodes
  need no shared filesystem;
* **resume semantics**: the driver claims each run in the store (a new attempt) right before
  submitting it, writes the relayed rows under that attempt, and marks the run finished or
  failed. A driver killed mid-way leaves claimed runs ``running``; the next ``es-bench run``
  redoes every run that is not ``finished``, as with the local executor;
* **CPU requests**: each run asks Ray for ``threads_per_run`` CPUs (its torch threads), so Ray
  packs as many runs per node as fit. At most ``jobs`` runs are in flight (default: the
  cluster's CPUs / ``threads_per_run``);
* **lost workers**: a run whose Ray worker dies (node lost, out of memory) is claimed again
  (a new attempt: the dead attempt's rows are dropped) and resubmitted, ``retries`` times;
  then it is marked failed, and the next ``es-bench run`` retries it.

Ray is optional (``pip install 'es-bench[ray]'``); without it, asking for this executor raises
a one-line install hint.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import warnings
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from es_bench.errors import EsBenchError, bad_value, missing_dependency
from es_bench.protocols.execution.single_run import RunOutcome, execute_run
from es_bench.protocols.execution.threads import set_threads
from es_bench.protocols.store import CurvePoint, FinalMetrics, StaleAttemptError, Store, ThresholdRecord
from es_bench.protocols.study.plan import RunSpec

EventFn = Callable[[dict[str, Any]], None]

NEEDED_FOR = "es-bench run --executor ray"


def import_ray() -> Any:
    """Import Ray, or raise a one-line ``MissingDependencyError`` with the install hint."""
    try:
        import ray
    except ImportError:
        raise missing_dependency("ray", "ray", NEEDED_FOR) from None
    return ray


def connect(ray: Any, address: str | None) -> bool:
    """Initialise Ray (unless it already is); return whether this call started it.

    Raises:
        EsBenchError: If the cluster at ``address`` cannot be reached.
    """
    if ray.is_initialized():
        return False
    try:
        ray.init(address=address, include_dashboard=False, logging_level="warning")
    except (ConnectionError, RuntimeError, ValueError) as exc:
        where = address or "RAY_ADDRESS / the `ray start` instance of this machine"
        raise EsBenchError(
            f"cannot connect to the Ray cluster at {where}: {' '.join(str(exc).split())[:200]}; "
            "start one with `ray start --head` or fix --address"
        ) from None
    return True


# ---------------------------------------------------------------------- task side


@dataclass
class _Relayed:
    """What a run's task hands back: its last store write and the files it made."""

    finish: tuple[FinalMetrics, list[ThresholdRecord]] | None = None
    fail: str | None = None
    files: dict[str, bytes] = field(default_factory=dict)


class RelayStore:
    """Stands in for :class:`~es_bench.protocols.store.Store` inside a Ray task.

    The driver has already claimed the run: :meth:`claim_run` returns that attempt. Evaluation
    rows go to the driver through ``queue`` as they are made; the final write is kept for the
    task's return value.

    Args:
        queue: A ``ray.util.queue.Queue`` the driver drains.
        attempt: The attempt the driver claimed.
        relayed: Where the final write is kept.
    """

    def __init__(self, queue: Any, attempt: int, relayed: _Relayed) -> None:
        self.queue = queue
        self.attempt = attempt
        self.relayed = relayed

    def claim_run(self, run_id: str, session_id: int | None) -> int:
        """Return the attempt the driver claimed."""
        return self.attempt

    def add_eval(self, run_id: str, attempt: int, point: CurvePoint) -> None:
        """Send one evaluation row to the driver."""
        self.queue.put(("eval", run_id, attempt, point))

    def finish_run(
        self, run_id: str, attempt: int, final: FinalMetrics, thresholds: Sequence[ThresholdRecord]
    ) -> None:
        """Keep the final row and thresholds for the driver."""
        self.relayed.finish = (final, list(thresholds))

    def fail_run(self, run_id: str, attempt: int, error: str) -> None:
        """Keep the failure for the driver."""
        self.relayed.fail = error

    def close(self) -> None:
        """Nothing to close."""


def run_task(
    spec: RunSpec, attempt: int, session_id: int | None, queue: Any, threads: int
) -> tuple[Any, _Relayed]:
    """Body of the Ray task of one run: ``execute_run`` with a relaying store and a scratch run dir.

    Returns:
        The run's :class:`RunOutcome` and what it wrote.
    """
    set_threads(threads)
    queue.put(("worker", spec.run_id, os.getpid()))
    relayed = _Relayed()
    store = RelayStore(queue, attempt, relayed)

    def progress(event: dict[str, Any]) -> None:
        queue.put(("event", event))

    scratch = Path(tempfile.mkdtemp(prefix=f"es-bench-{spec.run_id}-"))
    try:
        outcome = execute_run(spec, scratch, session_id, progress, store=store)
        for path in sorted(scratch.rglob("*")):
            if path.is_file():
                relayed.files[path.relative_to(scratch).as_posix()] = path.read_bytes()
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return outcome, relayed


# ---------------------------------------------------------------------- driver side


@dataclass
class _InFlight:
    spec: RunSpec
    attempt: int
    tries: int = 0


class RayExecutor:
    """Run a protocol's runs as Ray tasks; the driver writes every result.

    Same interface as :class:`~es_bench.protocols.execution.executors.LocalExecutor`.

    Args:
        jobs: Most runs in flight at once (``None``: the cluster's CPUs / ``threads_per_run``).
        threads_per_run: torch threads per run, and the CPUs each run asks Ray for.
        address: Ray cluster address (``None``: ``RAY_ADDRESS``, else a ``ray start``
            instance on this machine, else a new local instance). Ignored when Ray is
            already initialised in this process.
        retries: Resubmissions of a run whose Ray worker died.

    Raises:
        MissingDependencyError: If Ray is not installed.
        ConfigError: For invalid arguments.
    """

    def __init__(
        self,
        jobs: int | None = None,
        threads_per_run: int = 1,
        address: str | None = None,
        retries: int = 1,
    ) -> None:
        if jobs is not None and (not isinstance(jobs, int) or jobs < 1):
            raise bad_value("jobs", jobs, "use an integer >= 1, or None (as many as the cluster fits)")
        if not isinstance(threads_per_run, int) or threads_per_run < 1:
            raise bad_value("threads_per_run", threads_per_run, "use an integer >= 1")
        if not isinstance(retries, int) or retries < 0:
            raise bad_value("retries", retries, "use an integer >= 0")
        import_ray()  # fail before any run is claimed
        self.jobs = jobs
        self.threads_per_run = threads_per_run
        self.address = address
        self.retries = retries
        #: Process id of the Ray worker running each run (for monitoring and fault injection).
        self.worker_pids: dict[str, int] = {}

    def run(
        self,
        specs: Sequence[RunSpec],
        run_dir: str | Path,
        session_id: int | None,
        on_event: EventFn | None = None,
    ) -> Iterator[RunOutcome]:
        """Execute ``specs`` on Ray and yield each outcome as it is recorded."""
        if not specs:
            return
        ray = import_ray()
        from ray.util.queue import Queue

        started = connect(ray, self.address)
        run_dir = Path(run_dir)
        store = Store(run_dir)
        queue = Queue(actor_options={"num_cpus": 0})
        task = ray.remote(run_task).options(num_cpus=self.threads_per_run, max_retries=0)
        cap = self.jobs
        if cap is None:
            cap = max(1, int(ray.cluster_resources().get("CPU", 1) // self.threads_per_run))
        largest = max((n["Resources"].get("CPU", 0.0) for n in ray.nodes() if n.get("Alive")), default=0.0)
        if largest < self.threads_per_run:
            warnings.warn(
                f"each run asks Ray for {self.threads_per_run} CPUs but the largest node has "
                f"{largest:g}: runs wait until such a node joins; lower executor.threads_per_run",
                RuntimeWarning,
                stacklevel=2,
            )
        todo = deque(specs)
        inflight: dict[Any, _InFlight] = {}
        try:
            while todo or inflight:
                while todo and len(inflight) < cap:
                    spec = todo.popleft()
                    try:
                        attempt = store.claim_run(spec.run_id, session_id)
                    except StaleAttemptError:
                        yield RunOutcome(spec.run_id, spec.label, "skipped")
                        continue
                    ref = task.remote(spec, attempt, session_id, queue, self.threads_per_run)
                    inflight[ref] = _InFlight(spec, attempt)
                ready, _ = ray.wait(list(inflight), num_returns=1, timeout=0.25)
                self._drain(queue, store, on_event)
                for ref in ready:
                    item = inflight.pop(ref)
                    outcome = self._collect(ray, ref, item, store, queue, run_dir, session_id, on_event)
                    if outcome is None:  # resubmitted
                        new_ref = task.remote(
                            item.spec, item.attempt, session_id, queue, self.threads_per_run
                        )
                        inflight[new_ref] = item
                        continue
                    yield outcome
        finally:
            for ref in inflight:
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # already finished or gone
                    pass
            try:
                ray.kill(queue.actor)
            except Exception:
                pass
            store.close()
            if started:
                ray.shutdown()

    def _collect(
        self,
        ray: Any,
        ref: Any,
        item: _InFlight,
        store: Store,
        queue: Any,
        run_dir: Path,
        session_id: int | None,
        on_event: EventFn | None,
    ) -> RunOutcome | None:
        """Record a finished task; ``None`` when the run was claimed again for a resubmission."""
        spec = item.spec
        try:
            outcome, relayed = ray.get(ref)
        except (ray.exceptions.RayTaskError, ray.exceptions.RayError) as err:
            self._drain(queue, store, on_event)  # the dead attempt's rows: dropped by a new claim
            reason = " ".join(str(err).split())[:300]
            if item.tries < self.retries and not isinstance(err, ray.exceptions.RayTaskError):
                item.tries += 1
                item.attempt = store.claim_run(spec.run_id, session_id)
                return None
            message = f"its Ray task died ({type(err).__name__}: {reason})"
            store.fail_run(spec.run_id, item.attempt, message)
            return RunOutcome(spec.run_id, spec.label, "failed", error=message)
        self._drain(queue, store, on_event)  # every row the task sent is in the queue by now
        try:
            for rel, data in relayed.files.items():
                path = run_dir / rel
                path.parent.mkdir(parents=True, exist_ok=True)
                tmp = path.with_name(path.name + ".part")
                tmp.write_bytes(data)
                os.replace(tmp, path)
            if relayed.finish is not None:
                final, thresholds = relayed.finish
                store.finish_run(spec.run_id, item.attempt, final, thresholds)
            elif relayed.fail is not None:
                store.fail_run(spec.run_id, item.attempt, relayed.fail)
        except StaleAttemptError:
            return RunOutcome(spec.run_id, spec.label, "skipped")
        return outcome

    def _drain(self, queue: Any, store: Store, on_event: EventFn | None) -> None:
        """Write the relayed evaluation rows; forward progress events."""
        while True:
            try:
                items = queue.get_nowait_batch(max(queue.qsize(), 1))
            except Exception:  # empty
                return
            if not items:
                return
            for item in items:
                if item[0] == "eval":
                    _, run_id, attempt, point = item
                    try:
                        store.add_eval(run_id, attempt, point)
                    except StaleAttemptError:  # a dead attempt's row
                        pass
                elif item[0] == "worker":
                    self.worker_pids[item[1]] = item[2]
                elif on_event is not None:
                    try:
                        on_event(item[1])
                    except Exception:  # a display problem must never stop the study
                        pass


__all__ = ["NEEDED_FOR", "RayExecutor", "RelayStore", "connect", "import_ray", "run_task"]
