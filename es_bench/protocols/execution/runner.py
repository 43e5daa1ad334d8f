"""Run a protocol: validate, expand into runs, skip the finished ones, execute the rest.

``run_protocol`` is what ``es-bench run`` calls. The run directory (``--out``, default
``runs/<protocol name>``) holds:

* ``.es_bench_run.json``: the manifest, written when es_bench first works in the directory; it
  marks the directory as a run directory and lists what es_bench writes there;
* ``store.sqlite`` (with ``-wal``/``-shm`` while open): the results (see
  :mod:`es_bench.protocols.store`);
* ``protocol.yaml``: a copy of the protocol file as run;
* ``models/<run_id>.zip`` with ``save_models: true``;
* ``report/`` once a report is written (``es-bench report``);
* ``checkpoints/<run_id>/``: mid-run checkpoints, when they are on;
* ``.lock``: held while an ``es-bench run`` works there.

Rerunning the same command resumes: finished runs are skipped, interrupted or failed ones are
redone from scratch. A protocol grown by new seeds, grid values or entries extends the
directory (see :meth:`~es_bench.protocols.store.Store.init_protocol`). ``fresh=True``
(``--fresh``) deletes what es_bench made there first, and only that: files of yours beside them
stay. A non-empty directory that is not a run directory (no manifest, no es_bench store) is
refused, with or without ``--fresh``, so no file of yours is overwritten or deleted. A lock file
keeps two invocations from working in one directory at once (the lock dies with its process,
so a ``kill -9`` never leaves it stale).
"""

from __future__ import annotations

import errno
import fcntl
import itertools
import json
import os
import re
import shlex
import shutil
import stat
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from es_bench.errors import ConfigError, EsBenchError
from es_bench.protocols.execution import provenance
from es_bench.protocols.execution.executors import make_executor
from es_bench.protocols.execution.faults import FaultSettings
from es_bench.protocols.execution.progress import ProgressDisplay
from es_bench.protocols.execution.run_records import run_record
from es_bench.protocols.execution.search import SearchPlan
from es_bench.protocols.execution.single_run import RunOutcome
from es_bench.protocols.store import (
    CONTENDED_RATIO,
    LOCK_FILENAME,
    STORE_COMPANIONS,
    STORE_FILENAME,
    DamagedStoreError,
    Store,
    is_es_bench_store,
    write_atomic,
)
from es_bench.protocols.study.defaults import settings_json
from es_bench.protocols.study.loader import LoadedProtocol, load_protocol
from es_bench.protocols.study.plan import (
    ID_LENGTH,
    RunSpec,
    execution_order,
    expand,
    protocol_hash,
    resolve_thresholds,
)

DEFAULT_RUNS_DIR = "runs"
#: Tries at the lock (a report probing it holds it for an instant: see store.liveness).
_LOCK_TRIES = 5
MANIFEST_FILENAME = ".es_bench_run.json"
PROTOCOL_COPY = "protocol.yaml"
MODELS_DIRNAME = "models"
REPORT_DIRNAME = "report"
CHECKPOINTS_DIRNAME = "checkpoints"  # as named by checkpoints.py: checkpoints/<run_id>/
#: What es_bench writes in a run directory (folders end with ``/``): the manifest lists these,
#: and ``--fresh`` deletes these and nothing else.
RUN_DIR_ENTRIES = (
    MANIFEST_FILENAME,
    LOCK_FILENAME,
    STORE_FILENAME,
    *(STORE_FILENAME + suffix for suffix in STORE_COMPANIONS),
    PROTOCOL_COPY,
    f"{MODELS_DIRNAME}/",
    f"{REPORT_DIRNAME}/",
    f"{CHECKPOINTS_DIRNAME}/",
)
#: The entries es_bench writes inside its folders (as named by single_run.py's
#: ``models/<run_id>.zip``, report.py's pages and figures, checkpoints.py's
#: ``checkpoints/<run_id>/``), temporary files included: inside those folders ``--fresh``
#: deletes only these.
_MADE_INSIDE = {
    MODELS_DIRNAME: re.compile(rf"[0-9a-f]{{{ID_LENGTH}}}\.zip"),
    CHECKPOINTS_DIRNAME: re.compile(rf"[0-9a-f]{{{ID_LENGTH}}}"),
    REPORT_DIRNAME: re.compile(r"report\.md|curves_\w+\.png|grid_\w+\.png|\..+\.tmp-\d+(\.png)?"),
}
_SHOWN_PATH = 100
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


def _shown(path: Path) -> str:
    """A path for a one-line message (a very long one is cut in the middle)."""
    text = str(path)
    if len(text) <= _SHOWN_PATH:
        return text
    half = _SHOWN_PATH // 2
    return f"{text[:half]}...{text[-half:]} ({len(text)} characters)"


