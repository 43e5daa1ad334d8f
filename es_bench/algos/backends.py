"""Where candidates are evaluated: in-process (``"serial"``) or in worker processes.

A backend turns an :class:`~es_bench.algos.es_core.Ask` (the generation's noise seeds) into a
:class:`~es_bench.algos.evaluation.PopulationResult`. The processes backend follows Salimans et
al.: every worker holds a replica of the ES optimiser, rebuilds its slice of candidates from the
seeds, evaluates them on its own lanes and sends back returns (plus observation moments of size
``obs_dim``); the master then broadcasts the full fitness vector and each replica applies the
same update. Parameters never travel after the initial :meth:`Backend.sync`. Every backend gives
bit-for-bit the same results for the same seed, because each candidate's rollout depends only
on its parameters and episode seed.

The update needs the whole generation's noise (``P / 2`` vectors with antithetic sampling). On
Linux the processes backend keeps it in shared memory (:class:`SharedNoise`): each worker writes
the noise rows of its own candidates, which it builds anyway, and the master and every replica
read the full matrix from there, so each noise vector is built once per generation, in
parallel, instead of once by the master and once more by every replica (at population 1024 on
Flappy Bird, about 35 ms each, most of a generation). Elsewhere, or when ``/dev/shm`` is too
small, every process rebuilds the noise from the seeds as before; the numbers are the same.

New backends (e.g. Ray) subclass :class:`Backend` and call :func:`register_backend`.
"""

from __future__ import annotations

import mmap
import multiprocessing as mp
import os
import sys
import tempfile
import traceback
import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from es_bench.algos.batched import ForwardSpec, make_forward
from es_bench.algos.es_core import Ask, OpenAIES, noise_matrix
from es_bench.algos.evaluation import EvalSettings, EvalTask, LockstepEvaluator, PopulationResult
from es_bench.algos.lanes import EnvRecipe
from es_bench.errors import EsBenchError, bad_value


def available_cores() -> int:
    """Number of CPU cores this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - non-Linux
        return os.cpu_count() or 1


@dataclass(frozen=True)
class WorkerSetup:
    """Everything a worker needs to build its evaluator (picklable).

    Attributes:
        recipe: How to build the environment lanes.
        forward_spec: The policy's batched-forward description.
        forward_kind: ``"auto"``, ``"numpy"`` or ``"torch"``.
        device: Torch device for the torch forward.
        settings: Evaluation settings.
        population_size: Total number of candidates.
    """

    recipe: EnvRecipe
    forward_spec: ForwardSpec
    forward_kind: str
    device: str
    settings: EvalSettings
    population_size: int


def needs_torch(setup: WorkerSetup) -> bool:
    """Whether workers of ``setup`` run the PyTorch forward (CNNs, ``"torch"``, non-CPU devices)."""
    kind = setup.forward_kind
    on_cpu = setup.device.split(":")[0] == "cpu"
    return setup.forward_spec.has_conv or kind == "torch" or (kind == "auto" and not on_cpu)


def build_evaluator(setup: WorkerSetup, indices: np.ndarray) -> LockstepEvaluator:
    """Build a lockstep evaluator for the candidates ``indices`` (a contiguous slice)."""
    lanes = setup.recipe.make_lanes(len(indices) * setup.settings.episodes_per_candidate)
    forward = make_forward(setup.forward_spec, setup.forward_kind, setup.device)
    return LockstepEvaluator(
        lanes, forward, setup.settings, len(indices), int(indices[0]), setup.population_size
    )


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
        dtype: Noise dtype (the optimiser's).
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

    def fits(self, es: OpenAIES) -> bool:
        """Whether the optimiser's noise has this shape and dtype."""
        return (es.num_noise, es.num_params) == self.shape and es.dtype == self.dtype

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


def _slice_noise(
    es: OpenAIES, ask: Ask, indices: np.ndarray, shared: np.ndarray
) -> np.ndarray:
    """Build a worker's candidates, writing the noise rows it owns into ``shared``.

    A worker owns the rows whose first candidate (``2r`` with antithetic sampling) is in its
    slice, so every row is written by exactly one worker.
    """
    rows, _ = ask.noise_rows(indices)
    unique, inverse = np.unique(rows, return_inverse=True)
    eps = noise_matrix(ask.seeds[unique], es.num_params, es.dtype)
    owned = 2 * unique >= indices[0] if ask.antithetic else slice(None)
    shared[unique[owned]] = eps[owned]
    return es.candidates(ask, indices, eps=eps[inverse])


