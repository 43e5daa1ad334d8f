"""How long a store took and on what: one summary per ``es-bench run`` session that ran runs.

A store is often filled over several sessions (``--only``, a resume after a stop, ``--rerun
contended``). :func:`session_summaries` says, for each session that finished at least one of
the runs the store now holds, when it started, how long it ran, how many runs it finished and
their CPU hours, and its commit, hardware and command. Everything comes from the store, so the
pages that show it regenerate byte for byte.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

from es_bench.protocols.results.formatting import format_number
from es_bench.protocols.results.loading import Results, portable_command, provenance_fields

__all__ = ["SESSION_TABLE_HEADER", "SessionSummary", "session_summaries", "session_table_rows"]


@dataclass(frozen=True)
class SessionSummary:
    """One session that finished runs of a store.

    Attributes:
        session_id: The session's number in the store.
        started_at: Unix time it started.
        ended_at: Unix time it ended, or, for a session that was stopped or killed (it never
            recorded an end), when its last run finished.
        closed: Whether the session recorded its end (it was not stopped or killed).
        runs_finished: How many of the store's finished runs it ran.
        cpu_hours: Their training CPU hours (evaluation excluded).
        commit: The git commit (``+dirty`` for a tree with uncommitted changes).
        hardware: The machine, as the tables name it.
        command: The command, ``--out`` naming the run directory as the page does.
    """

    session_id: int
    started_at: float
    ended_at: float
    closed: bool
    runs_finished: int
    cpu_hours: float
    commit: str
    hardware: str
    command: str

    @property
    def hours(self) -> float:
        """Wall-clock hours from start to end."""
        return max(self.ended_at - self.started_at, 0.0) / 3600.0


def session_summaries(results: Results, run_dir: str) -> list[SessionSummary]:
    """The sessions that finished at least one of the store's finished runs, oldest first.

    Args:
        results: A run directory's results.
        run_dir: The run directory as the page names it (for the commands' ``--out``).

    Returns:
        One summary per such session.
    """
    runs = [r for g in results.groups for r in g.runs]
    summaries = []
    for session in results.sessions:
        mine = [r for r in runs if r.run.session_id == session.session_id]
        if not mine:
            continue
        last = max((r.run.finished_at or session.started_at) for r in mine)
        fields = provenance_fields(session.provenance)
        summaries.append(
            SessionSummary(
                session_id=session.session_id,
                started_at=session.started_at,
                ended_at=session.finished_at if session.finished_at is not None else last,
                closed=session.finished_at is not None,
                runs_finished=len(mine),
                cpu_hours=sum(r.final.cpu_seconds for r in mine) / 3600.0,
                commit=fields["commit"],
                hardware=fields["hardware"],
                command=portable_command(session.command, run_dir) if session.command else results.command,
            )
        )
    return summaries


def _utc(t: float) -> str:
    return time.strftime("%Y-%m-%d %H:%M", time.gmtime(t))


def session_table_rows(summaries: Sequence[SessionSummary], name: str) -> list[list[str]]:
    """Markdown table rows, one per session, in the columns of :data:`SESSION_TABLE_HEADER`."""
    return [
        [
            f"`{name}`",
            str(s.session_id),
            _utc(s.started_at) + " UTC",
            f"{format_number(s.hours, 3)} h" + ("" if s.closed else " (unclosed)"),
            str(s.runs_finished),
            format_number(s.cpu_hours, 3),
            f"`{s.commit}`",
            s.hardware,
            f"`{s.command}`",
        ]
        for s in summaries
    ]


SESSION_TABLE_HEADER = (
    "run directory",
    "session",
    "started",
    "wall time",
    "runs finished",
    "their CPU h",
    "commit",
    "hardware",
    "command",
)
"""The column titles of :func:`session_table_rows`."""
