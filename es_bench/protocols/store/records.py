"""The frozen records the store reads and writes: runs, curve points, final metrics, thresholds.

They are the store's read API (see :mod:`es_bench.protocols.store` for the schema they map to).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from es_bench.errors import ConfigError, EsBenchError

CONTENDED_RATIO = 0.9
"""A run whose training CPU/wall ratio is below this got less than 90% of a core."""


class StaleAttemptError(EsBenchError):
    """A writer tried to record into a run that a newer attempt has since claimed."""


class StoreError(ConfigError):
    """The results store cannot be used as asked: missing, foreign, damaged, or the disk is full.

    Its message is one line that names the file and the way out (``--fresh``, another
    ``--out``, free disk space, a backup).
    """


class DamagedStoreError(StoreError):
    """The store is an SQLite file that is damaged: its WAL or its pages (``quick_check``)."""


@dataclass(frozen=True)
class RunRecord:
    """One run: an algorithm entry at one grid point and one seed.

    Attributes:
        run_id: Stable id, a hash of ``config``.
        label: Human-readable name, e.g. ``"es[sigma=0.1] seed=0"``.
        entry: The protocol's algorithm entry name (``algorithms.<entry>``).
        algo: The algorithm class name (``"ESAlgo"``, ``"DQN"``, ...).
        seed: The run's seed.
        grid_index: Index of the grid point within the entry's grid (0 without a grid).
        grid_point: The grid values of this run (``{}`` without a grid).
        pretrain_from: The ES entry this run is pretrained from, or None.
        config: The fully resolved run configuration (what ``run_id`` hashes).
        status: ``"pending"``, ``"running"``, ``"finished"`` or ``"failed"``.
        attempts: How many times the run was started.
        session_id: The session that last started it.
        started_at: Unix time of the last start.
        finished_at: Unix time it finished (or failed).
        error: The error message of a failed run.
    """

    run_id: str
    label: str
    entry: str
    algo: str
    seed: int
    grid_index: int
    grid_point: dict[str, Any]
    pretrain_from: str | None
    config: dict[str, Any]
    status: str = "pending"
    attempts: int = 0
    session_id: int | None = None
    started_at: float | None = None
    finished_at: float | None = None
    error: str | None = None


@dataclass(frozen=True)
class CurvePoint:
    """One evaluation of a run (a point of its learning curve).

    Attributes:
        run_id: The run.
        eval_index: 0, 1, 2, ... in training order.
        phase: ``"pretrain"`` (ES phase of a pretrained run) or ``"train"``.
        timesteps: Env steps of training so far (ES phase included for pretrained runs).
        seconds: Training wall-clock seconds so far, evaluation excluded.
        cpu_seconds: CPU seconds of training so far (all threads and worker processes),
            evaluation excluded.
        wall_seconds: Elapsed seconds since the run started, evaluation included.
        return_mean: Mean evaluation return.
        return_std: Standard deviation of the evaluation returns.
        n_episodes: Number of evaluation episodes.
        length_mean: Mean evaluation episode length (agent steps).
        returns: The evaluation's episode returns.
    """

    run_id: str
    eval_index: int
    phase: str
    timesteps: int
    seconds: float
    cpu_seconds: float
    wall_seconds: float
    return_mean: float
    return_std: float
    n_episodes: int
    length_mean: float
    returns: tuple[float, ...] = field(default=())


@dataclass(frozen=True)
class FinalMetrics:
    """Final metrics of a finished run.

    Attributes:
        run_id: The run.
        final_return_mean: Mean return of the last evaluation.
        final_return_std: Standard deviation of the last evaluation's returns.
        timesteps: Total env steps trained (pretraining included).
        seconds: Total training seconds (evaluation excluded, pretraining included).
        cpu_seconds: Total training CPU seconds.
        wall_seconds: Total elapsed seconds, evaluation included.
        pretrain_timesteps: Env steps before fine-tuning began: the ES phase plus any replay
            buffer prefill (0 if not pretrained).
        pretrain_seconds: Training seconds before fine-tuning began: ES phase, transfer and
            prefill (0 if not pretrained).
        auc_steps: Mean evaluation return over training, by env steps (normalized AUC).
        auc_seconds: Mean evaluation return over training, by training seconds.
        n_evals: Number of evaluations.
        stop_reason: ``"timesteps"`` or ``"seconds"``: which budget ended the run.
        cpu_wall_ratio: Training CPU seconds / training wall-clock seconds: the cores the run
            got (below 0.9 with one thread: it shared a core). None in stores of schema 1.
        load_average: The machine's 1-minute load average, the largest of its readings at the
            run's start, at each evaluation and at its end. None in stores of schema 1.
    """

    run_id: str
    final_return_mean: float
    final_return_std: float
    timesteps: int
    seconds: float
    cpu_seconds: float
    wall_seconds: float
    pretrain_timesteps: int
    pretrain_seconds: float
    auc_steps: float
    auc_seconds: float
    n_evals: int
    stop_reason: str
    cpu_wall_ratio: float | None = None
    load_average: float | None = None

    @property
    def core_share(self) -> float | None:
        """The cores the run got, or None when unknown.

        That is ``cpu_wall_ratio``, or for stores of schema 1 (which lack it) CPU seconds over
        training seconds.
        """
        if self.cpu_wall_ratio is not None:
            return self.cpu_wall_ratio
        return self.cpu_seconds / self.seconds if self.seconds > 0 else None

    @property
    def contended(self) -> bool:
        """Whether the run got less than :data:`CONTENDED_RATIO` of a core."""
        share = self.core_share
        return share is not None and share < CONTENDED_RATIO


@dataclass(frozen=True)
class ThresholdRecord:
    """Time-to-threshold of one run for one threshold, as survival data.

    Attributes:
        run_id: The run.
        fraction: The threshold as a fraction of (optimal - random) above random.
        threshold: The threshold return.
        reached: Whether an evaluation's mean return reached ``threshold``.
        seconds: Training seconds at the first such evaluation; if not reached, the run's total
            training seconds (the censoring time).
        steps: Env steps at that evaluation (or the total, if censored).
        cpu_seconds: CPU seconds at that evaluation (or the total, if censored).
        eval_index: The evaluation that reached it, or None if censored.
        prev_steps: Env steps of the evaluation before the one that reached it (the crossing
            lies between the two, so ``(steps - prev_steps) / steps`` is how finely it was
            measured); None if censored, reached at the first evaluation, or in a store of
            schema 1.
        trivial_return: The return of the env's trivial policy (never flap, stand still,
            zero action, random Breakout) when the run was made: a threshold at or below it
            says little. None when unknown or in a store of schema 1.
    """

    run_id: str
    fraction: float
    threshold: float
    reached: bool
    seconds: float
    steps: int
    cpu_seconds: float
    eval_index: int | None
    prev_steps: int | None = None
    trivial_return: float | None = None

    @property
    def censored(self) -> bool:
        """True when the run never reached the threshold."""
        return not self.reached

    @property
    def resolution(self) -> float | None:
        """``(steps - prev_steps) / steps``: the crossing's relative uncertainty in env steps.

        None when unknown (censored, reached at the first evaluation, or not recorded).
        """
        if not self.reached or self.prev_steps is None or self.steps <= 0:
            return None
        return (self.steps - self.prev_steps) / self.steps

    @property
    def trivial(self) -> bool | None:
        """Whether the threshold is at or below the trivial-policy return (None: unknown)."""
        if self.trivial_return is None:
            return None
        return self.threshold <= self.trivial_return


@dataclass(frozen=True)
class SessionRecord:
    """One ``es-bench run`` invocation on the run directory.

    Attributes:
        session_id: 1, 2, ... in order.
        started_at: Unix time it started.
        finished_at: Unix time it ended normally, or None (running, or killed).
        command: The command line.
        provenance: Versions, git commit and machine info (see ``provenance.collect``).
    """

    session_id: int
    started_at: float
    finished_at: float | None
    command: str
    provenance: dict[str, Any]

    @property
    def cpu(self) -> str | None:
        """The CPU model the session ran on (``machine.cpu``), or None where it recorded none."""
        machine = self.provenance.get("machine")
        cpu = machine.get("cpu") if isinstance(machine, dict) else None
        return str(cpu) if cpu else None
