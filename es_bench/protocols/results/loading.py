"""A run directory's results, read from its store and grouped into configurations.

:func:`load_results` reads a run directory's store (through :class:`~es_bench.protocols.store.
Store`'s read API only) and groups its runs by *algorithm entry x grid point*: the seeds of
one configuration (:class:`Group`). Only finished runs enter a group's ``runs``; unfinished
and failed runs are kept in ``unfinished`` so a report never silently drops them. A run the
store holds as ``running`` whose ``es-bench run`` is gone (killed, the run directory's lock free)
is read with the status ``interrupted`` (:mod:`es_bench.protocols.store.liveness`). The
statistics are computed from these groups by :mod:`.summary`.
"""

from __future__ import annotations

import shlex
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from es_bench.protocols.store import (
    INTERRUPTED,
    CurvePoint,
    FinalMetrics,
    RunRecord,
    SessionRecord,
    Store,
    ThresholdRecord,
    interrupted,
    live_session,
    store_path,
)

__all__ = [
    "INTERRUPTED",
    "Group",
    "Results",
    "RunData",
    "budget_text",
    "dig",
    "distinct_provenance",
    "load_results",
    "portable_command",
    "provenance_fields",
    "status_text",
]

#: How each run status reads in the report and the terminal summary.
_STATUS_TEXT = {INTERRUPTED: "interrupted (rerun to resume)"}


def status_text(status: str) -> str:
    """A run status for people: ``interrupted (rerun to resume)``, the others as they are."""
    return _STATUS_TEXT.get(status, status)


@dataclass(frozen=True)
class RunData:
    """One finished run with everything the store recorded for it.

    Attributes:
        run: The run's record.
        curve: Its evaluations, in order.
        final: Its final metrics.
        thresholds: Its time-to-threshold records, by fraction.
    """

    run: RunRecord
    curve: Sequence[CurvePoint]
    final: FinalMetrics
    thresholds: Mapping[float, ThresholdRecord]


@dataclass(frozen=True)
class Group:
    """The seeds of one configuration: an algorithm entry at one grid point.

    Attributes:
        label: ``entry`` or ``entry[k=v, ...]`` for a grid point.
        entry: The protocol's algorithm entry name.
        algo: The algorithm class name.
        grid_index: The grid point's index within the entry.
        grid_point: The grid values (``{}`` without a grid).
        pretrain_from: The ES entry the runs are pretrained from, or None.
        runs: The finished runs, by seed.
        unfinished: Runs of this configuration that are not finished (pending, running,
            interrupted, failed).
    """

    label: str
    entry: str
    algo: str
    grid_index: int
    grid_point: Mapping[str, Any]
    pretrain_from: str | None
    runs: Sequence[RunData]
    unfinished: Sequence[RunRecord] = field(default_factory=tuple)

    @property
    def config_label(self) -> str:
        """The grid values as ``k=v, ...`` (``"default"`` without a grid)."""
        return _grid_label(self.grid_point) if self.grid_point else "default"

    @property
    def seeds(self) -> list[int]:
        """Seeds of the finished runs, ascending."""
        return sorted(r.run.seed for r in self.runs)


@dataclass(frozen=True)
class Results:
    """Everything a report needs from one run directory.

    Attributes:
        name: The run directory's name.
        protocol_name: The protocol's ``name``.
        protocol: The resolved protocol (plain dict).
        env_id: The env id the protocol runs.
        sessions: Every ``es-bench run`` invocation, oldest first.
        groups: One group per entry x grid point, in protocol order.
        fractions: Every threshold fraction present, ascending.
        threshold_values: Threshold return per fraction.
        source: The run directory as it was given to :func:`load_results` ("" if unknown).
    """

    name: str
    protocol_name: str
    protocol: Mapping[str, Any]
    env_id: str
    sessions: Sequence[SessionRecord]
    groups: Sequence[Group]
    fractions: Sequence[float]
    threshold_values: Mapping[float, float]
    source: str = ""

    @property
    def command(self) -> str:
        """The command of the first ``es-bench run`` on this directory (how to reproduce)."""
        if self.sessions and self.sessions[0].command:
            return self.sessions[0].command
        return f"es-bench run <protocol {self.protocol_name}>"

    @property
    def provenance(self) -> list[dict[str, str]]:
        """Distinct (es_bench version, commit, hardware) of every session, sorted."""
        return distinct_provenance(self.sessions)

    def group_sessions(self, *groups: Group) -> list[SessionRecord]:
        """The sessions that ran some configurations' finished runs, oldest first.

        Every session when the store did not record which session ran a run.
        """
        ids = {r.run.session_id for g in groups for r in g.runs}
        ran = [s for s in self.sessions if s.session_id in ids]
        return ran or list(self.sessions)

    def reproduce_commands(self, groups: Sequence[Group], run_dir: str) -> list[str]:
        """The distinct commands of the sessions that ran ``groups``' finished runs, in order.

        Each names the run directory as ``run_dir`` (:func:`portable_command`).
        """
        commands: list[str] = []
        for session in self.group_sessions(*groups):
            command = portable_command(session.command, run_dir) if session.command else self.command
            if command not in commands:
                commands.append(command)
        return commands or [self.command]


