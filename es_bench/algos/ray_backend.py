"""``ESAlgo(backend="ray")``: the population evaluated by long-lived Ray actors (one machine or a cluster).

The seeds-only protocol of Salimans et al. (2017), as in the processes backend: every actor
(:class:`~es_bench.algos.ray_worker.RayESWorker`) holds its own environment lanes, built from the
same :class:`~es_bench.algos.backend_base.WorkerSetup` recipe, and a replica of the strategy. Per
generation the driver sends each actor the noise seeds, the episode seeds, the observation
mean/var and its slice bounds; the actor rebuilds its candidates, evaluates them and returns
each candidate's returns and lengths plus observation moments; then the driver sends the fitness
vector and every replica applies the master's update. Parameters travel only in full-state
syncs: once per actor at the start, and again for an actor that Ray restarted or whose replica
is out of step (each evaluation carries the master's fingerprint). The update needs the whole
generation's noise: the driver builds it in a thread while the actors evaluate (NumPy releases
the GIL), and each replica reuses the rows of its own slice and builds the others' in a thread
once its slice is done, while it waits for the slowest actor and the driver.
:attr:`RayBackend.comm` counts the bytes (pickled payloads, without Ray's own task framing).

Same seed, same result: a candidate's rollout depends only on the master's parameters, its
noise seed and the episode seeds, slices are concatenated in candidate order and the driver
merges the per-candidate observation moments exactly as the local backends do, so the result is
bit-for-bit that of the serial and processes backends, whatever the number of actors and
wherever a slice ran.

Fault tolerance (:mod:`es_bench.algos.ray_pool`): when an actor dies mid-generation
(``RayActorError``), its slice is re-run at once on a live actor (any actor can evaluate any
slice); the dead actor is probed until Ray has restarted it, receives the state again and takes
its share from the next generation on. No generation is lost and the results are unchanged.

Ray is optional (``pip install 'es-bench[ray]'``) and imported only when a backend is built.
:class:`RayBackend` uses the running Ray instance (``ray.init(...)`` before ``learn``), else
connects to ``address`` / ``RAY_ADDRESS`` / a ``ray start`` instance on this machine, else starts
a local one, which later backends of the process reuse and which stops when the process exits
(or at ``ray.shutdown()``). Its options are ``ESAlgo(backend_kwargs=...)``.
"""

from __future__ import annotations

import pickle
import threading
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from es_bench.algos.backend_base import Backend, WorkerSetup
from es_bench.algos.ray_pool import ActorPool, ActorSlot
from es_bench.algos.ray_worker import StaleReplicaError, import_ray
from es_bench.algos.rollouts import EvalTask, PopulationResult, Pulse
from es_bench.algos.strategy import Ask, AskTellStrategy, SharedNoiseStrategy
from es_bench.errors import EsBenchError, bad_value

#: Arguments up to this size are sent inside the task (Ray inlines them); larger ones are put
#: once in the object store and read from there (one copy per node).
INLINE_BYTES = 100_000


@dataclass
class CommStats:
    """Bytes the driver exchanged with the actors (pickled payload sizes).

    Objects put once into the object store (a large generation payload, the full state of a
    sync) are counted once per actor that reads them: an upper bound, reached on a cluster with
    one actor per node (actors on one node share one copy).

    Attributes:
        generations: Generations evaluated.
        to_workers: Bytes sent to the actors per generation (noise and episode seeds,
            observation mean/var, slice bounds and master fingerprint, then the fitness vector).
        from_workers: Bytes of the results the actors sent back.
        sync_bytes: Bytes of full strategy states sent (the first sync and re-syncs).
        syncs: Number of full states sent (per actor).
        reruns: Slices re-run because their actor died or its replica was stale.
        dropped_workers: Actors that could not be restarted and were dropped.
        last_to_workers: ``to_workers`` of the last generation.
        last_from_workers: ``from_workers`` of the last generation.
    """

    generations: int = 0
    to_workers: int = 0
    from_workers: int = 0
    sync_bytes: int = 0
    syncs: int = 0
    reruns: int = 0
    dropped_workers: int = 0
    last_to_workers: int = 0
    last_from_workers: int = 0

    def per_generation(self) -> dict[str, float]:
        """Mean bytes per generation: ``{"to_workers", "from_workers", "total"}``."""
        n = max(self.generations, 1)
        return {
            "to_workers": self.to_workers / n,
            "from_workers": self.from_workers / n,
            "total": (self.to_workers + self.from_workers) / n,
        }


