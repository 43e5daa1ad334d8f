"""The statistics every results table shows, computed once for the terminal, reports and leaderboards.

:func:`summarize` turns a :class:`~.loading.Group` (the seeds of one configuration) into the
numbers a table shows: IQM of the final return with its interval, time-to-threshold medians
with censored runs counted, success rates. :func:`compare_pretrained` compares a pretrained
group with the matching from-scratch group, and :func:`robustness` summarises an entry's
hyperparameter grid. :func:`headline_columns` and :func:`headline_cells` are the columns that
the end-of-run table, ``es-bench report`` and the leaderboards all show, in the same words,
and :data:`STATISTICS_NOTE` (with its parts :data:`IQM_NOTE`, :data:`HORIZON_NOTE`,
:data:`PROBABILITY_NOTE`) is the footer that defines every interval in them.

The intervals are deterministic (order statistics for the IQM, Newcombe's score interval for
the probability of improvement), so a table regenerates byte for byte; each carries its
method's coverage measured by simulation and says so where it is below 93%. Times to a
threshold are compared at a common horizon (see :func:`~.stats.common_horizon`): within a
configuration for its median, across both configurations for P(sooner).
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from es_bench.protocols.results import stats
from es_bench.protocols.results.formatting import format_fraction
from es_bench.protocols.results.loading import Group, RunData

__all__ = [
    "HORIZON_NOTE",
    "IQM_NOTE",
    "N_RESAMPLES",
    "PROBABILITY_NOTE",
    "STATISTICS_NOTE",
    "GroupSummary",
    "PairSummary",
    "Robustness",
    "ThresholdSummary",
    "compare_pretrained",
    "headline_cells",
    "headline_columns",
    "pretrained_pairs",
    "robustness",
    "stable_seed",
    "summarize",
]

N_RESAMPLES = 2000
"""Bootstrap resamples, for callers that ask for a bootstrap; the tables' intervals use none."""

CLOCKS = {"seconds": "seconds", "steps": "timesteps", "cpu_seconds": "cpu_seconds"}
"""Threshold-record clock -> the run's final total on that clock (its horizon if no record)."""


def stable_seed(*parts: str) -> int:
    """A bootstrap seed derived from text (CRC32), stable across runs and machines.

    Args:
        *parts: Strings identifying the statistic (e.g. the group label and the metric name).

    Returns:
        A non-negative 32-bit integer.
    """
    return zlib.crc32("\x1f".join(parts).encode("utf-8"))