def portable_command(command: str, run_dir: str) -> str:
    """A recorded ``es-bench run`` command with its ``--out`` replaced by ``run_dir``.

    A session records its command as typed, often with an absolute ``--out``; reports and
    leaderboards name the run directory as they were given it (the leaderboard: as its
    ``sources.txt`` does), so the command reads the same on any machine.

    Args:
        command: The command line the store recorded.
        run_dir: The run directory as the page names it.

    Returns:
        The command with its ``--out DIR`` / ``--out=DIR`` pointing at ``run_dir``; the
        command as recorded if it cannot be split.
    """
    try:
        tokens = shlex.split(command)
    except ValueError:
        return command
    for i, token in enumerate(tokens):
        if token == "--out" and i + 1 < len(tokens):
            tokens[i + 1] = run_dir
        elif token.startswith("--out="):
            tokens[i] = f"--out={run_dir}"
    return shlex.join(tokens)


def distinct_provenance(sessions: Iterable[SessionRecord]) -> list[dict[str, str]]:
    """Distinct (es_bench version, commit, hardware) of some sessions, sorted."""
    seen = {tuple(sorted(provenance_fields(s.provenance).items())) for s in sessions}
    return [dict(items) for items in sorted(seen)]


def _short(value: Any) -> str:
    """Compact text for a hyperparameter value."""
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _grid_label(grid_point: Mapping[str, Any]) -> str:
    """Grid values as ``k=v, ...`` sorted by key."""
    return ", ".join(f"{k}={_short(v)}" for k, v in sorted(grid_point.items()))


def dig(mapping: Any, *keys: str) -> Any:
    """``mapping[k1][k2]...`` or None when any level is missing or not a mapping."""
    for key in keys:
        if not isinstance(mapping, Mapping) or key not in mapping:
            return None
        mapping = mapping[key]
    return mapping


def _env_id(protocol: Mapping[str, Any], runs: Sequence[RunRecord]) -> str:
    """The env id from the resolved protocol, or from a run's resolved config."""
    for source in [protocol, *(r.config for r in runs)]:
        env = source.get("env") if isinstance(source, Mapping) else None
        if isinstance(env, str):
            return env
        for candidate in (dig(env, "id"), dig(source, "env_id")):
            if isinstance(candidate, str):
                return candidate
    return "unknown-env"


def _budget_parts(budget: Any) -> list[str]:
    """``["1,000,000 steps", "600 s"]`` from a budget mapping (missing parts skipped)."""
    parts = []
    if isinstance(budget, Mapping):
        if budget.get("timesteps"):
            parts.append(f"{int(budget['timesteps']):,} steps")
        if budget.get("seconds"):
            parts.append(f"{float(budget['seconds']):g} s")
    return parts


def budget_text(protocol: Mapping[str, Any], entry: str, grid_point: Mapping[str, Any] | None = None) -> str:
    """Describe an entry's training budget, including any charged ES pretraining.

    Args:
        protocol: The resolved protocol.
        entry: The algorithm entry.
        grid_point: The configuration's grid values: ``budget.*`` and ``pretrain.*`` keys
            (e.g. ``pretrain.timesteps``) override the entry's.

    Returns:
        E.g. ``"1,000,000 steps"``, ``"1,000,000 steps or 3600 s"`` (whichever comes first) or
        ``"500,000 steps (incl. ES pretraining 200,000 steps)"``; ``"?"`` when unknown.
    """
    spec = dig(protocol, "algorithms", entry)
    budget = dig(spec, "budget") or dig(protocol, "budget")
    pre = dig(spec, "pretrain")
    for key, value in (grid_point or {}).items():
        section, _, name = str(key).partition(".")
        if section == "budget" and name and isinstance(budget, Mapping):
            budget = {**budget, name: value}
        elif section == "pretrain" and name and isinstance(pre, Mapping):
            pre = {**pre, name: value}
    text = " or ".join(_budget_parts(budget)) or "?"
    if isinstance(pre, Mapping):
        pre_text = " or ".join(_budget_parts(pre)) or "?"
        counted = pre.get("counts_toward_budget", True)
        text += f" ({'incl.' if counted else 'plus'} ES pretraining {pre_text})"
    return text


