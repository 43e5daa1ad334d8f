"""The ``es-bench`` command line: argument parsing (:mod:`.main`) and what each subcommand prints.

:mod:`es_bench.cli.commands` holds the subcommands' behaviour: what they print, and their exit
codes. The work itself (running a study, summarising its results) is in
:mod:`es_bench.protocols`.
"""

from __future__ import annotations

from es_bench.cli.main import main

__all__ = ["main"]