class Backend(ABC):
    """Evaluates populations; keeps any optimiser replicas in step with the master.

    Args:
        es: The master optimiser (serial backends use it directly).
        n_workers: Requested number of workers (``None``: all cores).
    """

    name: ClassVar[str] = ""
    has_replicas: ClassVar[bool] = False

    def __init__(self, es: OpenAIES, n_workers: int | None = None) -> None:
        self.es = es
        self.n_workers = 1

    @abstractmethod
    def sync(self, es: OpenAIES) -> None:
        """Copy the master's full optimiser state to every replica."""

    @abstractmethod
    def evaluate(self, ask: Ask, task: EvalTask) -> PopulationResult:
        """Evaluate every candidate of ``ask`` and return the results in candidate order."""

    def tell(self, ask: Ask, fitness: np.ndarray, learning_rate: float) -> None:  # noqa: B027
        """Apply the master's update to replicas (no-op for backends without replicas)."""

    def shared_noise(self, ask: Ask) -> np.ndarray | None:
        """The noise matrix of ``ask`` if the evaluation built it for the master, else ``None``.

        The master passes it to :meth:`OpenAIES.tell` instead of rebuilding it from the seeds.
        """
        return None

    def close(self) -> None:  # noqa: B027
        """Release workers and environments."""


class SerialBackend(Backend):
    """Evaluate the whole population in the calling process with one evaluator.

    Args:
        es: The master optimiser.
        evaluator: Any object with ``evaluate(params, task) -> PopulationResult`` and ``close()``.
    """

    name = "serial"

    def __init__(self, es: OpenAIES, evaluator: Any) -> None:
        super().__init__(es, 1)
        self.evaluator = evaluator

    def sync(self, es: OpenAIES) -> None:
        """Use ``es`` as the master optimiser."""
        self.es = es

    def evaluate(self, ask: Ask, task: EvalTask) -> PopulationResult:
        """Build all candidates and evaluate them in one batch."""
        return self.evaluator.evaluate(self.es.candidates(ask), task)

    def close(self) -> None:
        """Close the evaluator's environments."""
        self.evaluator.close()


