"""Run a protocol: validate, expand into runs, skip the finished ones, execute the rest.

``run_protocol`` is what ``es-bench run`` calls. The run directory (``--out``, default
``runs/<protocol name>``) holds:

* ``store.sqlite``: the results (see :mod:`es_bench.protocols.store`);
* ``protocol.yaml``: a copy of the protocol file as run;
* ``models/<run_id>.zip`` with ``save_models: true``;
* ``report/`` once a report is written (``es-bench report``).

Rerunning the same command resumes: finished runs are skipped, interrupted or failed ones are
redone from scratch; ``fresh=True`` (``--fresh``) deletes the store first. A lock file keeps
two invocations from working in one directory at once (the lock dies with its process, so a
``kill -9`` never leaves it stale).
"""

from __future__ import annotations

import fcntl
import os
import shlex
import shutil
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from es_bench.errors import ConfigError, EsBenchError
from es_bench.protocols.execution import provenance
from es_bench.protocols.execution.executors import make_executor
from es_bench.protocols.execution.progress import ProgressDisplay
from es_bench.protocols.execution.single_run import RunOutcome
from es_bench.protocols.store import RunRecord, Store, remove_store
from es_bench.protocols.study.defaults import settings_json
from es_bench.protocols.study.loader import LoadedProtocol, load_protocol
from es_bench.protocols.study.plan import (
    RunSpec,
    execution_order,
    expand,
    protocol_hash,
    resolve_thresholds,
)

DEFAULT_RUNS_DIR = "runs"
LOCK_FILENAME = ".lock"
#: Key of the stored resolved protocol (``Store.protocol_config()``) that holds every learning
#: setting of every entry and where it came from (:func:`~es_bench.protocols.study.defaults.settings_json`).
RESOLVED_DEFAULTS_KEY = "resolved_defaults"


@dataclass
class RunResult:
    """What ``run_protocol`` did.

    Attributes:
        run_dir: The run directory.
        total: Runs in the protocol.
        skipped: Runs already finished before this invocation.
        outcomes: Outcomes of the runs executed now.
    """

    run_dir: Path
    total: int
    skipped: int
    outcomes: list[RunOutcome] = field(default_factory=list)

    @property
    def failed(self) -> list[RunOutcome]:
        """Runs that failed in this invocation."""
        return [o for o in self.outcomes if o.status == "failed"]


def default_run_dir(name: str) -> Path:
    """``runs/<protocol name>`` under the current directory."""
    return Path(DEFAULT_RUNS_DIR) / name


def plan_protocol(loaded: LoadedProtocol) -> tuple[list[RunSpec], tuple[tuple[float, float], ...]]:
    """Resolve thresholds and expand a loaded protocol into its runs.

    Raises:
        ProtocolError: If the thresholds cannot be resolved.
    """
    try:
        thresholds = resolve_thresholds(loaded.protocol)
    except EsBenchError as exc:
        raise loaded.error(("threshold", "reference"), str(exc)) from None
    return expand(loaded.protocol, thresholds), thresholds


@contextmanager
def run_dir_lock(run_dir: Path) -> Iterator[None]:
    """Hold an exclusive lock on a run directory.

    Raises:
        ConfigError: If another process holds it.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / LOCK_FILENAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            other = path.read_text().strip() or "?"
            raise ConfigError(
                f"{run_dir}: another es-bench run (pid {other}) is working in this directory; "
                "wait for it or pick another --out"
            ) from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        yield
    finally:
        os.close(fd)


def _record(spec: RunSpec) -> RunRecord:
    return RunRecord(
        run_id=spec.run_id,
        label=spec.label,
        entry=spec.entry,
        algo=spec.algo,
        seed=spec.seed,
        grid_index=spec.grid_index,
        grid_point=spec.grid_point,
        pretrain_from=None if spec.pretrain is None else spec.pretrain.source,
        config=spec.config(),
    )


def _selected_entries(entries: Sequence[str], only: Sequence[str] | None) -> set[str]:
    """The entries to run: all, or those named in ``only`` (each must be an entry)."""
    if only is None:
        return set(entries)
    unknown = [name for name in only if name not in entries]
    if unknown or not only:
        raise ConfigError(
            f"--only names no algorithm entry of this protocol: got {', '.join(unknown) or 'nothing'}; "
            f"its entries are {', '.join(entries)}"
        )
    return set(only)


def run_protocol(
    path: str | Path,
    *,
    out: str | Path | None = None,
    jobs: int | None = None,
    fresh: bool = False,
    progress: bool = True,
    command: str | None = None,
    executor: str | None = None,
    address: str | None = None,
    only: Sequence[str] | None = None,
) -> RunResult:
    """Run (or resume) a protocol.

    Args:
        path: The protocol YAML file.
        out: The run directory (default ``runs/<name>``).
        jobs: Parallel runs (default: the protocol's ``executor.jobs``).
        fresh: Delete earlier results in ``out`` first.
        progress: Show progress on stderr.
        command: The command line to record (default: ``sys.argv``).
        executor: ``"local"`` or ``"ray"`` (default: the protocol's ``executor.kind``).
        address: Ray cluster address (default: the protocol's ``executor.address``).
        only: Run only these algorithm entries (every run is still registered, so the store
            and its report show the others as pending, and a later call without ``only`` runs
            them): a long study can fill one store in stages.

    Returns:
        What was run.

    Raises:
        ProtocolError: Bad protocol file.
        ConfigError: The run directory holds another protocol's results, or is in use.
    """
    loaded = load_protocol(path)
    p = loaded.protocol
    specs, thresholds = plan_protocol(loaded)
    selected = _selected_entries(p.algorithms, only)
    run_dir = Path(out) if out is not None else default_run_dir(p.name)
    n_jobs = jobs or p.executor.jobs
    kind = executor or p.executor.kind
    if kind == "ray":  # unset jobs: as many runs as the Ray cluster fits
        n_jobs = jobs or (p.executor.jobs if "jobs" in p.executor.model_fields_set else None)
    with run_dir_lock(run_dir):
        if fresh:
            remove_store(run_dir)
            shutil.rmtree(run_dir / "models", ignore_errors=True)
        with Store(run_dir, create=True) as store:
            store.init_protocol(
                name=p.name,
                protocol_hash=protocol_hash(p, thresholds),
                yaml_text=loaded.text,
                # the settings listing sits beside the protocol: it is in no hash, no run id
                resolved={
                    **p.model_dump(by_alias=True),
                    "resolved_thresholds": thresholds,
                    RESOLVED_DEFAULTS_KEY: settings_json(p),
                },
                source_path=str(path),
            )
            (run_dir / "protocol.yaml").write_text(loaded.text, encoding="utf-8")
            store.register_runs(_record(s) for s in specs)
            finished = {r.run_id for r in store.runs(status="finished")}
            todo = [
                s for s in execution_order(specs) if s.run_id not in finished and s.entry in selected
            ]
            session = store.begin_session(
                command or shlex.join(["es-bench", *sys.argv[1:]]),
                provenance.collect(threads_per_run=p.executor.threads_per_run, jobs=n_jobs),
            )
            n_selected = sum(s.entry in selected for s in specs)
            result = RunResult(run_dir, n_selected, n_selected - len(todo))
            runs = make_executor(kind, n_jobs, p.executor.threads_per_run, address or p.executor.address)
            display = ProgressDisplay(n_selected, result.skipped, enabled=progress)
            with display:
                for outcome in runs.run(todo, run_dir, session, display.on_event):
                    result.outcomes.append(outcome)
                    display.finished(outcome)
            store.end_session(session)
    return result
