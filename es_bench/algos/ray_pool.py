"""The Ray backend's actors as the driver sees them: startup, health probes, restarts, drops.

:class:`ActorPool` starts one :class:`~es_bench.algos.ray_worker.RayESWorker` actor per slice of
the population with ``max_restarts`` (Ray restarts a dead actor) and ``max_task_retries=0`` (the
driver re-runs a lost slice itself, see :mod:`es_bench.algos.ray_backend`). An actor whose task
failed is probed (``pid()``) until Ray has restarted it, then re-admitted; one that Ray cannot
restart (``ray.kill(actor)``, restarts exhausted) is dropped, and the others take its slices.
Actors the cluster cannot place yet join when they start.
"""

from __future__ import annotations

import time
import warnings
import weakref
from dataclasses import dataclass
from typing import Any

from es_bench.algos.backend_base import WorkerSetup
from es_bench.algos.ray_worker import RayESWorker
from es_bench.errors import EsBenchError

_PROBE_PATIENCE_S = 1.0
_REMOTE_CLASS: Any = None


def _remote_worker_class(ray: Any) -> Any:
    global _REMOTE_CLASS
    if _REMOTE_CLASS is None:
        _REMOTE_CLASS = ray.remote(RayESWorker)
    return _REMOTE_CLASS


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


@dataclass(eq=False)
class ActorSlot:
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


class ActorPool:
    """Start, probe, re-admit and drop the Ray ES actors.

    Args:
        ray: The ``ray`` module (initialised).
        setup: The worker setup every actor builds its lanes from.
        count: Number of actors.
        num_cpus: CPUs each actor requests.
        max_restarts: Ray restarts per actor (``-1``: unlimited).
        scheduling_strategy: Ray scheduling strategy of the actors.
        recovery_timeout_s: How long :meth:`poll` waits for a restarted actor when none is alive.
    """

    def __init__(
        self,
        ray: Any,
        setup: WorkerSetup,
        count: int,
        *,
        num_cpus: float,
        max_restarts: int,
        scheduling_strategy: Any,
        recovery_timeout_s: float,
    ) -> None:
        self._ray = ray
        self.num_cpus = num_cpus
        self.recovery_timeout_s = recovery_timeout_s
        self.dropped = 0
        self._last_error = ""
        actor_cls = _remote_worker_class(ray).options(
            num_cpus=num_cpus,
            max_restarts=max_restarts,
            max_task_retries=0,
            scheduling_strategy=scheduling_strategy,
        )
        self.slots = [ActorSlot(actor_cls.remote(setup), i) for i in range(count)]
        self._finalizer = weakref.finalize(self, _kill_actors, ray, [s.handle for s in self.slots])

    def healthy(self) -> list[ActorSlot]:
        """The actors believed alive."""
        return [s for s in self.slots if s.healthy]

    def await_startup(self, timeout: float) -> None:
        """Wait until the actors answer; those not placed yet join later (with a warning).

        Raises:
            EsBenchError: If none started within ``timeout`` seconds.
        """
        ray = self._ray
        for slot in self.slots:
            slot.healthy = False
            self._send_probe(slot)
        ray.wait([s.probe for s in self.slots], num_returns=len(self.slots), timeout=timeout)
        self.poll(block=False)
        started = sum(s.healthy for s in self.slots)
        if started == len(self.slots):
            return
        free = ray.available_resources().get("CPU", 0.0)
        hint = (
            f"each asks for {self.num_cpus:g} CPU and the cluster has {free:g} free; lower "
            "n_workers or num_cpus_per_worker, or add nodes"
        )
        if started == 0:
            self.close()
            raise EsBenchError(
                f"none of the {len(self.slots)} Ray ES workers started within {timeout:.0f} s: {hint}"
            )
        warnings.warn(
            f"{len(self.slots) - started} of {len(self.slots)} Ray ES workers did not start within "
            f"{timeout:.0f} s ({hint}); the others evaluate their candidates until they start",
            RuntimeWarning,
            stacklevel=4,
        )

    def _send_probe(self, slot: ActorSlot) -> None:
        slot.probe = slot.handle.pid.remote()
        slot.probe_sent = time.monotonic()

    def mark_failed(self, slot: ActorSlot) -> None:
        """Take a dead actor out of service until a probe finds it restarted."""
        slot.healthy = False
        slot.synced_fp = None
        self._send_probe(slot)

    def poll(self, block: bool) -> None:
        """Re-admit restarted actors; drop those Ray cannot restart.

        Args:
            block: Wait (up to ``recovery_timeout_s``) until at least one actor is healthy.

        Raises:
            EsBenchError: If no actor is left, or none came back in time.
        """
        ray = self._ray
        deadline = time.monotonic() + self.recovery_timeout_s
        while True:
            for slot in [s for s in self.slots if not s.healthy]:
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
                        self.slots.remove(slot)
                        self.dropped += 1
                        continue
                    self._send_probe(slot)
                except ray.exceptions.RayActorError:  # restarting
                    slot.died_errors = 0
                    self._send_probe(slot)
                else:
                    slot.healthy, slot.probe, slot.died_errors = True, None, 0
            if not self.slots:
                raise EsBenchError(
                    "every Ray ES worker died and Ray cannot restart them; check the Ray cluster "
                    f"(ray status) and rerun, or use backend='processes' (last error: {self._last_error})"
                )
            if not block or any(s.healthy for s in self.slots):
                return
            if time.monotonic() > deadline:
                raise EsBenchError(
                    f"no Ray ES worker came back within {self.recovery_timeout_s:.0f} s; check the "
                    "Ray cluster (ray status) and rerun from the last saved model"
                )
            probes = [s.probe for s in self.slots if s.probe is not None]
            ray.wait(probes, num_returns=1, timeout=0.5)
            time.sleep(0.05)  # probes of a restarting actor fail fast: do not spin

    def pick(self) -> ActorSlot:
        """The healthy actor with the fewest slices this generation (waits for one if needed)."""
        self.poll(block=not any(s.healthy for s in self.slots))
        return min(self.healthy(), key=lambda s: (s.tasks, s.index))

    def close(self) -> None:
        """Kill the actors."""
        self._finalizer()


__all__ = ["ActorPool", "ActorSlot"]