@dataclass(frozen=True)
class ThresholdSummary:
    """Time-to-threshold of one group for one threshold (censored runs counted).

    Every median is taken at the group's common horizon on its clock (see
    :func:`~es_bench.protocols.results.stats.common_horizon`): a run that reached the threshold
    only after another run of the group had stopped without reaching it counts as not reached.

    Attributes:
        fraction: The threshold as a fraction of optimal.
        threshold: The threshold return.
        seconds: Median training seconds to reach it.
        steps: Median env steps to reach it.
        cpu_seconds: Median CPU seconds to reach it.
        success: Success rate (runs reaching it by the common horizon in seconds) with a
            Wilson 95% interval.
        horizons: Per clock (``"seconds"``, ``"steps"``, ``"cpu_seconds"``), the common horizon
            the median was taken at (``inf`` when no run was censored).
    """

    fraction: float
    threshold: float
    seconds: stats.CensoredMedian
    steps: stats.CensoredMedian
    cpu_seconds: stats.CensoredMedian
    success: stats.Estimate
    horizons: Mapping[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class GroupSummary:
    """The numbers a table shows for one group.

    Attributes:
        group: The group.
        final_return: IQM of the final evaluation return over seeds, with a 95% CI.
        auc_seconds: IQM of the mean return over training time, with a 95% CI.
        thresholds: Time-to-threshold per fraction.
        pretrain_seconds: Median charged ES pretraining seconds (0 if not pretrained).
        pretrain_steps: Median charged ES pretraining env steps (0 if not pretrained).
        total_seconds: Median total training seconds.
        total_steps: Median total env steps.
    """

    group: Group
    final_return: stats.Estimate
    auc_seconds: stats.Estimate
    thresholds: Mapping[float, ThresholdSummary]
    pretrain_seconds: float
    pretrain_steps: float
    total_seconds: float
    total_steps: float


@dataclass(frozen=True)
class PairSummary:
    """A pretrained configuration against the same algorithm from scratch.

    Attributes:
        pretrained: The pretrained group's label.
        scratch: The from-scratch group's label.
        final_return: P(pretrained final return > scratch's), ties one half, with a 95%
            Newcombe interval.
        faster: Per fraction, P(pretrained reaches it sooner in training seconds), both groups
            at their common horizon (runs not reached by then tie), with a 95% interval.
        faster_steps: The same in env steps.
        horizon_seconds: Per fraction, the common horizon of ``faster`` (``inf``: no run of
            either group was censored).
        horizon_steps: Per fraction, the common horizon of ``faster_steps``.
    """

    pretrained: str
    scratch: str
    final_return: stats.Estimate
    faster: Mapping[float, stats.Estimate]
    faster_steps: Mapping[float, stats.Estimate]
    horizon_seconds: Mapping[float, float] = field(default_factory=dict)
    horizon_steps: Mapping[float, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Robustness:
    """How an entry's hyperparameter grid fares at one threshold.

    Attributes:
        entry: The entry.
        fraction: The threshold fraction.
        n_configs: Number of grid points with finished runs.
        n_reached: Grid points whose censored median time is finite.
        n_runs_reached: Runs (over all grid points) that reached the threshold.
        n_runs: Runs over all grid points.
        min_median: Fastest finite median time among grid points (seconds; inf if none).
        max_median: Slowest finite median time among grid points (seconds; inf if none).
        spread: Slowest / fastest finite median (1 = equally fast; NaN if none reaches).
        final_return_spread: (lowest, highest) final-return IQM among grid points.
    """

    entry: str
    fraction: float
    n_configs: int
    n_reached: int
    n_runs_reached: int
    n_runs: int
    min_median: float
    max_median: float
    spread: float
    final_return_spread: tuple[float, float]


def _survival(runs: Sequence[RunData], fraction: float, clock: str) -> tuple[list[float], list[bool]]:
    """Per run, ``(time, reached)`` on ``clock`` for ``fraction``: its crossing or censoring time.

    A censored record holds the run's total on that clock (its horizon); a run without a record
    for ``fraction`` counts as censored at its final total.
    """
    times, reached = [], []
    for r in runs:
        t = r.thresholds.get(fraction)
        if t is None:
            times.append(float(getattr(r.final, CLOCKS[clock])))
            reached.append(False)
        else:
            times.append(float(getattr(t, clock)))
            reached.append(bool(t.reached))
    return times, reached


def _at_horizon(*groups: Sequence[RunData], fraction: float, clock: str) -> tuple[list[list[float]], float]:
    """Each group's times to ``fraction`` on ``clock`` at the groups' common horizon (+inf: not reached)."""
    samples = [_survival(g, fraction, clock) for g in groups]
    horizon = stats.common_horizon(*samples)
    return [list(stats.truncate_at_horizon(t, ok, horizon)) for t, ok in samples], horizon


def summarize(group: Group, fractions: Sequence[float]) -> GroupSummary:
    """Compute a group's table numbers.

    Args:
        group: The group.
        fractions: The threshold fractions to summarise.

    Returns:
        The summary (NaN estimates when the group has no finished run).
    """
    per_threshold = {}
    for f in fractions:
        medians, horizons = {}, {}
        for clock in CLOCKS:
            (times,), horizons[clock] = _at_horizon(group.runs, fraction=f, clock=clock)
            medians[clock] = times
        secs = medians["seconds"]
        n_ok = sum(math.isfinite(s) for s in secs)
        threshold = next((r.thresholds[f].threshold for r in group.runs if f in r.thresholds), math.nan)
        per_threshold[f] = ThresholdSummary(
            fraction=f,
            threshold=threshold,
            seconds=stats.median_time_to_threshold(secs),
            steps=stats.median_time_to_threshold(medians["steps"]),
            cpu_seconds=stats.median_time_to_threshold(medians["cpu_seconds"]),
            success=stats.success_rate(n_ok, len(secs)),
            horizons=horizons,
        )

    def med(values: list[float]) -> float:
        return float(np.median(values)) if values else math.nan

    return GroupSummary(
        group=group,
        final_return=stats.iqm_ci([r.final.final_return_mean for r in group.runs]),
        auc_seconds=stats.iqm_ci([r.final.auc_seconds for r in group.runs]),
        thresholds=per_threshold,
        pretrain_seconds=med([r.final.pretrain_seconds for r in group.runs]),
        pretrain_steps=med([float(r.final.pretrain_timesteps) for r in group.runs]),
        total_seconds=med([r.final.seconds for r in group.runs]),
        total_steps=med([float(r.final.timesteps) for r in group.runs]),
    )


def pretrained_pairs(groups: Sequence[Group]) -> list[tuple[Group, Group]]:
    """Pair each pretrained group with every from-scratch group of the same algorithm.

    Args:
        groups: All groups of a run directory.

    Returns:
        ``(pretrained, scratch)`` pairs, both with finished runs, in protocol order.
    """
    pairs = []
    for pre in groups:
        if pre.pretrain_from is None or not pre.runs:
            continue
        for scratch in groups:
            if scratch.pretrain_from is None and scratch.algo == pre.algo and scratch.runs:
                pairs.append((pre, scratch))
    return pairs


def compare_pretrained(pre: Group, scratch: Group, fractions: Sequence[float]) -> PairSummary:
    """Probability of improvement of a pretrained group over a from-scratch group.

    Times are compared at the two groups' common horizon on each clock: the earliest time at
    which any of their runs stopped without reaching the threshold. A crossing after it counts
    as not reached, so a run censored early is not counted as slower than a crossing it never
    had the time to see.

    Args:
        pre: The pretrained group (its ES time is charged in its clocks).
        scratch: The from-scratch group of the same algorithm.
        fractions: Threshold fractions for the time comparisons.

    Returns:
        P(pretrained better) for the final return and for time-to-threshold, with 95% Newcombe
        intervals, and the common horizons used.
    """
    faster, faster_steps, horizon_seconds, horizon_steps = {}, {}, {}, {}
    for f in fractions:
        for clock, out, horizons in (
            ("seconds", faster, horizon_seconds),
            ("steps", faster_steps, horizon_steps),
        ):
            (x, y), horizons[f] = _at_horizon(pre.runs, scratch.runs, fraction=f, clock=clock)
            out[f] = stats.probability_of_improvement_ci(x, y, lower_is_better=True)
    final = stats.probability_of_improvement_ci(
        [r.final.final_return_mean for r in pre.runs],
        [r.final.final_return_mean for r in scratch.runs],
    )
    return PairSummary(pre.label, scratch.label, final, faster, faster_steps, horizon_seconds, horizon_steps)


def robustness(summaries: Sequence[GroupSummary], fraction: float) -> list[Robustness]:
    """Summarise each entry's grid: configurations that reach the threshold, time spread.

    A configuration *reaches* the threshold when its censored median time (the same
    :func:`~es_bench.protocols.results.stats.median_time_to_threshold` every table shows) is
    finite, i.e. more than half of its seeds reached it.

    Args:
        summaries: Summaries of every group, computed with ``fraction`` among their fractions
            (entries without a grid are skipped).
        fraction: The threshold fraction.

    Returns:
        One row per entry with more than one grid point, in protocol order.
    """
    by_entry: dict[str, list[GroupSummary]] = {}
    for s in summaries:
        if s.group.runs and fraction in s.thresholds:
            by_entry.setdefault(s.group.entry, []).append(s)
    rows = []
    for entry, members in by_entry.items():
        if len(members) < 2:
            continue
        times = [m.thresholds[fraction].seconds for m in members]
        medians = [t.median for t in times if t.reached]
        if medians:
            spread = max(medians) / min(medians) if min(medians) > 0 else math.inf
        else:
            spread = math.nan
        finals = [m.final_return.value for m in members]
        rows.append(
            Robustness(
                entry=entry,
                fraction=fraction,
                n_configs=len(members),
                n_reached=len(medians),
                n_runs_reached=sum(t.n_success for t in times),
                n_runs=sum(t.n_total for t in times),
                min_median=min(medians, default=math.inf),
                max_median=max(medians, default=math.inf),
                spread=spread,
                final_return_spread=(min(finals), max(finals)),
            )
        )
    return rows


def headline_columns(fraction: float) -> list[str]:
    """Titles of the headline columns: final return and time to ``fraction`` (seconds, steps).

    Args:
        fraction: The threshold fraction the table shows.

    Returns:
        Three column titles, the same in the terminal, the report and the leaderboards.
    """
    pct = format_fraction(fraction)
    return [
        "final return IQM [95% CI]",
        f"time to {pct} [s] median [n/N]",
        f"time to {pct} [env steps] median [n/N]",
    ]


def headline_cells(summary: GroupSummary, fraction: float) -> list[str]:
    """The headline cells of one configuration (see :func:`headline_columns`).

    Args:
        summary: The configuration's summary.
        fraction: The threshold fraction (``"not measured"`` if the summary lacks it).

    Returns:
        Three cells of text.
    """
    t = summary.thresholds.get(fraction)
    if t is None:
        return [summary.final_return.format(), "not measured", "not measured"]
    return [summary.final_return.format(), t.seconds.format(), t.steps.format()]


_RANGE_UP_TO = max(n for n in range(2, 100) if stats.order_statistic_rank(n) == 1)
"""Largest seed count whose IQM interval is the seeds' range (8 at 95%)."""

IQM_NOTE = (
    "IQM = interquartile mean (mean of the middle 50% of the seeds, `scipy.stats.trim_mean(x, 0.25)`; "
    "with fewer than 4 seeds it is the plain mean); [a, b] after an IQM is its 95% order-statistic "
    "interval, from the j-th lowest to the j-th highest seed (j = 1, the lowest and highest seed, "
    f"up to {_RANGE_UP_TO} seeds), deterministic. '(NN% CI)' after an interval: at that number of "
    "seeds its coverage of the true IQM, measured by simulation on normal, lognormal and "
    "learn/fail data (`scripts/interval_coverage.py`), is only NN%, below "
    f"{stats.ACCEPTED_COVERAGE:.0%}, so read it as an NN% interval; '(coverage not measured)': "
    "that number of seeds was not simulated."
)
"""What an IQM and its interval mean, and what the coverage mark after an interval says."""

HORIZON_NOTE = (
    "Times to a threshold are read at a common horizon: the earliest point at which one of the "
    "runs compared (a configuration's seeds; for P(sooner), both configurations' seeds) stopped "
    "without reaching it; a run that reached it only later counts as not reached. Seconds and "
    "env steps each have their own horizon, so `n/N` can differ between them."
)
"""How runs censored at different times are compared."""

PROBABILITY_NOTE = (
    "P(...) is the probability of improvement: the chance that a random pretrained run beats a "
    "random from-scratch run (Mann–Whitney U / nm, ties count ½; for times, beating is reaching "
    "the threshold sooner at the two configurations' common horizon, where runs that have not "
    "reached it tie with each other and lose to any that have). 0.5 = no difference. [a, b]: "
    "its 95% Newcombe score interval (Hanley–McNeil variance), deterministic; '(NN% CI)': its "
    "coverage at these numbers of seeds, measured by simulation (`scripts/interval_coverage.py`), "
    f"is only NN%, below {stats.ACCEPTED_COVERAGE:.0%}."
)
"""What a probability of improvement and its interval mean (the report's pretrained table)."""

STATISTICS_NOTE = (
    f"Statistics over seeds: {IQM_NOTE} {HORIZON_NOTE} Runs that never reached a threshold "
    "count as never (+∞), so a median is finite only when more than half of the runs reached "
    "it; `n/N` is the number that did, with a Wilson 95% interval on the rate. Pretrained runs "
    "are charged their ES phase (time and steps)."
)
"""What every interval and median in the tables means (the report's and the terminal's footer)."""
