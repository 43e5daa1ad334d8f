"""Whether an ``es-bench run`` is working in a run directory now: its lock file, probed read-only.

``es-bench run`` holds an exclusive ``flock`` on ``RUN_DIR/.lock`` while it works (see
:func:`es_bench.protocols.execution.runner.run_dir_lock`); the lock dies with its process, so
after a ``kill -9`` nobody holds it. A run the store says is ``running`` is really running only
while the lock is held by the session that claimed it (the newest one: sessions begin inside the
lock); otherwise it was interrupted, and the next ``es-bench run`` resumes it.
"""

from __future__ import annotations

import fcntl
import os
from collections.abc import Sequence
from pathlib import Path

from es_bench.protocols.store.records import RunRecord, SessionRecord

#: The run directory's lock file (held by ``es-bench run``).
LOCK_FILENAME = ".lock"
#: The status shown for a run left ``running`` by a session that is gone.
INTERRUPTED = "interrupted"


def lock_held(run_dir: str | Path) -> bool | None:
    """Whether some process holds the run directory's lock now.

    The probe opens the lock file read-only and asks for a shared lock without waiting (and
    drops it at once): nothing is written, and a missing lock file means no holder.

    Args:
        run_dir: The run directory.

    Returns:
        True while held, False when not, None when it cannot be told (the file cannot be read).
    """
    path = Path(run_dir) / LOCK_FILENAME
    try:
        fd = os.open(path, os.O_RDONLY)
    except FileNotFoundError:
        return False
    except OSError:
        return None
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        except OSError:
            return None
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


def live_session(run_dir: str | Path, sessions: Sequence[SessionRecord]) -> int | bool | None:
    """The session working in the run directory now.

    Returns:
        Its id (the newest session, while the lock is held), None when no session is working
        there, or False when it cannot be told.
    """
    held = lock_held(run_dir)
    if held is None:
        return False
    if not held or not sessions:
        return None
    return max(s.session_id for s in sessions)


def interrupted(run: RunRecord, live: int | bool | None) -> bool:
    """Whether ``run`` is ``running`` in the store but its session is gone.

    Args:
        run: The run's record.
        live: What :func:`live_session` returned.
    """
    if run.status != "running" or live is False:
        return False
    return live is None or run.session_id != live


__all__ = ["INTERRUPTED", "LOCK_FILENAME", "interrupted", "live_session", "lock_held"]