def nbytes(obj: Any) -> int:
    """Pickled size of ``obj`` (protocol 5, as Ray's serializer ships it, without its framing)."""
    return len(pickle.dumps(obj, protocol=5))


@dataclass
class _Pending:
    slice_index: int
    slot: ActorSlot
    failures: int = 0
    history: list[str] = field(default_factory=list)


def _number(options: Mapping[str, Any], key: str, minimum: float, fix: str, integer: bool = False) -> None:
    if key not in options:
        return
    value = options[key]
    kinds = (int, np.integer) if integer else (int, float, np.integer, np.floating)
    if not isinstance(value, kinds) or isinstance(value, bool) or not value >= minimum:
        raise bad_value(key, value, fix)


class RayBackend(Backend):
    """Split the population across Ray actors, each with its own lanes and strategy replica.

    Args:
        strategy: The master strategy.
        setup: Worker setup (env recipe, forward spec, settings), as for the processes backend.
        n_workers: Number of actors (``None``: the cluster's CPUs / ``num_cpus_per_worker``),
            capped at the population size.
        address: Ray address to connect to when Ray is not initialised yet (``None``:
            ``RAY_ADDRESS``, else a ``ray start`` instance on this machine, else a new local one).
        num_cpus_per_worker: CPUs each actor requests from Ray's scheduler.
        max_restarts: Ray restarts per actor (``-1``: unlimited).
        max_slice_failures: A slice whose actor dies this many times in one generation stops
            training with an error (a crash loop rather than a lost worker).
        recovery_timeout_s: How long to wait for a restarted actor when no actor is alive.
        startup_timeout_s: How long to wait for the actors to start. Actors the cluster cannot
            place by then (not enough free CPUs) join when they start; meanwhile the others
            evaluate their slices. If none has started, construction fails.
        scheduling_strategy: Ray scheduling strategy of the actors (``"SPREAD"``: one per node
            first).

    Raises:
        MissingDependencyError: If Ray is not installed.
        ConfigError: For invalid options.
    """

    name = "ray"
    has_replicas = True
    options = (
        "address",
        "num_cpus_per_worker",
        "max_restarts",
        "max_slice_failures",
        "recovery_timeout_s",
        "startup_timeout_s",
        "scheduling_strategy",
    )

    @classmethod
    def check_options(cls, options: Mapping[str, Any]) -> dict[str, Any]:
        """Check option names and values (without importing Ray)."""
        options = super().check_options(options)
        _number(options, "num_cpus_per_worker", 1e-9, "use a number > 0")
        _number(options, "max_restarts", -1, "use an integer >= 0, or -1 for unlimited", integer=True)
        _number(options, "max_slice_failures", 1, "use an integer >= 1", integer=True)
        _number(options, "recovery_timeout_s", 0, "use a number of seconds >= 0")
        _number(options, "startup_timeout_s", 0, "use a number of seconds >= 0")
        address = options.get("address")
        if address is not None and not isinstance(address, str):
            raise bad_value("address", address, "use a Ray address such as 'HOST:6379', 'auto' or None")
        return options

    def __init__(
        self,
        strategy: AskTellStrategy,
        setup: WorkerSetup,
        n_workers: int | None = None,
        *,
        address: str | None = None,
        num_cpus_per_worker: float = 1.0,
        max_restarts: int = -1,
        max_slice_failures: int = 5,
        recovery_timeout_s: float = 300.0,
        startup_timeout_s: float = 60.0,
        scheduling_strategy: Any = "SPREAD",
    ) -> None:
        self.check_options({
            "address": address, "num_cpus_per_worker": num_cpus_per_worker,
            "max_restarts": max_restarts, "max_slice_failures": max_slice_failures,
            "recovery_timeout_s": recovery_timeout_s, "startup_timeout_s": startup_timeout_s,
        })
        ray = import_ray()
        super().__init__(strategy, n_workers)
        self.max_slice_failures = int(max_slice_failures)
        self._ray = ray
        if not ray.is_initialized():
            try:
                ray.init(address=address, include_dashboard=False, logging_level="warning")
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise EsBenchError(
                    f"cannot connect to the Ray cluster at {address or 'RAY_ADDRESS'}: "
                    f"{' '.join(str(exc).split())[:200]}; start one with `ray start --head` or fix "
                    "the address (backend_kwargs={'address': ...} or RAY_ADDRESS)"
                ) from None
        cpus = float(num_cpus_per_worker)
        if n_workers is None:
            n_workers = max(1, int(ray.cluster_resources().get("CPU", 1) // cpus))
        if not isinstance(n_workers, int) or isinstance(n_workers, bool) or n_workers < 1:
            raise bad_value("n_workers", n_workers, "use an integer >= 1 or None (all of the cluster's CPUs)")
        self.n_workers = min(n_workers, setup.population_size)
        self.slices = [
            (int(s[0]), int(s[-1]) + 1)
            for s in np.array_split(np.arange(setup.population_size), self.n_workers)
            if s.size
        ]
        self.pool = ActorPool(
            ray, setup, len(self.slices), num_cpus=cpus, max_restarts=int(max_restarts),
            scheduling_strategy=scheduling_strategy, recovery_timeout_s=float(recovery_timeout_s),
        )
        self.comm = CommStats()
        self._payload: Any = None
        self._payload_bytes = 0
        self._eval_fp: int | None = None
        #: Called as ``on_submitted(backend)`` once a generation's slices are submitted (a hook
        #: for fault-injection tests and monitoring; ``None``: nothing).
        self.on_submitted: Callable[[RayBackend], None] | None = None
        self.pool.await_startup(float(startup_timeout_s))
        self.sync(strategy)

    # ------------------------------------------------------------------ introspection
    @property
    def actors(self) -> list[Any]:
        """Handles of the actors still in use (for fault-injection tests and monitoring)."""
        return [s.handle for s in self.pool.slots]

    def actor_pids(self) -> list[int]:
        """Process ids of the actors still in use (blocks until each answers)."""
        return list(self._ray.get([s.handle.pid.remote() for s in self.pool.slots]))

    # ------------------------------------------------------------------ replicas
    def _push_state(self, strategy: AskTellStrategy) -> None:
        """Broadcast the full state through the object store (actors still starting get it when they join)."""
        state = (type(strategy), strategy.state_dict())
        ref = self._ray.put(state)
        size = nbytes(state)
        fp = strategy.fingerprint()
        for slot in self.pool.slots:
            if not slot.healthy:
                slot.synced_fp = None
                continue
            slot.handle.sync.remote(ref)
            slot.synced_fp = fp
            self.comm.sync_bytes += size
            self.comm.syncs += 1

    def _resync(self, slot: ActorSlot, state_ref: list[Any], fp: int) -> None:
        """Queue a full sync ahead of the slot's next task (the state is put once per generation)."""
        if state_ref[0] is None:
            state = (type(self.strategy), self.strategy.state_dict())
            state_ref[0] = self._ray.put(state)
            state_ref[1] = nbytes(state)
        slot.handle.sync.remote(state_ref[0])
        slot.synced_fp = fp
        self.comm.sync_bytes += state_ref[1]
        self.comm.syncs += 1

    # ------------------------------------------------------------------ generation
    def _submit(self, pending: dict[Any, _Pending], item: _Pending, fp: int, state_ref: list[Any]) -> None:
        slot = item.slot
        if slot.synced_fp != fp:
            self._resync(slot, state_ref, fp)
        start, stop = self.slices[item.slice_index]
        ref = slot.handle.evaluate.remote(self._payload, fp, start, stop)
        slot.tasks += 1
        self.comm.last_to_workers += self._payload_bytes + nbytes((fp, start, stop))
        pending[ref] = item

    def _fail(self, item: _Pending, what: str) -> None:
        item.failures += 1
        item.history.append(what)
        if item.failures >= self.max_slice_failures:
            start, stop = self.slices[item.slice_index]
            raise EsBenchError(
                f"candidates {start}..{stop - 1} killed their Ray worker {item.failures} times in "
                f"one generation ({'; '.join(item.history)}); the environment or policy crashes "
                "the process: try backend='serial' to see the error"
            )

    def evaluate(self, ask: Ask, task: EvalTask, pulse: Pulse | None = None) -> PopulationResult:
        """Evaluate every slice on the actors (re-running the slices of dead actors) and join them.

        ``pulse`` gets the env steps of the slices returned so far as each slice returns (not
        from inside a slice: the actors report nothing while they play).
        """
        fp = self.strategy.fingerprint()
        self._eval_fp = fp
        self._payload, self._payload_bytes = self._by_value_or_ref((ask, task))
        self.comm.last_to_workers = 0
        self.comm.last_from_workers = 0
        pool = self.pool
        pool.poll(block=False)
        for slot in pool.slots:
            slot.tasks = 0
        state_ref: list[Any] = [None, 0]
        pending: dict[Any, _Pending] = {}
        for i in range(len(self.slices)):
            healthy = pool.healthy()
            slot = healthy[i % len(healthy)] if healthy else pool.pick()
            self._submit(pending, _Pending(i, slot), fp, state_ref)
        if self.on_submitted is not None:
            self.on_submitted(self)
        # While the actors evaluate, build the generation's noise for the master's update
        # (cached in the strategy): otherwise the driver does it after the evaluation.
        prefetch = None
        if isinstance(self.strategy, SharedNoiseStrategy):
            prefetch = threading.Thread(target=self._prefetch_noise, args=(ask,), daemon=True)
            prefetch.start()
        try:
            parts = self._gather(pending, fp, state_ref, pulse)
        finally:
            if prefetch is not None:
                prefetch.join()
        self.comm.generations += 1
        self.comm.dropped_workers = pool.dropped
        self.comm.to_workers += self.comm.last_to_workers
        self.comm.from_workers += self.comm.last_from_workers
        return PopulationResult.concatenate(parts)  # type: ignore[arg-type]

    def _prefetch_noise(self, ask: Ask) -> None:
        try:
            self.strategy.noise(ask)  # type: ignore[attr-defined]
        except Exception:  # the update rebuilds it (and reports any error) itself
            pass

    def _gather(
        self, pending: dict[Any, _Pending], fp: int, state_ref: list[Any], pulse: Pulse | None = None
    ) -> list[PopulationResult | None]:
        """Collect the slices' results, re-running those whose actor died or was stale."""
        ray = self._ray
        parts: list[PopulationResult | None] = [None] * len(self.slices)
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            item = pending.pop(ref)
            slot = item.slot
            slot.tasks -= 1
            try:
                result = ray.get(ref)
            except ray.exceptions.RayTaskError as err:
                cause = getattr(err, "cause", None)
                if not isinstance(cause, StaleReplicaError):
                    if isinstance(cause, EsBenchError):
                        raise cause from None
                    raise EsBenchError(f"a Ray ES worker failed: {cause!r}") from err
                slot.synced_fp = None  # alive, but restarted or out of step: re-sync, re-run there
                self.comm.reruns += 1
                self._submit(pending, item, fp, state_ref)
                continue
            except ray.exceptions.RayActorError as err:
                self.pool.mark_failed(slot)
                self._fail(item, type(err).__name__)
                self.comm.reruns += 1
                item.slot = self.pool.pick()
                self._submit(pending, item, fp, state_ref)
                continue
            slot.healthy = True
            parts[item.slice_index] = result
            self.comm.last_from_workers += nbytes(result)
            if pulse is not None and pending:
                pulse.report(sum(part.env_steps for part in parts if part is not None))
        return parts

    def _by_value_or_ref(self, obj: Any) -> tuple[Any, int]:
        """``obj`` itself if small (Ray inlines it in each task), else one object-store copy."""
        size = nbytes(obj)
        return (obj if size <= INLINE_BYTES else self._ray.put(obj)), size

    def _tell_replicas(self, ask: Ask, fitness: np.ndarray, learning_rate: float) -> None:
        """Send the fitness vector; each in-step replica applies the master's update."""
        size = nbytes((ask.generation, fitness, learning_rate))
        new_fp = self.strategy.fingerprint()
        for slot in self.pool.slots:
            if slot.healthy and self._eval_fp is not None and slot.synced_fp == self._eval_fp:
                slot.handle.tell.remote(ask.generation, fitness, learning_rate)
                slot.synced_fp = new_fp
                self.comm.to_workers += size
                self.comm.last_to_workers += size
            else:
                slot.synced_fp = None  # gets the full state before its next slice

    def close(self) -> None:
        """Kill the actors (a Ray instance the backend started stays up for the next one)."""
        self.pool.close()


__all__ = ["INLINE_BYTES", "CommStats", "RayBackend", "nbytes"]
