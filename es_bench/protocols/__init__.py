"""Protocols: YAML studies -> runs -> a SQLite store -> tables, plots and leaderboards.

Modules, one job each: ``schema`` (typed protocol models), ``loader`` (YAML -> validated
protocol, one-line errors), ``checks`` (env/algorithm/pretrain checks), ``algorithms`` (names
-> classes), ``plan`` (expansion into runs with stable ids), ``runner`` (run or resume a
protocol), ``executors`` (local processes), ``execute`` (one run), ``evaluation`` and
``clock`` (evaluation schedule and the pausable training clock), ``store`` (the SQLite
results store and its read API), ``metrics`` (time-to-threshold, AUC, grid robustness),
``run_summary`` (the end-of-run table), ``commands`` (what the CLI subcommands do), and the
reports: ``summary``, ``stats``, ``plots``, ``report``, ``leaderboard``.
"""
