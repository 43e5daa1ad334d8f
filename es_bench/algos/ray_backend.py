"""``ESAlgo(backend="ray")``: the population evaluated by long-lived Ray actors (one machine or a cluster).

Each actor (:class:`RayESWorker`) holds its own environment lanes, built from the same
:class:`~es_bench.algos.backends.WorkerSetup` recipe the processes backend uses, evaluates a
contiguous slice of the population and returns only each candidate's returns and lengths plus
the observation moments, which the driver merges. Per generation the driver sends each actor
the noise seeds, the episode seeds, the observation mean/var and the parameters:

* ``param_sync="broadcast"`` (default): the parameter vector itself (inlined in the task when
  under 100 kB, else put once in the object store: one copy per node). Actors rebuild their
  candidates from it and the seeds; nothing else is kept in step;
* ``param_sync="replicas"`` (the processes backend's design, Salimans et al. 2017): every actor
  keeps a replica of the optimiser, receives the fitness vector and applies the same update, so
  only seeds and fitness travel. Each evaluation carries a CRC of the master's parameters
  (:func:`theta_key`) and an object-store reference to them, fetched only if the replica's
  differ, which happens when the actor's BLAS rounds the update differently from the driver's
  (NumPy's ``weights @ eps`` depends on the BLAS thread count and CPU kernels). Replicas save
  ``4 * num_params`` bytes per node and generation but make every actor regenerate the whole
  population's noise for the update, a serial cost that more actors do not shrink.

:attr:`RayBackend.comm` counts the bytes (pickled payloads, without Ray's own task framing).

Same seed, same result: a candidate's rollout depends only on the master's parameters, its
noise seed and the episode seeds, and slices are concatenated in candidate order, so the result
is bit-for-bit that of the serial and processes backends, whatever the number of actors, the
``param_sync`` mode and wherever a slice ran.

Fault tolerance: actors are created with ``max_restarts`` (default: unlimited) and
``max_task_retries=0``; the driver handles failures itself. When an actor dies mid-generation
(``RayActorError``), its slice is re-run at once on a live actor (any actor can evaluate any
slice); the dead actor is probed until Ray has restarted it, receives the optimiser state again
and takes its share from the next generation on. No generation is lost and the results are
unchanged. An actor that Ray cannot restart (``ray.kill(actor)``) is dropped and the others take
its slice; actors the cluster cannot place yet join when they start.

Ray is optional (``pip install 'es-bench[ray]'``). :class:`RayBackend` uses the running Ray
instance (``ray.init(...)`` before ``learn``), else connects to ``address`` /
``RAY_ADDRESS`` / a ``ray start`` instance on this machine, else starts a local one, which later
backends of the process reuse and which stops when the process exits (or at
``ray.shutdown()``). Options that ``ESAlgo`` cannot pass are set with
:func:`set_ray_backend_defaults`.
"""

from __future__ import annotations

import os
import pickle
import struct
import threading
import time
import warnings
import weakref
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from es_bench.algos.backends import Backend, WorkerSetup, build_evaluator, register_backend
from es_bench.algos.es_core import Ask, OpenAIES
from es_bench.algos.evaluation import EvalTask, LockstepEvaluator, PopulationResult
from es_bench.errors import EsBenchError, bad_value, missing_dependency

_DEFAULTS: dict[str, Any] = {}
#: Arguments up to this size are sent inside the task (Ray inlines them); larger ones are put
#: once in the object store and read from there (one copy per node).
INLINE_BYTES = 100_000
_PROBE_PATIENCE_S = 1.0
_OPTION_NAMES = (
    "address",
    "num_cpus_per_worker",
    "max_restarts",
    "max_slice_failures",
    "recovery_timeout_s",
    "startup_timeout_s",
    "scheduling_strategy",
    "obs_stats",
    "param_sync",
)


def import_ray(needed_for: str = "ESAlgo(backend='ray')") -> Any:
    """Import Ray, or raise a one-line :class:`~es_bench.errors.MissingDependencyError` with the install hint.

    Args:
        needed_for: What the user asked for (named in the message).

    Returns:
        The ``ray`` module.
    """
    try:
        import ray
    except ImportError:
        raise missing_dependency("ray", "ray", needed_for) from None
    return ray