def provenance_fields(provenance: Mapping[str, Any]) -> dict[str, str]:
    """Pick the es_bench version, git commit and a one-line hardware description.

    Reads the layout of ``es_bench.protocols.execution.provenance.collect``: ``es_bench``,
    ``git.commit``/``git.dirty``, ``machine.cpu``/``usable_cores``/``memory_gib``, ``jobs`` and
    ``threads_per_run``.

    Args:
        provenance: A session's provenance dict (see the store's ``sessions`` table).

    Returns:
        ``{"es_bench": ..., "commit": ..., "hardware": ...}``; ``"?"`` where unknown. A commit
        from a dirty tree gets a ``+dirty`` suffix.
    """
    version = dig(provenance, "es_bench")
    commit = dig(provenance, "git", "commit")
    dirty = dig(provenance, "git", "dirty")
    machine = dig(provenance, "machine") or {}
    parts = [str(machine["cpu"])] if machine.get("cpu") else []
    if machine.get("usable_cores"):
        parts.append(f"{machine['usable_cores']} usable cores")
    if machine.get("memory_gib"):
        parts.append(f"{machine['memory_gib']:g} GiB")
    jobs, threads = dig(provenance, "jobs"), dig(provenance, "threads_per_run")
    if jobs:
        text = f"{jobs} parallel run{'s' if jobs != 1 else ''}"
        if threads:
            text += f" x {threads} thread{'s' if threads != 1 else ''}"
        parts.append(text)
    return {
        "es_bench": "?" if not version else str(version),
        "commit": "?" if not commit else str(commit)[:12] + ("+dirty" if dirty else ""),
        "hardware": ", ".join(parts) or "?",
    }


def load_results(run_dir: Path) -> Results:
    """Read a run directory's store and group its runs by entry x grid point.

    Args:
        run_dir: The ``--out`` directory of an ``es-bench run`` (or its ``store.sqlite``).

    Returns:
        The grouped results (``source``: ``run_dir`` as given).

    Raises:
        ConfigError: If the directory holds no store, or it is foreign or damaged.
    """
    with Store(run_dir, readonly=True) as store:  # a report never changes the store on disk
        protocol = store.protocol_config()
        protocol_name = store.protocol_name() or Path(run_dir).name
        sessions = store.sessions()
        runs = store.runs()
        curves = store.curves()
        finals = store.final_metrics()
        thresholds = store.thresholds()
    live = live_session(store_path(run_dir).parent, sessions)
    runs = [replace(r, status=INTERRUPTED) if interrupted(r, live) else r for r in runs]
    keyed: dict[tuple[str, int], list[RunRecord]] = {}
    for r in runs:  # protocol order: first appearance of (entry, grid index)
        keyed.setdefault((r.entry, r.grid_index), []).append(r)
    groups = []
    fractions: dict[float, float] = {}
    for (entry, grid_index), members in keyed.items():
        done, unfinished = [], []
        for r in sorted(members, key=lambda m: (m.seed, m.run_id)):
            if r.status == "finished" and r.run_id in finals:
                by_fraction = {t.fraction: t for t in thresholds.get(r.run_id, [])}
                for t in by_fraction.values():
                    fractions.setdefault(t.fraction, t.threshold)
                curve = tuple(curves.get(r.run_id, []))
                done.append(RunData(r, curve, finals[r.run_id], by_fraction))
            else:
                unfinished.append(r)
        head = members[0]
        label = f"{entry}[{_grid_label(head.grid_point)}]" if head.grid_point else entry
        groups.append(
            Group(
                label,
                entry,
                head.algo,
                grid_index,
                dict(head.grid_point),
                head.pretrain_from,
                tuple(done),
                tuple(unfinished),
            )
        )
    return Results(
        name=Path(run_dir).name,
        protocol_name=protocol_name,
        protocol=protocol,
        env_id=_env_id(protocol, runs),
        sessions=tuple(sessions),
        groups=tuple(groups),
        fractions=tuple(sorted(fractions)),
        threshold_values=dict(sorted(fractions.items())),
        source=Path(run_dir).as_posix(),
    )
