"""``backend="processes"``: the population split across local worker processes (Salimans et al.).

Every worker holds a replica of the strategy, rebuilds its slice of candidates from the seeds,
evaluates them on its own lanes and sends back returns (plus observation moments of size
``obs_dim``); the backend then broadcasts the full fitness vector and each replica applies the
same update. Parameters never travel after the initial sync. Each evaluation carries the
master's fingerprint, which the replica checks.

The update needs the whole generation's noise (``P / 2`` vectors with antithetic sampling). On
Linux, for strategies that share their noise (:class:`~es_bench.algos.strategy.SharedNoiseStrategy`,
such as ``OpenAIES``), the backend keeps it in shared memory (:class:`SharedNoise`): each
worker writes the noise rows of its own candidates, which it builds anyway, and the master and
every replica read the full matrix from there, so each noise vector is built once per
generation, in parallel, instead of once by the master and once more by every replica (at
population 1024 on Flappy Bird, about 35 ms each, most of a generation). Elsewhere, or when
``/dev/shm`` is too small, every process rebuilds the noise from the seeds; the numbers are the
same.
"""

from __future__ import annotations

import mmap
import multiprocessing as mp
import multiprocessing.connection as mp_connection
import os
import sys
import tempfile
import traceback
import weakref
from collections.abc import Mapping
from typing import Any

import numpy as np

from es_bench.algos.backend_base import Backend, WorkerSetup, available_cores, build_rollouts, needs_torch
from es_bench.algos.rollouts import EvalTask, PopulationResult, Pulse
from es_bench.algos.strategy import Ask, AskTellStrategy, SharedNoiseStrategy, TellStats
from es_bench.errors import EsBenchError, bad_value


class SharedNoise:
    """Two ``(num_noise, num_params)`` noise matrices in a shared-memory file (Linux ``/dev/shm``).

    Generation ``g`` of a :class:`ProcessBackend` uses slot ``g % 2``: workers write their rows
    while evaluating ``g`` and everyone reads the slot in the update of ``g``. Two slots suffice:
    a worker starts writing generation ``g + 1`` only after the master has every result of ``g``,
    which each replica sends after finishing the update of ``g - 1``, the last reader of the
    other slot; the master reads slot ``g % 2`` before it sends the evaluation of ``g + 1``.

    Args:
        path: The file (``None`` once unlinked).
        num_noise: Noise vectors per generation.
        num_params: Parameters per vector.
        dtype: Noise dtype (the strategy's).
        buffer: The writable mapping of the file.
    """

    def __init__(
        self, path: str | None, num_noise: int, num_params: int, dtype: np.dtype, buffer: mmap.mmap
    ) -> None:
        self.path = path
        self.shape = (int(num_noise), int(num_params))
        self.dtype = np.dtype(dtype)
        self._buffer = buffer

    @staticmethod
    def nbytes(num_noise: int, num_params: int, dtype: np.dtype) -> int:
        """Size of the two slots in bytes."""
        return 2 * int(num_noise) * int(num_params) * np.dtype(dtype).itemsize

    @classmethod
    def create(cls, num_noise: int, num_params: int, dtype: np.dtype) -> SharedNoise | None:
        """Allocate the file in ``/dev/shm``; ``None`` where that is impossible (not Linux, full).

        The space is reserved with ``posix_fallocate``, so a too-small ``/dev/shm`` (64 MiB in a
        default Docker container) gives ``None`` here rather than a ``SIGBUS`` on first write.
        """
        if not sys.platform.startswith("linux") or not os.path.isdir("/dev/shm"):
            return None
        size = cls.nbytes(num_noise, num_params, dtype)
        try:
            fd, path = tempfile.mkstemp(prefix="es_bench_noise_", dir="/dev/shm")
        except OSError:
            return None
        try:
            os.posix_fallocate(fd, 0, size)
            buffer = mmap.mmap(fd, size)
        except OSError:
            os.unlink(path)
            return None
        finally:
            os.close(fd)
        return cls(path, num_noise, num_params, dtype, buffer)

    @classmethod
    def attach(cls, spec: tuple[str, int, int, str]) -> SharedNoise:
        """Map the file described by :meth:`spec` (in a worker)."""
        path, num_noise, num_params, dtype = spec
        with open(path, "r+b") as f:
            buffer = mmap.mmap(f.fileno(), cls.nbytes(num_noise, num_params, np.dtype(dtype)))
        return cls(path, num_noise, num_params, np.dtype(dtype), buffer)

    def spec(self) -> tuple[str, int, int, str]:
        """Picklable description for :meth:`attach`."""
        if self.path is None:
            raise EsBenchError("the shared noise file is unlinked already (internal error)")
        return self.path, self.shape[0], self.shape[1], self.dtype.str

    def fits(self, strategy: AskTellStrategy) -> bool:
        """Whether ``strategy`` shares its noise and its noise has this shape and dtype."""
        return (
            isinstance(strategy, SharedNoiseStrategy)
            and (strategy.num_noise, strategy.num_params) == self.shape
            and strategy.dtype == self.dtype
        )

    def slot(self, index: int) -> np.ndarray:
        """A writable ``(num_noise, num_params)`` view of slot ``index`` (0 or 1)."""
        count = self.shape[0] * self.shape[1]
        view = np.frombuffer(
            self._buffer, self.dtype, count, offset=index * count * self.dtype.itemsize
        )
        return view.reshape(self.shape)

    def unlink(self) -> None:
        """Remove the file; existing mappings stay valid until their processes drop them."""
        path, self.path = self.path, None
        if path is not None:
            try:
                os.unlink(path)
            except FileNotFoundError:
                pass


