"""Mid-run checkpoints: what a run saves every few minutes to go on after a kill.

A run with checkpoints on (``checkpoint_every_seconds`` of
:class:`~es_bench.protocols.execution.faults.FaultSettings`) keeps one checkpoint, replaced as it
goes, in ``RUN_DIR/checkpoints/<run_id>/``:

* ``model-<n>.zip``: ``model.save`` (ESAlgo: parameters, optimiser moments, both random
  generators, observation statistics, counters; DQN/PPO: network, optimiser, counters);
* ``replay_buffer-<n>.pkl``: DQN's replay buffer (``save_replay_buffer``);
* ``vecnormalize-<n>.pkl``: the VecNormalize statistics of a run that has them;
* ``state.json``: the rest (:class:`Checkpoint`): the phase and its env-step offset, the
  clocks, the learning curve so far, the load readings, and the names of the files above.

Each file is written under a temporary name, flushed to disk and renamed over the old one
(``os.replace``); ``state.json`` goes last, and the files of the checkpoint before are removed
only then, so a kill at any moment leaves the previous checkpoint or the new one, whole.

A checkpoint is taken at the start of a rollout (a generation of ES, a ``train_freq`` cycle of
DQN, an ``n_steps`` rollout of PPO), when the last one is at least ``checkpoint_every_seconds``
old and at least :data:`OVERHEAD_FACTOR` times as old as it took to write (so checkpoints cost
at most about 5% of the run, whatever the size of the replay buffer). The writing is paused
out of the training clocks, as evaluation is.

When the run is claimed again (``es-bench run`` resumed after a kill, or a retry), its
checkpoint is used if the store still holds the curve it saved (same points, written by that
attempt or an earlier one): the new attempt writes those points again under its own number
(the claim deleted them, with the points after the checkpoint, which are then redone), and the
model goes on from the checkpoint. ESAlgo goes on bit for bit. DQN and PPO go on as SB3 allows
(``load`` + ``load_replay_buffer`` + ``learn(reset_num_timesteps=False)``): the training env is
built anew and reset, and the global random generators are not restored, so the run is a valid
run but not the same bits as one never interrupted.

Model files are SB3 zips and pickles: a checkpoint is loaded only from the run directory that
wrote it, like any SB3 model file from a trusted source.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol

from es_bench.protocols.execution.clock import ClockReading, TrainingClock
from es_bench.protocols.execution.faults import Heartbeat
from es_bench.protocols.store import CurvePoint, Store
from es_bench.protocols.store.backup import fsync_dir, fsync_file

CHECKPOINTS_DIRNAME = "checkpoints"
STATE_FILENAME = "state.json"
FORMAT_VERSION = 1
#: A checkpoint waits at least this many times as long as the last one took to write.
OVERHEAD_FACTOR = 20.0


@dataclass
class Phase:
    """Where a run stands: the phase it trains and what the phases before it cost.

    Attributes:
        name: ``"pretrain"`` (the ES phase of a pretrained run) or ``"train"``.
        offset: Env steps of the run before this phase (ES phase and replay-buffer prefill).
        pretrain_seconds: Training seconds of the run before this phase.
    """

    name: str = "train"
    offset: int = 0
    pretrain_seconds: float = 0.0


@dataclass(frozen=True)
class Checkpoint:
    """A saved checkpoint: ``state.json`` of ``RUN_DIR/checkpoints/<run_id>/``.

    Attributes:
        run_id: The run.
        attempt: The store attempt that wrote it.
        number: 1 for the run's first checkpoint, then 2, 3, ... (the model files' suffix).
        phase: Where the run stood.
        steps: The model's ``num_timesteps`` (env steps of the phase).
        clock: The run's clocks.
        points: The learning curve so far.
        load_readings: The load averages read so far.
        files: File name by role (``model``, ``replay_buffer``, ``vecnormalize``).
        directory: Where the files are.
    """

    run_id: str
    attempt: int
    number: int
    phase: Phase
    steps: int
    clock: ClockReading
    points: tuple[CurvePoint, ...]
    load_readings: tuple[float, ...] = ()
    files: dict[str, str] = field(default_factory=dict)
    directory: Path = Path()

    @property
    def run_steps(self) -> int:
        """Env steps of the run at the checkpoint (the phase offset included)."""
        return self.phase.offset + self.steps

    def path(self, role: str) -> Path:
        """The file of ``role``."""
        return self.directory / self.files[role]

    def to_json(self) -> dict[str, Any]:
        """The ``state.json`` content."""
        return {
            "format": FORMAT_VERSION,
            "run_id": self.run_id,
            "attempt": self.attempt,
            "number": self.number,
            "phase": asdict(self.phase),
            "steps": self.steps,
            "clock": asdict(self.clock),
            "points": [{**asdict(p), "returns": list(p.returns)} for p in self.points],
            "load_readings": list(self.load_readings),
            "files": dict(self.files),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any], directory: Path) -> Checkpoint:
        """Read ``state.json`` content (KeyError, TypeError or ValueError if it is not one)."""
        if data["format"] != FORMAT_VERSION:
            raise ValueError(f"checkpoint format {data['format']}")
        points = tuple(CurvePoint(**{**p, "returns": tuple(p["returns"])}) for p in data["points"])
        return cls(
            run_id=str(data["run_id"]),
            attempt=int(data["attempt"]),
            number=int(data["number"]),
            phase=Phase(**data["phase"]),
            steps=int(data["steps"]),
            clock=ClockReading(**data["clock"]),
            points=points,
            load_readings=tuple(float(x) for x in data["load_readings"]),
            files={str(k): str(v) for k, v in data["files"].items()},
            directory=directory,
        )


def checkpoint_dir(run_dir: str | Path, run_id: str) -> Path:
    """``RUN_DIR/checkpoints/<run_id>``."""
    return Path(run_dir) / CHECKPOINTS_DIRNAME / run_id


def read(run_dir: str | Path, run_id: str) -> Checkpoint | None:
    """The run's checkpoint, or None if it has none (or an unreadable one, which is ignored)."""
    directory = checkpoint_dir(run_dir, run_id)
    try:
        data = json.loads((directory / STATE_FILENAME).read_text(encoding="utf-8"))
        ckpt = Checkpoint.from_json(data, directory)
    except (OSError, KeyError, TypeError, ValueError, AttributeError):
        return None
    if ckpt.run_id != run_id or not all(ckpt.path(role).is_file() for role in ckpt.files):
        return None
    return ckpt


