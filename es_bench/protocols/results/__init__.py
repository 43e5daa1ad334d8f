"""A study's results: read from the store, summarised once, shown as tables, reports and plots.

``metrics`` (per-curve: time-to-threshold, AUC; computed while a run trains), ``stats``
(statistics over seeds: IQM, bootstrap CIs, censored medians, success rates, P(X > Y)),
``loading`` (a run directory's runs grouped into configurations), ``summary`` (the numbers
every table shows, computed in one place), ``formatting`` (the one number formatter and the
table renderers), ``terminal`` (the end-of-run table), ``report`` (``es-bench report``),
``leaderboard`` (``es-bench leaderboard``) and ``plots``. Nothing here writes the store.
"""