def _worker_main(
    conn: Any,
    setup: WorkerSetup,
    indices: np.ndarray,
    noise_spec: tuple[str, int, int, str] | None = None,
) -> None:
    """Worker loop: build lanes, then answer ``sync``/``evaluate``/``tell``/``close`` messages.

    (A spawned worker imports this module to find the function, and with it ``es_bench``, which
    registers the es_bench envs.)
    """
    if needs_torch(setup):
        import torch  # heavy, and only for CNN/torch forwards; started with forkserver/spawn

        torch.set_num_threads(1)
    es: Any = None  # the replica (an AskTellStrategy)
    error: BaseException | None = None  # from a tell/sync, reported by the next evaluate
    setup_error: BaseException | None = None
    shared: SharedNoise | None = None
    try:
        if noise_spec is not None:
            shared = SharedNoise.attach(noise_spec)
        rollouts = build_rollouts(setup, indices)
    except BaseException as exc:  # reported on every evaluate
        rollouts, setup_error = None, exc
    while True:
        try:
            cmd, payload = conn.recv()
        except (EOFError, KeyboardInterrupt):  # master gone, or Ctrl-C in the terminal
            break
        if cmd == "close":
            break
        try:
            if cmd == "sync":  # a full state replaces whatever went wrong before
                cls, state = payload
                es, error = cls.from_state_dict(state), None
                continue
            if setup_error is not None:
                raise setup_error
            if error is not None:
                raise error
            if cmd == "tell":
                ask, fitness, lr, slot = payload
                es.learning_rate = lr
                if slot is None:
                    es.tell(ask, fitness)
                else:
                    es.tell(ask, fitness, noise=shared.slot(slot))
            elif cmd == "evaluate":
                ask, task, fp, slot, pulse_seconds = payload
                if es.fingerprint() != fp:
                    raise EsBenchError(
                        "ES worker replica diverged from the master (internal error); "
                        "restart training or use backend='serial'"
                    )
                if slot is None:
                    params = es.candidates(ask, indices)
                else:
                    params = es.slice_candidates(ask, indices, shared.slot(slot))
                if pulse_seconds is None:
                    result = rollouts.evaluate(params, task)
                else:  # progress messages before the result: the master reads them as they come
                    pulse = Pulse(lambda steps: conn.send(("pulse", steps)), pulse_seconds)
                    result = rollouts.evaluate(params, task, pulse)
                conn.send(("ok", result))
        except BaseException as exc:
            error = exc
            if cmd == "evaluate":
                _send_error(conn, exc)
                error = None
    if rollouts is not None:
        rollouts.close()
    conn.close()