def matches_store(ckpt: Checkpoint, store: Store) -> bool:
    """Whether the store still holds the run as the checkpoint left it.

    The run must be unfinished, claimed at least as often as when the checkpoint was written,
    and its curve must begin with the checkpoint's points. A store made anew (``--fresh``) or
    another directory's checkpoint fails this, and the run starts from zero.
    """
    try:
        run = store.run(ckpt.run_id)
    except KeyError:
        return False
    if run.status == "finished" or run.attempts < ckpt.attempt:
        return False
    curve = store.curve(ckpt.run_id)
    return tuple(curve[: len(ckpt.points)]) == ckpt.points


def resumable(run_dir: str | Path, run_id: str, store: Store) -> Checkpoint | None:
    """The run's checkpoint if it can be resumed from (read it before claiming the run)."""
    ckpt = read(run_dir, run_id)
    return ckpt if ckpt is not None and matches_store(ckpt, store) else None


def discard(run_dir: str | Path, run_id: str) -> None:
    """Delete the run's checkpoint (finished, or to start from zero); ``checkpoints/`` too once empty."""
    directory = checkpoint_dir(run_dir, run_id)
    shutil.rmtree(directory, ignore_errors=True)
    try:
        directory.parent.rmdir()
    except OSError:  # other runs' checkpoints are there, or it is gone
        pass


def write_atomically(path: Path, write: Callable[[Path], None]) -> None:
    """``write`` a temporary file beside ``path``, flush it to disk and rename it to ``path``."""
    tmp = path.with_name(path.name + ".tmp")
    write(tmp)
    fsync_file(tmp)
    os.replace(tmp, path)


def _write_model_files(model: Any, directory: Path, number: int) -> dict[str, str]:
    """Save the model, its replay buffer and VecNormalize statistics; return the file names."""
    files = {"model": f"model-{number}.zip"}
    write_atomically(directory / files["model"], lambda p: model.save(p))
    if getattr(model, "replay_buffer", None) is not None:
        files["replay_buffer"] = f"replay_buffer-{number}.pkl"
        write_atomically(directory / files["replay_buffer"], lambda p: model.save_replay_buffer(p))
    venv = model.get_vec_normalize_env()
    if venv is not None:
        files["vecnormalize"] = f"vecnormalize-{number}.pkl"
        write_atomically(directory / files["vecnormalize"], lambda p: venv.save(p))
    return files