def set_ray_backend_defaults(**options: Any) -> None:
    """Set keyword defaults of the :class:`RayBackend` that ``ESAlgo(backend="ray")`` builds.

    ``ESAlgo`` builds its backend as ``RayBackend(es, setup, n_workers)``; the other options
    come from here. Call with no arguments to reset them.

    Args:
        **options: Any of ``address``, ``num_cpus_per_worker``, ``max_restarts``,
            ``max_slice_failures``, ``recovery_timeout_s``, ``startup_timeout_s``,
            ``scheduling_strategy``, ``obs_stats``, ``param_sync``.

    Raises:
        ConfigError: For an unknown option name.
    """
    unknown = sorted(set(options) - set(_OPTION_NAMES))
    if unknown:
        raise bad_value("option", unknown[0], f"use one of {', '.join(_OPTION_NAMES)}")
    _DEFAULTS.clear()
    _DEFAULTS.update(options)


def _option(value: Any, name: str, default: Any) -> Any:
    """An explicit argument, else the :func:`set_ray_backend_defaults` value, else ``default``."""
    return value if value is not None else _DEFAULTS.get(name, default)


def theta_key(es: OpenAIES) -> int:
    """CRC32 of the parameters and ``sigma``: what a candidate depends on besides its seed."""
    crc = zlib.crc32(np.ascontiguousarray(es.theta).data)
    return zlib.crc32(struct.pack("<d", float(es.sigma)), crc)


class StaleReplicaError(EsBenchError):
    """An actor's optimiser replica is missing or out of step (it was restarted); the driver re-syncs it."""


class RayESWorker:
    """A Ray actor: environment lanes per slice size plus a replica of the ES optimiser.

    Wrapped with ``ray.remote`` by :class:`RayBackend`; usable as a plain object in tests.

    Args:
        setup: The worker setup (env recipe, forward spec, evaluation settings).
    """

    def __init__(self, setup: WorkerSetup) -> None:
        import es_bench  # noqa: F401  (registers es_bench envs in this process)

        try:
            import torch

            torch.set_num_threads(1)
        except ImportError:  # pragma: no cover
            pass
        self.setup = setup
        self.es: OpenAIES | None = None
        self._evaluators: dict[int, LockstepEvaluator] = {}

    def pid(self) -> int:
        """The actor's process id (used to probe it and by fault-injection tests)."""
        return os.getpid()

    def sync(self, state: dict[str, Any]) -> int:
        """Replace the replica by a full optimiser state; return its fingerprint."""
        self.es = OpenAIES.from_state_dict(state)
        return self.es.fingerprint()

    def _evaluator(self, start: int, stop: int) -> LockstepEvaluator:
        size = stop - start
        ev = self._evaluators.get(size)
        if ev is None:
            ev = build_evaluator(self.setup, np.arange(start, stop))
            self._evaluators[size] = ev
        ev.candidate_offset = start
        return ev

    def evaluate(
        self,
        payload: tuple[Ask, EvalTask],
        params: tuple[Any, ...],
        start: int,
        stop: int,
        merge_obs: bool = False,
    ) -> tuple[PopulationResult, int]:
        """Evaluate candidates ``start..stop-1`` of the generation in ``payload``.

        Args:
            payload: The generation's ``(Ask, EvalTask)``.
            params: The master's parameters: ``("theta", theta, sigma)`` (broadcast), or
                ``("check", key, [ref])`` (replicas: :func:`theta_key` of the master's
                parameters and an object-store reference to ``(theta, sigma)``, fetched only if
                the replica's parameters differ; the list keeps Ray from fetching it eagerly).
            start: First candidate.
            stop: One past the last candidate.
            merge_obs: Sum the observation moments over the slice (one row instead of one per
                candidate).

        Returns:
            The slice's result and the bytes of parameters a replica had to fetch.

        Raises:
            StaleReplicaError: If the actor has no optimiser (it was restarted).
        """
        if self.es is None:
            raise StaleReplicaError("the actor has no optimiser replica (restarted); re-sync it")
        fetched = 0
        if params[0] == "theta":
            self.es.set_theta(params[1])
            self.es.sigma = params[2]
        elif theta_key(self.es) != params[1]:
            # The replica's update differed in the last bits (BLAS threads or CPU kernels differ
            # from the driver's) or it missed one: take the master's parameters.
            import ray

            theta, sigma = ray.get(params[2][0])
            self.es.set_theta(theta)
            self.es.sigma = sigma
            fetched = nbytes((theta, sigma))
        ask, task = payload
        params = self.es.candidates(ask, np.arange(start, stop))
        result = self._evaluator(start, stop).evaluate(params, task)
        if merge_obs and result.obs_sum is not None and result.obs_sumsq is not None:
            result.obs_sum = result.obs_sum.sum(axis=0, keepdims=True)
            result.obs_sumsq = result.obs_sumsq.sum(axis=0, keepdims=True)
        return result, fetched

    def tell(self, payload: tuple[Ask, EvalTask], fitness: np.ndarray, learning_rate: float) -> None:
        """Apply the master's update to the replica (a replica-less, restarted actor ignores it)."""
        if self.es is None:
            return
        self.es.learning_rate = learning_rate
        self.es.tell(payload[0], fitness)

    def close(self) -> None:
        """Close every environment lane."""
        for ev in self._evaluators.values():
            ev.close()
        self._evaluators.clear()


