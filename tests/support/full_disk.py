"""A store that runs out of disk once a run has finished: for the tests of a full disk mid-run.

With ``ES_BENCH_TEST_FULL_DISK=1`` in the environment, importing this module (``run_faulty.py``
does, in ``es-bench run`` and in every spawned pool worker) makes ``Store.add_eval`` raise the
``StoreError`` a full disk gives, as soon as the store holds a finished run: the first run
finishes, the next one fails to record its first evaluation. :func:`install` does it in this
process.
"""

from __future__ import annotations

import os

from es_bench.protocols.store import Store, StoreError

ENV = "ES_BENCH_TEST_FULL_DISK"
MESSAGE = "store.sqlite: cannot write (database or disk is full, ENOSPC); free some space, then rerun"
_original = Store.add_eval


def _add_eval_on_a_full_disk(self: Store, run_id: str, attempt: int, point: object) -> None:
    if any(r.status == "finished" for r in self.runs()):
        raise StoreError(MESSAGE)
    _original(self, run_id, attempt, point)


def install() -> None:
    """Make ``Store.add_eval`` fail as on a full disk once a run has finished."""
    Store.add_eval = _add_eval_on_a_full_disk  # type: ignore[method-assign]


if os.environ.get(ENV) == "1":
    install()