def _receive(conn: Any) -> tuple[str, Any]:
    """The next ``(status, value)`` message of a worker; a dead worker raises a clear error."""
    try:
        return conn.recv()
    except (EOFError, OSError) as exc:
        raise EsBenchError(
            "an ES worker process died (see its output above); with the processes "
            "backend, run scripts from a file, not from stdin"
        ) from exc


def _gather(conns: list[Any], pulse: Pulse | None) -> list[tuple[str, Any]]:
    """Each worker's ``(status, value)`` answer to an evaluate, in worker order.

    Reads whichever worker has a message (``multiprocessing.connection.wait``), so that every
    worker's progress messages are drained as they come: a worker whose pipe filled up while
    the master waited on another would block in ``send`` and stop playing. ``pulse`` gets the
    sum of the workers' latest counts at each progress message.
    """
    index = {id(conn): i for i, conn in enumerate(conns)}
    answers: list[tuple[str, Any] | None] = [None] * len(conns)
    played = [0] * len(conns)  # each worker's env steps so far (from its pulses)
    waiting = list(conns)
    while waiting:
        for conn in mp_connection.wait(waiting):
            i = index[id(conn)]
            status, value = _receive(conn)
            if status == "pulse":
                played[i] = value
                if pulse is not None:
                    pulse.report(sum(played))
                continue
            answers[i] = (status, value)
            waiting.remove(conn)
    return answers  # type: ignore[return-value]


def _send_error(conn: Any, exc: BaseException) -> None:
    """Send an exception (or, if it cannot be pickled, its text) back to the master."""
    tb = traceback.format_exc()
    try:
        conn.send(("error", (exc, tb)))
    except Exception:
        conn.send(("error", (EsBenchError(f"an ES worker failed: {exc!r}"), tb)))


def _shutdown(procs: list[Any], conns: list[Any], shared: SharedNoise | None = None) -> None:
    if shared is not None:
        shared.unlink()
    for conn in conns:
        try:
            conn.send(("close", None))
        except (OSError, ValueError):
            pass
    for proc in procs:
        proc.join(timeout=5)
        if proc.is_alive():
            proc.terminate()
    for conn in conns:
        conn.close()