def _os_problem(run_dir: Path, exc: OSError, doing: str) -> ConfigError:
    """A one-line ConfigError for an OSError met while preparing the run directory."""
    reason = exc.strerror or type(exc).__name__
    if exc.errno == errno.ENAMETOOLONG:
        fix = "use a shorter --out"
    elif exc.errno == errno.ENOTDIR:
        fix = "a part of the path is a file, not a directory; check --out"
    elif exc.errno in (errno.ENOSPC, errno.EDQUOT):
        fix = "free some space, then rerun the same command"
    else:
        fix = "pick a writable directory for --out"
    return ConfigError(f"--out {_shown(run_dir)}: cannot {doing} ({reason}); {fix}")


def resolve_run_dir(out: str | Path | None, name: str) -> Path:
    """The run directory: ``out``, or ``runs/<protocol name>`` when it is None.

    Raises:
        ConfigError: If ``out`` is an empty string (it would mean the current directory).
    """
    if out is None:
        return default_run_dir(name)
    if not str(out).strip():
        raise ConfigError(
            f"--out: got {str(out)!r}, an empty path; give a run directory, e.g. --out runs/{name}"
        )
    return Path(out)


def _not_a_directory(path: Path) -> str | None:
    """What ``path`` is when it exists but is not a directory (None: a directory, or absent).

    Raises:
        ConfigError: If the path cannot even be looked at (too long, a parent is a file, ...).
    """
    try:
        os.lstat(path)
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise _os_problem(path, exc, "use this path") from None
    try:
        mode = path.stat().st_mode
    except OSError:
        return "a broken symbolic link"
    if stat.S_ISDIR(mode):
        return None
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode):
        return "a pipe or socket"
    return "a file"


def is_run_dir(path: Path) -> bool:
    """Whether ``path`` (an existing directory) is one es_bench may work in.

    It is when it is empty (or holds only a lock file), holds the manifest, or holds an
    es_bench results store (a run directory made before the manifest existed).

    Raises:
        ConfigError: If the directory cannot be listed, or holds no manifest and a damaged store
            (es_bench cannot tell whether it made it).
    """
    try:
        names = {entry.name for entry in os.scandir(path)}
    except OSError as exc:
        raise _os_problem(path, exc, "list the directory") from None
    if names <= {LOCK_FILENAME} or MANIFEST_FILENAME in names:
        return True
    if STORE_FILENAME not in names:
        return False
    try:
        return is_es_bench_store(path / STORE_FILENAME)
    except DamagedStoreError as exc:
        raise ConfigError(
            f"--out {_shown(path)}: no {MANIFEST_FILENAME}, and its {STORE_FILENAME} is damaged, so "
            f"es_bench cannot tell that it made this directory ({exc}); restore it from a backup, "
            "or move it aside and pick another --out"
        ) from None


def check_run_dir(run_dir: Path, fresh: bool) -> None:
    """Refuse an ``--out`` that is not a directory, or a non-empty one es_bench did not make.

    Raises:
        ConfigError: Saying what ``--out`` is and what to give instead; nothing is written.
    """
    kind = _not_a_directory(run_dir)
    if kind is not None:
        raise ConfigError(
            f"--out {_shown(run_dir)}: is {kind}, not a directory; give a new or existing run directory"
        )
    if run_dir.is_dir() and not is_run_dir(run_dir):
        effect = "so --fresh deletes nothing there" if fresh else "so that no file of yours is overwritten"
        raise ConfigError(
            f"--out {_shown(run_dir)}: not empty and not an es_bench run directory (no "
            f"{MANIFEST_FILENAME} or results store), {effect}; pick an empty or new directory"
        )


def make_run_dir(run_dir: Path) -> None:
    """Create the run directory (and its parents).

    Raises:
        ConfigError: If it cannot be created (read-only, name too long, a parent is a file).
    """
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _os_problem(run_dir, exc, "create the run directory") from None


def write_manifest(run_dir: Path) -> Path:
    """Write (or rewrite) the run directory's manifest, keeping its creation time.

    Returns:
        The manifest's path.
    """
    path = run_dir / MANIFEST_FILENAME
    created = time.time()
    try:
        created = float(json.loads(path.read_text(encoding="utf-8"))["created_at"])
    except (OSError, ValueError, KeyError, TypeError):
        pass
    manifest = {
        "format": 1,
        "written_by": "es_bench",
        "created_at": created,
        "note": "an es-bench run directory: --fresh deletes the entries below and nothing else",
        "entries": list(RUN_DIR_ENTRIES),
    }
    return write_atomic(path, json.dumps(manifest, indent=2) + "\n")