def _worker_main(
    conn: Any,
    setup: WorkerSetup,
    indices: np.ndarray,
    noise_spec: tuple[str, int, int, str] | None = None,
) -> None:
    """Worker loop: build lanes, then answer ``sync``/``evaluate``/``tell``/``close`` messages."""
    import es_bench  # noqa: F401  (registers es_bench envs in this process)

    if needs_torch(setup):
        import torch  # such workers are started with forkserver/spawn, never fork

        torch.set_num_threads(1)
    es: OpenAIES | None = None
    error: BaseException | None = None  # from a tell/sync, reported by the next evaluate
    setup_error: BaseException | None = None
    shared: SharedNoise | None = None
    try:
        if noise_spec is not None:
            shared = SharedNoise.attach(noise_spec)
        evaluator = build_evaluator(setup, indices)
    except BaseException as exc:  # reported on every evaluate
        evaluator, setup_error = None, exc
    while True:
        try:
            cmd, payload = conn.recv()
        except (EOFError, KeyboardInterrupt):  # master gone, or Ctrl-C in the terminal
            break
        if cmd == "close":
            break
        try:
            if cmd == "sync":  # a full state replaces whatever went wrong before
                es, error = OpenAIES.from_state_dict(payload), None
                continue
            if setup_error is not None:
                raise setup_error
            if error is not None:
                raise error
            if cmd == "tell":
                ask, fitness, lr, slot = payload
                es.learning_rate = lr
                es.tell(ask, fitness, noise=None if slot is None else shared.slot(slot))
            elif cmd == "evaluate":
                ask, task, fp, slot = payload
                if es.fingerprint() != fp:
                    raise EsBenchError(
                        "ES worker replica diverged from the master (internal error); "
                        "restart training or use backend='serial'"
                    )
                if slot is None:
                    params = es.candidates(ask, indices)
                else:
                    params = _slice_noise(es, ask, indices, shared.slot(slot))
                conn.send(("ok", evaluator.evaluate(params, task)))
        except BaseException as exc:
            error = exc
            if cmd == "evaluate":
                _send_error(conn, exc)
                error = None
    if evaluator is not None:
        evaluator.close()
    conn.close()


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
    """Split the population across local worker processes, each with its own lanes.

    Args:
        es: The master optimiser.
        setup: Worker setup (env recipe, forward spec, settings).
        n_workers: Number of worker processes (``None``: all cores; capped at the population).
        start_method: Multiprocessing start method. Default: ``"fork"`` for NumPy (MLP)
            forwards, which starts workers in milliseconds without re-importing the caller's
            script; ``"forkserver"`` (else ``"spawn"``) when workers run PyTorch, which is not
            fork-safe once the parent has used it.
    """

    name = "processes"
    has_replicas = True

    def __init__(
        self,
        es: OpenAIES,
        setup: WorkerSetup,
        n_workers: int | None = None,
        start_method: str | None = None,
    ) -> None:
        super().__init__(es, n_workers)
        if n_workers is None:
            n_workers = available_cores()
        if not isinstance(n_workers, int) or n_workers < 1:
            raise bad_value("n_workers", n_workers, "use an integer >= 1 or None (all cores)")
        self.n_workers = min(n_workers, setup.population_size)
        if start_method is None:
            methods = mp.get_all_start_methods()
            if "fork" in methods and not needs_torch(setup):
                start_method = "fork"
            else:
                start_method = "forkserver" if "forkserver" in methods else "spawn"
        ctx = mp.get_context(start_method)
        if start_method == "forkserver":
            # Workers fork from a server that has imported the evaluation stack once.
            ctx.set_forkserver_preload(["es_bench", "es_bench.algos.backends"])
        self.slices = [
            s for s in np.array_split(np.arange(setup.population_size), self.n_workers) if s.size
        ]
        self._shared = SharedNoise.create(es.num_noise, es.num_params, es.dtype)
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
        self.sync(es)

    def sync(self, es: OpenAIES) -> None:
        """Send the full optimiser state to every worker."""
        self.es = es
        state = es.state_dict()
        for conn in self._conns:
            conn.send(("sync", state))

    def evaluate(self, ask: Ask, task: EvalTask) -> PopulationResult:
        """Ask every worker for its slice and join the results in candidate order."""
        fp = self.es.fingerprint()
        slot = None
        if self._shared is not None and self._shared.fits(self.es):
            slot = self._evaluations % 2
        self._evaluations += 1
        self._last = None
        for conn in self._conns:
            conn.send(("evaluate", (ask, task, fp, slot)))
        parts, failure = [], None
        for conn in self._conns:
            try:
                status, value = conn.recv()
            except (EOFError, OSError) as exc:
                raise EsBenchError(
                    "an ES worker process died (see its output above); with the processes "
                    "backend, run scripts from a file, not from stdin"
                ) from exc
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

    def tell(self, ask: Ask, fitness: np.ndarray, learning_rate: float) -> None:
        """Broadcast the fitness vector; each replica applies the same update."""
        fitness = np.asarray(fitness, dtype=np.float64)
        msg = ("tell", (ask, fitness, float(learning_rate), self._slot_of(ask)))
        for conn in self._conns:
            conn.send(msg)

    def close(self) -> None:
        """Stop the workers."""
        self._finalizer()


_BACKENDS: dict[str, type[Backend]] = {"serial": SerialBackend, "processes": ProcessBackend}
# Backends in optional modules, imported (and so registered) on first use.
_OPTIONAL_BACKENDS: dict[str, str] = {"ray": "es_bench.algos.ray_backend"}
#: Backends of optional extras: their module is imported (and registers them) on first use.
_LAZY_BACKENDS = {"ray": "es_bench.algos.ray_backend"}


def register_backend(name: str, cls: type[Backend]) -> None:
    """Make a backend class available as ``ESAlgo(backend=name)``.

    The class is constructed as ``cls(es, setup, n_workers)`` like :class:`ProcessBackend`.
    """
    _BACKENDS[name] = cls


def backend_names() -> tuple[str, ...]:
    """Names accepted by ``ESAlgo(backend=...)`` (besides ``"auto"``)."""
    return tuple(dict.fromkeys([*_BACKENDS, *_LAZY_BACKENDS]))


def backend_class(name: str) -> type[Backend]:
    """Look up a registered backend class."""
    if name not in _BACKENDS and name in _LAZY_BACKENDS:
        __import__(_LAZY_BACKENDS[name])
    if name not in _BACKENDS:
        raise bad_value("backend", name, f"use 'auto' or one of {', '.join(_BACKENDS)}")
    return _BACKENDS[name]


__all__ = [
    "Backend",
    "ProcessBackend",
    "SerialBackend",
    "SharedNoise",
    "WorkerSetup",
    "available_cores",
    "backend_class",
    "backend_names",
    "build_evaluator",
    "register_backend",
]