class ProcessBackend(Backend):
    """Split the population across local worker processes, each with its lanes and a replica.

    Args:
        strategy: The master strategy.
        setup: Worker setup (env recipe, forward spec, settings).
        n_workers: Number of worker processes (``None``: all cores; capped at the population).
        start_method: Multiprocessing start method (``backend_kwargs``). Default: ``"fork"``
            for NumPy (MLP) forwards, which starts workers in milliseconds without re-importing
            the caller's script; ``"forkserver"`` (else ``"spawn"``) when workers run PyTorch,
            which is not fork-safe once the parent has used it.
    """

    name = "processes"
    has_replicas = True
    options = ("start_method",)

    def __init__(
        self,
        strategy: AskTellStrategy,
        setup: WorkerSetup,
        n_workers: int | None = None,
        *,
        start_method: str | None = None,
    ) -> None:
        super().__init__(strategy, n_workers)
        if n_workers is None:
            n_workers = available_cores()
        if not isinstance(n_workers, int) or n_workers < 1:
            raise bad_value("n_workers", n_workers, "use an integer >= 1 or None (all cores)")
        self.n_workers = min(n_workers, setup.population_size)
        methods = mp.get_all_start_methods()
        if start_method is None:
            if "fork" in methods and not needs_torch(setup):
                start_method = "fork"
            else:
                start_method = "forkserver" if "forkserver" in methods else "spawn"
        else:
            self.check_options({"start_method": start_method})
        ctx = mp.get_context(start_method)
        if start_method == "forkserver":
            # Workers fork from a server that has imported the rollout stack once.
            ctx.set_forkserver_preload(["es_bench", "es_bench.algos.process_backend"])
        self.slices = [
            s for s in np.array_split(np.arange(setup.population_size), self.n_workers) if s.size
        ]
        self._shared = None
        if isinstance(strategy, SharedNoiseStrategy):
            self._shared = SharedNoise.create(strategy.num_noise, strategy.num_params, strategy.dtype)
        noise_spec = None if self._shared is None else self._shared.spec()
        self._evaluations = 0
        self._last: tuple[np.ndarray, int] | None = None  # seeds and slot of the last evaluation
        self._conns = []
        self._procs = []
        self._finalizer = weakref.finalize(self, _shutdown, self._procs, self._conns, self._shared)
        for indices in self.slices:
            parent, child = ctx.Pipe()
            proc = ctx.Process(
                target=_worker_main, args=(child, setup, indices, noise_spec), daemon=True
            )
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        self.sync(strategy)

    @classmethod
    def check_options(cls, options: Mapping[str, Any]) -> dict[str, Any]:
        """Check the option names, and that ``start_method`` exists on this platform."""
        options = super().check_options(options)
        method = options.get("start_method")
        methods = mp.get_all_start_methods()
        if method is not None and method not in methods:
            raise bad_value("start_method", method, f"use one of {', '.join(methods)} or None")
        return options

    def _push_state(self, strategy: AskTellStrategy) -> None:
        """Send the full state (and the strategy's class) to every worker."""
        msg = ("sync", (type(strategy), strategy.state_dict()))
        for conn in self._conns:
            conn.send(msg)

    def evaluate(self, ask: Ask, task: EvalTask, pulse: Pulse | None = None) -> PopulationResult:
        """Ask every worker for its slice and join the results in candidate order.

        With a ``pulse``, each worker sends its env steps so far at most every
        ``pulse.every_seconds`` while it plays, and ``pulse`` gets the workers' sum as each such
        message is read (a hung worker sends none).
        """
        fp = self.strategy.fingerprint()
        slot = None
        if self._shared is not None and self._shared.fits(self.strategy):
            slot = self._evaluations % 2
        self._evaluations += 1
        self._last = None
        pulse_seconds = None if pulse is None else pulse.every_seconds
        for conn in self._conns:
            conn.send(("evaluate", (ask, task, fp, slot, pulse_seconds)))
        parts, failure = [], None
        for status, value in _gather(self._conns, pulse):
            if status == "ok":
                parts.append(value)
            elif failure is None:
                failure = value
        if failure is not None:
            exc, tb = failure
            if isinstance(exc, EsBenchError):
                raise exc
            raise EsBenchError(f"an ES worker failed: {exc!r}\n{tb}") from exc
        if slot is not None:
            self._last = (ask.seeds, slot)
            # Every worker has mapped the file: remove its name now, so that nothing is left
            # behind in /dev/shm even if this process is killed.
            self._shared.unlink()
        return PopulationResult.concatenate(parts)

    def _slot_of(self, ask: Ask) -> int | None:
        """Shared-noise slot holding the complete noise of ``ask``, if any."""
        if self._last is not None and np.array_equal(self._last[0], ask.seeds):
            return self._last[1]
        return None

    def shared_noise(self, ask: Ask) -> np.ndarray | None:
        """The noise of the last evaluated ``ask`` as the workers wrote it (``None`` if not shared)."""
        slot = self._slot_of(ask)
        return None if slot is None else self._shared.slot(slot)

    def _tell_master(self, ask: Ask, fitness: np.ndarray) -> TellStats:
        """Update the master from the workers' shared noise when there is one."""
        noise = self.shared_noise(ask)
        if noise is None:
            return self.strategy.tell(ask, fitness)
        return self.strategy.tell(ask, fitness, noise=noise)

    def _tell_replicas(self, ask: Ask, fitness: np.ndarray, learning_rate: float) -> None:
        """Broadcast the fitness vector; each replica applies the same update."""
        msg = ("tell", (ask, fitness, learning_rate, self._slot_of(ask)))
        for conn in self._conns:
            conn.send(msg)

    def close(self) -> None:
        """Stop the workers."""
        self._finalizer()


__all__ = ["ProcessBackend", "SharedNoise"]
