"""``es-bench`` with the fault-test envs registered, for tests that run it as a subprocess.

Run as ``python tests/support/run_faulty.py run P.yaml --out DIR ...`` with ``tests/`` on
``PYTHONPATH``: spawned pool workers re-import this file (as ``__mp_main__``), so the envs of
:mod:`support.faulty_envs` are registered in them too.
"""

from __future__ import annotations

import sys

import support.faulty_envs  # noqa: F401  (registers es_bench_test/FaultyCartPole-v0)
from support import full_disk  # noqa: F401  (a full disk mid-run, with ES_BENCH_TEST_FULL_DISK=1)

from es_bench.cli import main

if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
