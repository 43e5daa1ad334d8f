"""Protocols: a study defined in YAML, run into a SQLite store, summarised into tables and plots.

Three wings and the store they share, imports pointing one way (see docs/architecture.md):

* :mod:`.study` — the study's definition: the YAML schema, loading with one-line errors,
  the checks that need the outside world, algorithm names, and the plan (runs with stable ids).
* :mod:`.execution` — running it: the runner (run or resume a protocol in a run directory),
  one run (train, evaluate on schedule, record), the local and Ray executors, the training
  clock, progress display and provenance.
* :mod:`.results` — its results: per-curve metrics, statistics over seeds, the one summary
  every table uses, the terminal table, the markdown report, leaderboards and plots.
* :mod:`.store` — the SQLite results store: written by ``execution``, read by ``results``.

``study`` and ``store`` import neither of the other wings; ``results`` imports only the store;
``execution`` imports ``study``, the store and the per-curve metrics of ``results``.
"""