def _manifest_entries(run_dir: Path) -> list[str]:
    """The manifest's entries that es_bench makes (all of them without a readable manifest)."""
    try:
        listed = json.loads((run_dir / MANIFEST_FILENAME).read_text(encoding="utf-8"))["entries"]
    except (OSError, ValueError, KeyError, TypeError):
        return list(RUN_DIR_ENTRIES)
    return [e for e in RUN_DIR_ENTRIES if isinstance(listed, list) and e in listed]


def _remove_made_inside(folder: Path, pattern: re.Pattern[str]) -> None:
    """Delete what es_bench made in ``folder``, then the folder if nothing else is left.

    A matching file (or link) is unlinked; a matching folder (a run's checkpoint folder, all
    es_bench's) is removed with what it holds.
    """
    for entry in folder.iterdir():
        if not pattern.fullmatch(entry.name):
            continue
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()
    if not any(folder.iterdir()):
        folder.rmdir()


def remove_run_files(run_dir: Path) -> None:
    """``--fresh``: delete what es_bench made in a run directory, and nothing else.

    The lock file and the manifest stay (the lock is held now; the manifest is rewritten).

    Raises:
        ConfigError: If a file cannot be deleted.
    """
    try:
        for entry in _manifest_entries(run_dir):
            if entry in (LOCK_FILENAME, MANIFEST_FILENAME):
                continue
            path = run_dir / entry.rstrip("/")
            if entry.endswith("/"):
                if path.is_dir() and not path.is_symlink():
                    _remove_made_inside(path, _MADE_INSIDE[entry.rstrip("/")])
            elif path.is_file() or path.is_symlink():
                path.unlink()
    except OSError as exc:
        raise _os_problem(run_dir, exc, "delete earlier results (--fresh)") from None


def _flock_soon(fd: int) -> None:
    """Take the exclusive lock, trying again for a moment (a report's probe holds it briefly).

    Raises:
        BlockingIOError: If another process still holds it.
    """
    for i in range(_LOCK_TRIES):
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            return
        except BlockingIOError:
            if i == _LOCK_TRIES - 1:
                raise
            time.sleep(0.05)


@contextmanager
def run_dir_lock(run_dir: Path) -> Iterator[None]:
    """Hold an exclusive lock on a run directory.

    Raises:
        ConfigError: If another process holds it, or the directory cannot be written.
    """
    make_run_dir(run_dir)
    path = run_dir / LOCK_FILENAME
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise _os_problem(run_dir, exc, "write in the run directory") from None
    try:
        try:
            _flock_soon(fd)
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


def prepare_run_dir(run_dir: Path, fresh: bool) -> None:
    """Inside the lock: ``--fresh`` deletes what es_bench made, then the manifest is written.

    Raises:
        ConfigError: If the directory cannot be written.
    """
    if fresh:
        remove_run_files(run_dir)
    try:
        write_manifest(run_dir)
    except OSError as exc:
        raise _os_problem(run_dir, exc, "write in the run directory") from None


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


RERUN_CHOICES: tuple[str | None, ...] = (None, "contended", "other-cpu")
"""What ``run_protocol(rerun=...)`` (``es-bench run --rerun``) accepts."""


def _reset_other_cpu(store: Store, candidates: set[str], progress: bool, run_dir: Path) -> None:
    """Put the finished runs among ``candidates`` that ran on another CPU back to pending.

    ``--rerun other-cpu``: the runs whose session recorded a ``machine.cpu`` other than this
    machine's run again here, so that the entries' seconds (and what a seconds budget buys)
    come from one machine. Runs whose session recorded no CPU are kept.
    """
    here = provenance.machine_info()["cpu"]
    cpu_of = {s.session_id: s.cpu for s in store.sessions()}
    other = sorted(
        r.run_id for r in store.runs(status="finished")
        if r.run_id in candidates and cpu_of.get(r.session_id) not in (None, here)
    )
    n = store.reset_runs(other)
    if progress:
        print(
            f"{run_dir}: {n} run(s) that ran on another CPU than this machine's ({here}) "
            "put back to pending; they run again now",
            file=sys.stderr,
        )