def save(ckpt: Checkpoint, model: Any) -> Checkpoint:
    """Write a checkpoint of ``model`` with ``ckpt``'s state, atomically; return it with its files.

    Files of earlier checkpoints are removed once the new ``state.json`` is in place.
    """
    directory = ckpt.directory
    directory.mkdir(parents=True, exist_ok=True)
    files = _write_model_files(model, directory, ckpt.number)
    done = replace(ckpt, files=files)
    text = json.dumps(done.to_json(), sort_keys=True)
    write_atomically(directory / STATE_FILENAME, lambda p: p.write_text(text, encoding="utf-8"))
    fsync_dir(directory)
    keep = {STATE_FILENAME, *files.values()}
    for path in directory.iterdir():
        if path.name not in keep:
            path.unlink(missing_ok=True)
    return done


def load_model(ckpt: Checkpoint, cls: Any, env: Any) -> Any:
    """Load the checkpoint's model of class ``cls`` on ``env``, with its replay buffer and VecNormalize.

    Args:
        ckpt: The checkpoint.
        cls: The algorithm class (``ESAlgo``, ``DQN``, ``PPO``, ...).
        env: What the model was built on: an env id or ``gym.Env`` for ESAlgo, the raw
            training VecEnv for SB3 (wrapped here in the saved VecNormalize, if any).
    """
    if "vecnormalize" in ckpt.files:
        from stable_baselines3.common.vec_env import VecNormalize

        env = VecNormalize.load(str(ckpt.path("vecnormalize")), env)
    model = cls.load(ckpt.path("model"), env=env)
    if "replay_buffer" in ckpt.files:
        model.load_replay_buffer(ckpt.path("replay_buffer"))
    return model


class RunProgress(Protocol):
    """What a checkpoint keeps of the run besides its model (the run's recorder)."""

    clock: TrainingClock
    points: list[CurvePoint]
    load_readings: list[float]
    heartbeat: Heartbeat | None


class Checkpointer:
    """Take a run's checkpoints when they are due.

    Args:
        run_dir: The run directory.
        run_id: The run.
        attempt: The store attempt the run is in.
        every_seconds: Seconds between checkpoints (0: at every rollout start, subject to
            :data:`OVERHEAD_FACTOR`).
        progress: The run's recorder (clocks, curve, load readings, heartbeat).
        after: The checkpoint the run resumed from, if any (numbering goes on from it).
    """

    def __init__(
        self,
        run_dir: str | Path,
        run_id: str,
        attempt: int,
        every_seconds: float,
        progress: RunProgress,
        after: Checkpoint | None = None,
    ) -> None:
        self.directory = checkpoint_dir(run_dir, run_id)
        self.run_id = run_id
        self.attempt = attempt
        self.every = float(every_seconds)
        self.progress = progress
        self.number = 0 if after is None else after.number
        self.saved = 0
        self.save_seconds = 0.0
        self._next = time.monotonic() + self.every

    def due(self) -> bool:
        """Whether a checkpoint is due now."""
        return time.monotonic() >= self._next

    def save(self, model: Any, phase: Phase) -> Checkpoint:
        """Write a checkpoint of ``model`` at ``phase`` (paused out of the training clocks)."""
        p = self.progress
        t0 = time.monotonic()
        with p.clock.paused():
            if p.heartbeat is not None:
                p.heartbeat.beat()
            self.number += 1
            ckpt = Checkpoint(
                run_id=self.run_id,
                attempt=self.attempt,
                number=self.number,
                phase=Phase(phase.name, phase.offset, phase.pretrain_seconds),
                steps=int(model.num_timesteps),
                clock=p.clock.reading(),
                points=tuple(p.points),
                load_readings=tuple(p.load_readings),
                directory=self.directory,
            )
            ckpt = save(ckpt, model)
            if p.heartbeat is not None:
                p.heartbeat.beat()
        took = time.monotonic() - t0
        self.saved += 1
        self.save_seconds += took
        self._next = time.monotonic() + max(self.every, OVERHEAD_FACTOR * took)
        return ckpt


def rewrite_curve(store: Any, ckpt: Checkpoint, attempt: int) -> None:
    """Write the checkpoint's curve points again under ``attempt`` (the claim deleted them)."""
    for point in ckpt.points:
        store.add_eval(ckpt.run_id, attempt, point)


__all__ = [
    "CHECKPOINTS_DIRNAME",
    "OVERHEAD_FACTOR",
    "Checkpoint",
    "Checkpointer",
    "Phase",
    "checkpoint_dir",
    "discard",
    "load_model",
    "matches_store",
    "read",
    "resumable",
    "rewrite_curve",
    "save",
]