@dataclass
class CommStats:
    """Bytes the driver exchanged with the actors (pickled payload sizes).

    Objects put once into the object store (the per-generation seeds and the full state of a
    sync) are counted once per actor that reads them: an upper bound, reached on a cluster with
    one actor per node (actors on one node share one copy).

    Attributes:
        generations: Generations evaluated.
        to_workers: Bytes sent to the actors by :meth:`RayBackend.evaluate` and
            :meth:`RayBackend.tell` (seeds, observation mean/var, slice bounds, and the
            parameters (broadcast) or the fitness vector and parameters fetched (replicas)).
        from_workers: Bytes of the results the actors sent back.
        sync_bytes: Bytes of full optimiser states sent (the first sync and re-syncs).
        syncs: Number of full states sent (per actor).
        reruns: Slices re-run because their actor died or lost its replica.
        theta_fetches: Slices whose actor's replica had drifted from the master's parameters
            and fetched them (4 bytes per parameter) before evaluating.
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
    theta_fetches: int = 0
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


@dataclass(eq=False)
class _Slot:
    """One actor as the driver sees it."""

    handle: Any
    index: int
    synced_fp: int | None = None  # fingerprint the replica is known to hold (None: needs a sync)
    healthy: bool = True
    probe: Any = None  # ObjectRef of a pid() probe while recovering
    probe_sent: float = 0.0
    died_errors: int = 0  # consecutive ActorDiedError answers to probes
    pid: int | None = None
    tasks: int = 0  # slices assigned in the current generation


@dataclass
class _Pending:
    slice_index: int
    slot: _Slot
    failures: int = 0
    history: list[str] = field(default_factory=list)


def _kill_actors(ray: Any, handles: list[Any]) -> None:
    try:
        if not ray.is_initialized():
            return
        for handle in handles:
            try:
                ray.kill(handle, no_restart=True)
            except Exception:  # already gone
                pass
    except Exception:  # interpreter shutdown: nothing left to clean
        pass


_REMOTE_CLASS: Any = None


def _remote_worker_class(ray: Any) -> Any:
    global _REMOTE_CLASS
    if _REMOTE_CLASS is None:
        _REMOTE_CLASS = ray.remote(RayESWorker)
    return _REMOTE_CLASS


class RayBackend(Backend):
    """Split the population across Ray actors, each with its own lanes and optimiser replica.

    Args:
        es: The master optimiser.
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
        obs_stats: How observation-normalization moments come back: ``"per_candidate"``
            (default; ``16 * obs_dim`` bytes per candidate, merged by the driver exactly as the
            local backends merge them, so results are bit-for-bit theirs) or ``"per_slice"``
            (each actor sums its slice: ``16 * obs_dim`` bytes per actor, for large populations
            or observations; the running statistics then differ from the local backends' in the
            last bits, and depend on ``n_workers``, though not on which actor ran a slice).
        param_sync: How actors get the parameters each generation: ``"broadcast"`` (default:
            the driver sends ``theta``, inlined in the task when under 100 kB, else put once in
            the object store, one copy per node) or ``"replicas"`` (each actor keeps an
            optimiser replica and receives only the fitness vector; parameters travel only when
            a replica's update rounds differently from the driver's). Replicas save
            ``4 * num_params`` bytes per generation and node, but every actor then regenerates
            the whole population's noise for the update, a cost that does not shrink with more
            actors; broadcast is faster unless the network is the bottleneck.

    Raises:
        MissingDependencyError: If Ray is not installed.
        ConfigError: For invalid options.
    """

    name = "ray"
    has_replicas = True  # per instance: False with param_sync="broadcast"

    def __init__(
        self,
        es: OpenAIES,
        setup: WorkerSetup,
        n_workers: int | None = None,
        *,
        address: str | None = None,
        num_cpus_per_worker: float | None = None,
        max_restarts: int | None = None,
        max_slice_failures: int | None = None,
        recovery_timeout_s: float | None = None,
        startup_timeout_s: float | None = None,
        scheduling_strategy: str | None = None,
        obs_stats: str | None = None,
        param_sync: str | None = None,
    ) -> None:
        ray = import_ray()
        super().__init__(es, n_workers)
        address = _option(address, "address", None)
        cpus = float(_option(num_cpus_per_worker, "num_cpus_per_worker", 1.0))
        restarts = _option(max_restarts, "max_restarts", -1)
        self.max_slice_failures = int(_option(max_slice_failures, "max_slice_failures", 5))
        self.recovery_timeout_s = float(_option(recovery_timeout_s, "recovery_timeout_s", 300.0))
        startup = float(_option(startup_timeout_s, "startup_timeout_s", 60.0))
        strategy = _option(scheduling_strategy, "scheduling_strategy", "SPREAD")
        self.obs_stats = _option(obs_stats, "obs_stats", "per_candidate")
        if self.obs_stats not in ("per_candidate", "per_slice"):
            raise bad_value("obs_stats", self.obs_stats, "use 'per_candidate' or 'per_slice'")
        self.param_sync = _option(param_sync, "param_sync", "broadcast")
        if self.param_sync not in ("broadcast", "replicas"):
            raise bad_value("param_sync", self.param_sync, "use 'broadcast' or 'replicas'")
        self.has_replicas = self.param_sync == "replicas"
        if not cpus > 0:
            raise bad_value("num_cpus_per_worker", cpus, "use a number > 0")
        if not isinstance(restarts, int) or restarts < -1:
            raise bad_value("max_restarts", restarts, "use an integer >= 0, or -1 for unlimited")
        if self.max_slice_failures < 1:
            raise bad_value("max_slice_failures", self.max_slice_failures, "use an integer >= 1")
        self._ray = ray
        if not ray.is_initialized():
            try:
                ray.init(address=address, include_dashboard=False, logging_level="warning")
            except (ConnectionError, RuntimeError, ValueError) as exc:
                raise EsBenchError(
                    f"cannot connect to the Ray cluster at {address or 'RAY_ADDRESS'}: "
                    f"{' '.join(str(exc).split())[:200]}; start one with `ray start --head` or fix "
                    "the address (set_ray_backend_defaults(address=...) or RAY_ADDRESS)"
                ) from None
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
        actor_cls = _remote_worker_class(ray).options(
            num_cpus=cpus,
            max_restarts=restarts,
            max_task_retries=0,
            scheduling_strategy=strategy,
        )
        self._slots = [_Slot(actor_cls.remote(setup), i) for i in range(len(self.slices))]
        self.comm = CommStats()
        self._payload: Any = None
        self._payload_ask: Ask | None = None
        self._payload_bytes = 0
        self._eval_fp: int | None = None
        self._params: Any = None
        self._params_bytes = 0
        self._synced_es: OpenAIES | None = None
        self._last_error = ""
        #: Called as ``on_submitted(backend)`` once a generation's slices are submitted (a hook
        #: for fault-injection tests and monitoring; ``None``: nothing).
        self.on_submitted: Callable[[RayBackend], None] | None = None
        self._finalizer = weakref.finalize(self, _kill_actors, ray, [s.handle for s in self._slots])
        self._await_startup(startup, cpus)
        self.sync(es)

    # ------------------------------------------------------------------ introspection
    @property
    def actors(self) -> list[Any]:
        """Handles of the actors still in use (for fault-injection tests and monitoring)."""
        return [s.handle for s in self._slots]

    def actor_pids(self) -> list[int]:
        """Process ids of the actors still in use (blocks until each answers)."""
        return list(self._ray.get([s.handle.pid.remote() for s in self._slots]))

    def _await_startup(self, timeout: float, cpus: float) -> None:
        """Wait until the actors answer; those not placed yet join later (with a warning)."""
        ray = self._ray
        for slot in self._slots:
            slot.healthy = False
            self._send_probe(slot)
        ray.wait([s.probe for s in self._slots], num_returns=len(self._slots), timeout=timeout)
        self._poll_recovering(block=False)
        started = sum(s.healthy for s in self._slots)
        if started == len(self._slots):
            return
        free = ray.available_resources().get("CPU", 0.0)
        hint = (
            f"each asks for {cpus:g} CPU and the cluster has {free:g} free; lower n_workers or "
            "num_cpus_per_worker, or add nodes"
        )
        if started == 0:
            self.close()
            raise EsBenchError(
                f"none of the {len(self._slots)} Ray ES workers started within {timeout:.0f} s: {hint}"
            )
        warnings.warn(
            f"{len(self._slots) - started} of {len(self._slots)} Ray ES workers did not start within "
            f"{timeout:.0f} s ({hint}); the others evaluate their candidates until they start",
            RuntimeWarning,
            stacklevel=3,
        )

    # ------------------------------------------------------------------ replicas
    def sync(self, es: OpenAIES) -> None:
        """Broadcast the full optimiser state to every running actor through the object store.

        Actors still starting or recovering get it when they join. With ``param_sync="broadcast"``
        the actors need it only for the configuration, so it is sent again only for a new
        optimiser object.
        """
        if not self.has_replicas and es is self._synced_es:
            return
        self.es = es
        self._synced_es = es
        state = es.state_dict()
        ref = self._ray.put(state)
        size = nbytes(state)
        fp = es.fingerprint()
        for slot in self._slots:
            if not slot.healthy:
                slot.synced_fp = None
                continue
            slot.handle.sync.remote(ref)
            slot.synced_fp = fp
            self.comm.sync_bytes += size
            self.comm.syncs += 1

    def _resync(self, slot: _Slot, state_ref: list[Any], fp: int) -> None:
        """Queue a full sync ahead of the slot's next task (the state is put once per generation)."""
        if state_ref[0] is None:
            state = self.es.state_dict()
            state_ref[0] = self._ray.put(state)
            state_ref[1] = nbytes(state)
        slot.handle.sync.remote(state_ref[0])
        slot.synced_fp = fp
        self.comm.sync_bytes += state_ref[1]
        self.comm.syncs += 1

    # ------------------------------------------------------------------ recovery
    def _send_probe(self, slot: _Slot) -> None:
        slot.probe = slot.handle.pid.remote()
        slot.probe_sent = time.monotonic()

    def _mark_failed(self, slot: _Slot) -> None:
        slot.healthy = False
        slot.synced_fp = None
        self._send_probe(slot)

    def _poll_recovering(self, block: bool) -> None:
        """Re-admit restarted actors; drop those Ray cannot restart.

        Args:
            block: Wait (up to ``recovery_timeout_s``) until at least one actor is healthy.

        Raises:
            EsBenchError: If no actor is left, or none came back in time.
        """
        ray = self._ray
        deadline = time.monotonic() + self.recovery_timeout_s
        while True:
            for slot in [s for s in self._slots if not s.healthy]:
                ready, _ = ray.wait([slot.probe], timeout=0)
                if not ready:
                    if time.monotonic() - slot.probe_sent > _PROBE_PATIENCE_S:
                        self._send_probe(slot)  # a probe sent while Ray was restarting it can stall
                    continue
                try:
                    slot.pid = ray.get(slot.probe)
                except ray.exceptions.ActorDiedError as err:
                    self._last_error = " ".join(str(err).split())[:300]
                    slot.died_errors += 1
                    if slot.died_errors >= 3:  # Ray will not restart it (killed for good, or out of restarts)
                        self._slots.remove(slot)
                        self.comm.dropped_workers += 1
                        continue
                    self._send_probe(slot)
                except ray.exceptions.RayActorError:  # restarting
                    slot.died_errors = 0
                    self._send_probe(slot)
                else:
                    slot.healthy, slot.probe, slot.died_errors = True, None, 0
            if not self._slots:
                raise EsBenchError(
                    "every Ray ES worker died and Ray cannot restart them; check the Ray cluster "
                    f"(ray status) and rerun, or use backend='processes' (last error: {self._last_error})"
                )
            if not block or any(s.healthy for s in self._slots):
                return
            if time.monotonic() > deadline:
                raise EsBenchError(
                    f"no Ray ES worker came back within {self.recovery_timeout_s:.0f} s; check the "
                    "Ray cluster (ray status) and rerun from the last saved model"
                )
            probes = [s.probe for s in self._slots if s.probe is not None]
            ray.wait(probes, num_returns=1, timeout=0.5)
            time.sleep(0.05)  # probes of a restarting actor fail fast: do not spin

    def _pick(self) -> _Slot:
        """The healthy actor with the fewest slices this generation (waits for one if needed)."""
        self._poll_recovering(block=not any(s.healthy for s in self._slots))
        return min((s for s in self._slots if s.healthy), key=lambda s: (s.tasks, s.index))

    # ------------------------------------------------------------------ generation
    def _submit(
        self,
        pending: dict[Any, _Pending],
        item: _Pending,
        fp: int,
        state_ref: list[Any],
    ) -> None:
        slot = item.slot
        if slot.synced_fp is None or (self.has_replicas and slot.synced_fp != fp):
            self._resync(slot, state_ref, fp)
        start, stop = self.slices[item.slice_index]
        merge = self.obs_stats == "per_slice"
        ref = slot.handle.evaluate.remote(self._payload, self._params, start, stop, merge)
        slot.tasks += 1
        self.comm.last_to_workers += self._payload_bytes + self._params_bytes + nbytes((start, stop, merge))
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

    def evaluate(self, ask: Ask, task: EvalTask) -> PopulationResult:
        """Evaluate every slice on the actors (re-running the slices of dead actors) and join them."""
        ray = self._ray
        fp = self.es.fingerprint()
        self._eval_fp = fp
        self._payload_ask = ask
        self._payload, self._payload_bytes = self._by_value_or_ref((ask, task))
        theta, sigma = self.es.theta, float(self.es.sigma)
        if self.has_replicas:  # a CRC, and the parameters in the object store for drifted replicas
            self._params = ("check", theta_key(self.es), [ray.put((theta, sigma))])
            self._params_bytes = nbytes(self._params[:2])
        else:
            self._params, self._params_bytes = self._by_value_or_ref(("theta", theta, sigma))
        self.comm.last_to_workers = 0
        self.comm.last_from_workers = 0
        self._poll_recovering(block=False)
        for slot in self._slots:
            slot.tasks = 0
        state_ref: list[Any] = [None, 0]
        pending: dict[Any, _Pending] = {}
        for i in range(len(self.slices)):
            healthy = [s for s in self._slots if s.healthy]
            slot = healthy[i % len(healthy)] if healthy else self._pick()
            self._submit(pending, _Pending(i, slot), fp, state_ref)
        if self.on_submitted is not None:
            self.on_submitted(self)
        # While the actors evaluate, rebuild the generation's noise for the master's update
        # (cached in the optimiser; NumPy releases the GIL): otherwise the driver does it after
        # the evaluation, a serial cost of P/2 noise vectors per generation.
        noise = threading.Thread(target=self._prefetch_noise, args=(ask,), daemon=True)
        noise.start()
        try:
            parts = self._gather(pending, fp, state_ref)
        finally:
            noise.join()
        self.comm.generations += 1
        self.comm.to_workers += self.comm.last_to_workers
        self.comm.from_workers += self.comm.last_from_workers
        return PopulationResult.concatenate(parts)  # type: ignore[arg-type]

    def _prefetch_noise(self, ask: Ask) -> None:
        try:
            self.es.noise(ask)
        except Exception:  # the update rebuilds it (and reports any error) itself
            pass

    def _gather(
        self, pending: dict[Any, _Pending], fp: int, state_ref: list[Any]
    ) -> list[PopulationResult | None]:
        """Collect the slices' results, re-running those whose actor died."""
        ray = self._ray
        parts: list[PopulationResult | None] = [None] * len(self.slices)
        while pending:
            (ref,), _ = ray.wait(list(pending), num_returns=1)
            item = pending.pop(ref)
            slot = item.slot
            slot.tasks -= 1
            try:
                result, fetched = ray.get(ref)
            except ray.exceptions.RayTaskError as err:
                cause = getattr(err, "cause", None)
                if not isinstance(cause, StaleReplicaError):
                    if isinstance(cause, EsBenchError):
                        raise cause from None
                    raise EsBenchError(f"a Ray ES worker failed: {cause!r}") from err
                slot.synced_fp = None  # alive but restarted since its last update: re-sync, re-run there
                self.comm.reruns += 1
                self._submit(pending, item, fp, state_ref)
                continue
            except ray.exceptions.RayActorError as err:
                self._mark_failed(slot)
                self._fail(item, type(err).__name__)
                self.comm.reruns += 1
                item.slot = self._pick()
                self._submit(pending, item, fp, state_ref)
                continue
            slot.healthy = True
            parts[item.slice_index] = result
            self.comm.last_from_workers += nbytes(result)
            if fetched:
                self.comm.theta_fetches += 1
                self.comm.last_to_workers += fetched
        return parts

    def _by_value_or_ref(self, obj: Any) -> tuple[Any, int]:
        """``obj`` itself if small (Ray inlines it in each task), else one object-store copy."""
        size = nbytes(obj)
        return (obj if size <= INLINE_BYTES else self._ray.put(obj)), size

    def tell(self, ask: Ask, fitness: np.ndarray, learning_rate: float) -> None:
        """With replicas, broadcast the fitness vector; each in-step replica applies the same update."""
        if not self.has_replicas:
            return
        fitness = np.asarray(fitness, dtype=np.float64)
        lr = float(learning_rate)
        if self._payload_ask is not ask:
            self._payload, _ = self._by_value_or_ref((ask, None))
            self._payload_ask = ask
        size = nbytes((fitness, lr))
        new_fp = self.es.fingerprint()
        for slot in self._slots:
            if slot.healthy and slot.synced_fp == self._eval_fp and self._eval_fp is not None:
                slot.handle.tell.remote(self._payload, fitness, lr)
                slot.synced_fp = new_fp
                sent = size
            else:
                slot.synced_fp = None  # gets the full state before its next slice
                sent = 0
            self.comm.to_workers += sent
            self.comm.last_to_workers += sent

    def close(self) -> None:
        """Kill the actors (a Ray instance the backend started stays up for the next one)."""
        self._finalizer()


register_backend("ray", RayBackend)

__all__ = [
    "CommStats",
    "RayBackend",
    "RayESWorker",
    "StaleReplicaError",
    "import_ray",
    "nbytes",
    "set_ray_backend_defaults",
]
