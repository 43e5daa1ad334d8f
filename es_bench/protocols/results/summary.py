"""The statistics every results table shows, computed once for the terminal, reports and leaderboards.

:func:`summarize` turns a :class:`~.loading.Group` (the seeds of one configuration) into the
numbers a table shows: IQM of the final return with a CI, time-to-threshold medians with
censored runs counted, success rates. :func:`compare_pretrained` compares a pretrained group
with the matching from-scratch group, and :func:`robustness` summarises an entry's
hyperparameter grid. :data:`HEADLINE_COLUMNS` and :func:`headline_cells` are the columns that
the end-of-run table, ``es-bench report`` and the leaderboards all show, in the same words.

Bootstrap seeds are derived from the group's label (CRC32), so a group's interval does not
depend on what else is in the store or on the order of the tables.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from es_bench.protocols.results import stats
from es_bench.protocols.results.formatting import format_fraction
from es_bench.protocols.results.loading import Group, RunData

__all__ = [
    "N_RESAMPLES",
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
"""Bootstrap resamples for every interval in reports and leaderboards."""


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

    Attributes:
        fraction: The threshold as a fraction of optimal.
        threshold: The threshold return.
        seconds: Median training seconds to reach it.
        steps: Median env steps to reach it.
        cpu_seconds: Median CPU seconds to reach it.
        success: Success rate with a Wilson 95% interval.
    """

    fraction: float
    threshold: float
    seconds: stats.CensoredMedian
    steps: stats.CensoredMedian
    cpu_seconds: stats.CensoredMedian
    success: stats.Estimate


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
        final_return: P(pretrained final return > scratch's), ties one half, with a 95% CI.
        faster: Per fraction, P(pretrained reaches it sooner in training seconds), censored
            runs counted as never, with a 95% CI.
        faster_steps: The same in env steps.
    """

    pretrained: str
    scratch: str
    final_return: stats.Estimate
    faster: Mapping[float, stats.Estimate]
    faster_steps: Mapping[float, stats.Estimate]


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


def _censored(runs: Sequence[RunData], fraction: float, attr: str) -> list[float]:
    """Per run, the time (``attr``) it reached ``fraction``; inf if censored or not recorded."""
    out = []
    for r in runs:
        t = r.thresholds.get(fraction)
        out.append(float(getattr(t, attr)) if t is not None and t.reached else math.inf)
    return out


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
        secs = _censored(group.runs, f, "seconds")
        n_ok = sum(math.isfinite(s) for s in secs)
        threshold = next((r.thresholds[f].threshold for r in group.runs if f in r.thresholds), math.nan)
        per_threshold[f] = ThresholdSummary(
            fraction=f,
            threshold=threshold,
            seconds=stats.median_time_to_threshold(secs),
            steps=stats.median_time_to_threshold(_censored(group.runs, f, "steps")),
            cpu_seconds=stats.median_time_to_threshold(_censored(group.runs, f, "cpu_seconds")),
            success=stats.success_rate(n_ok, len(secs)),
        )

    def med(values: list[float]) -> float:
        return float(np.median(values)) if values else math.nan

    def iqm(values: list[float], metric: str) -> stats.Estimate:
        return stats.iqm_ci(values, n_resamples=N_RESAMPLES, rng=stable_seed(group.label, metric))

    return GroupSummary(
        group=group,
        final_return=iqm([r.final.final_return_mean for r in group.runs], "final_return"),
        auc_seconds=iqm([r.final.auc_seconds for r in group.runs], "auc_seconds"),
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

    Args:
        pre: The pretrained group (its ES time is charged in its clocks).
        scratch: The from-scratch group of the same algorithm.
        fractions: Threshold fractions for the time comparisons.

    Returns:
        P(pretrained better) for the final return and for time-to-threshold, with CIs.
    """

    def poi(x: list[float], y: list[float], lower: bool, metric: str) -> stats.Estimate:
        return stats.probability_of_improvement_ci(
            x,
            y,
            lower_is_better=lower,
            n_resamples=N_RESAMPLES,
            rng=stable_seed(pre.label, scratch.label, metric),
        )

    def times(f: float, attr: str) -> stats.Estimate:
        x, y = _censored(pre.runs, f, attr), _censored(scratch.runs, f, attr)
        return poi(x, y, True, f"{attr}@{f!r}")

    final = poi(
        [r.final.final_return_mean for r in pre.runs],
        [r.final.final_return_mean for r in scratch.runs],
        False,
        "final_return",
    )
    return PairSummary(
        pre.label,
        scratch.label,
        final,
        {f: times(f, "seconds") for f in fractions},
        {f: times(f, "steps") for f in fractions},
    )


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


STATISTICS_NOTE = (
    "Statistics over seeds: IQM = interquartile mean (mean of the middle 50%, "
    "`scipy.stats.trim_mean(x, 0.25)`); intervals are 95% percentile bootstrap CIs "
    f"({N_RESAMPLES} resamples, seeded, stratified over seeds within a configuration). "
    "Time-to-threshold counts runs that never reached the threshold as never (+∞), so a "
    "median is finite only when more than half of the runs reached it; `n/N` is the "
    "success count, with a Wilson 95% interval on the rate. Pretrained runs are charged "
    "their ES phase (time and steps)."
)
"""What every interval and median in the tables means (the report's and the terminal's footer)."""