def _reset_contended(store: Store, candidates: set[str], progress: bool, run_dir: Path) -> None:
    """Put the contended finished runs among ``candidates`` back to pending (``--rerun contended``)."""
    contended = sorted(
        run_id for run_id, final in store.final_metrics().items()
        if run_id in candidates and final.contended
    )
    n = store.reset_runs(contended)
    if progress:
        print(
            f"{run_dir}: {n} contended run(s) (less than {CONTENDED_RATIO:.0%} of a core) "
            "put back to pending; they run again now",
            file=sys.stderr,
        )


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
    rerun: str | None = None,
) -> RunResult:
    """Run (or resume) a protocol.

    Args:
        path: The protocol YAML file.
        out: The run directory (default ``runs/<name>``).
        jobs: Parallel runs (default: the protocol's ``executor.jobs``).
        fresh: Delete what es_bench made in ``out`` first (and nothing else).
        progress: Show progress on stderr.
        command: The command line to record (default: ``sys.argv``).
        executor: ``"local"`` or ``"ray"`` (default: the protocol's ``executor.kind``).
        address: Ray cluster address (default: the protocol's ``executor.address``).
        only: Run only these algorithm entries (every run is still registered, so the store
            and its report show the others as pending, and a later call without ``only`` runs
            them): a long study can fill one store in stages.
        rerun: ``"contended"``: first put the finished runs (of the selected entries) that got
            less than 90% of a core back to pending, deleting their results, so that they run
            again on a quieter machine. Their env steps come out the same; their seconds do not.
            ``"other-cpu"``: the same for the finished runs that ran on a machine whose CPU is
            not this one's, so that the selected entries' seconds come from one machine.

    Returns:
        What was run.

    Raises:
        ProtocolError: Bad protocol file.
        ConfigError: ``out`` is empty, not a directory, a non-empty directory es_bench did not
            make, not writable, in use, or holds results this protocol would change.
    """
    loaded = load_protocol(path)
    p = loaded.protocol
    specs, thresholds = plan_protocol(loaded)
    selected = _selected_entries(p.algorithms, only)
    if rerun not in RERUN_CHOICES:
        raise ConfigError(f"--rerun: got {rerun!r}; use one of: {', '.join(map(str, RERUN_CHOICES[1:]))}")
    run_dir = resolve_run_dir(out, p.name)
    check_run_dir(run_dir, fresh)
    n_jobs = jobs or p.executor.jobs
    kind = executor or p.executor.kind
    faults = FaultSettings.from_protocol(p.executor)  # the ES_BENCH_* variables override it
    if kind == "ray":  # unset jobs: as many runs as the Ray cluster fits
        n_jobs = jobs or (p.executor.jobs if "jobs" in p.executor.model_fields_set else None)
    with run_dir_lock(run_dir):
        prepare_run_dir(run_dir, fresh)
        with Store(run_dir, create=True) as store:  # run_dir exists: its store.sqlite
            searches = SearchPlan(p, thresholds, store, selected)  # the entries with a search: (trials)
            grew = store.init_protocol(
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
                run_ids={s.run_id for s in specs} | searches.stored_ids,
            )
            _write_protocol_copy(run_dir, loaded.text)
            known = {r.run_id for r in store.runs()}
            store.register_runs(run_record(s) for s in specs)
            if grew and progress:
                new = sum(s.run_id not in known for s in specs)
                print(f"{run_dir}: the study grows by {new} run(s); finished runs are kept", file=sys.stderr)
            if rerun is not None:
                reset = _reset_contended if rerun == "contended" else _reset_other_cpu
                reset(store, {s.run_id for s in specs if s.entry in selected}, progress, run_dir)
            finished = {r.run_id for r in store.runs(status="finished")}
            todo = [
                s for s in execution_order(specs) if s.run_id not in finished and s.entry in selected
            ]
            n_selected = sum(s.entry in selected for s in specs) + searches.total
            result = RunResult(run_dir, n_selected, n_selected - len(todo) - (searches.total - searches.done))
            if result.skipped == n_selected:  # nothing left: record no session that ran nothing
                if progress:
                    done = f"all {n_selected} selected runs are finished; nothing to run"
                    print(f"{_shown(run_dir)}: {done}", file=sys.stderr)
                return result
            session = store.begin_session(
                command or shlex.join(["es-bench", *sys.argv[1:]]),
                provenance.collect(threads_per_run=p.executor.threads_per_run, jobs=n_jobs),
            )
            runs = make_executor(
                kind, n_jobs, p.executor.threads_per_run, address or p.executor.address, faults
            )
            display = ProgressDisplay(n_selected, result.skipped, enabled=progress)
            with display:
                for outcome in itertools.chain(
                    runs.run(todo, run_dir, session, display.on_event),
                    searches.run(runs, run_dir, session, display.on_event),  # after the fixed runs
                ):
                    result.outcomes.append(outcome)
                    display.finished(outcome)
            store.end_session(session)
            store.checkpoint(truncate=True)  # store.sqlite alone holds the whole session
    return result


def _write_protocol_copy(run_dir: Path, text: str) -> None:
    """Write ``RUN_DIR/protocol.yaml`` atomically.

    Raises:
        ConfigError: If it cannot be written.
    """
    try:
        write_atomic(run_dir / PROTOCOL_COPY, text)
    except OSError as exc:
        raise _os_problem(run_dir, exc, f"write {PROTOCOL_COPY}") from None
