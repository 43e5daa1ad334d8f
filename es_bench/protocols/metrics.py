"""Metrics of learning curves: time-to-threshold, area under the curve, grid robustness.

Time-to-threshold is survival data: a run that reaches a threshold has an event time (the
training seconds, env steps and CPU seconds of the first evaluation whose mean return is at or
above it); a run that never does is *censored* at its total training, and is kept, not dropped.
Each threshold is checked on its own, so an evaluation that jumps past several thresholds at
once marks all of them there (the paper's code used an if/elif chain that marked only one).

Aggregates over seeds here are the plain, assumption-free ones the run summary needs (median
with censored runs counted as "not yet", success counts); IQM and bootstrap confidence
intervals live in :mod:`es_bench.protocols.stats`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from es_bench.protocols.store import CurvePoint, ThresholdRecord


def time_to_threshold(
    run_id: str, curve: Sequence[CurvePoint], fraction: float, threshold: float
) -> ThresholdRecord:
    """First evaluation of ``curve`` whose mean return is >= ``threshold`` (or censored).

    Args:
        run_id: The run the curve belongs to.
        curve: Evaluations in training order (must not be empty).
        fraction: The threshold's fraction (recorded, not used).
        threshold: The threshold return.

    Returns:
        A ThresholdRecord: reached with the time of that evaluation, or censored at the last
        evaluation's time (the run's total training).
    """
    if not curve:
        raise ValueError(f"run {run_id}: empty curve")
    for p in curve:
        if p.return_mean >= threshold:
            return ThresholdRecord(
                run_id,
                fraction,
                threshold,
                True,
                p.seconds,
                p.timesteps,
                p.cpu_seconds,
                p.eval_index,
            )
    last = curve[-1]
    return ThresholdRecord(
        run_id, fraction, threshold, False, last.seconds, last.timesteps, last.cpu_seconds, None
    )


def thresholds_from_curve(
    run_id: str, curve: Sequence[CurvePoint], thresholds: Sequence[tuple[float, float]]
) -> list[ThresholdRecord]:
    """:func:`time_to_threshold` for each ``(fraction, threshold)``, each checked independently."""
    return [time_to_threshold(run_id, curve, f, t) for f, t in thresholds]


def normalized_auc(x: Sequence[float], y: Sequence[float]) -> float:
    """Trapezoidal area under ``y(x)`` divided by the x range: the curve's mean height.

    With a single point (or a zero range) this is that point's value.
    """
    xs = np.asarray(x, dtype=np.float64)
    ys = np.asarray(y, dtype=np.float64)
    if xs.size == 0:
        return math.nan
    span = float(xs[-1] - xs[0])
    if xs.size == 1 or span <= 0:
        return float(ys[-1])
    area = float(np.sum((xs[1:] - xs[:-1]) * (ys[1:] + ys[:-1]) / 2.0))
    return area / span


@dataclass(frozen=True)
class TimeSummary:
    """Time-to-threshold of a group of runs (e.g. one algorithm over seeds).

    Attributes:
        n: Runs in the group.
        n_reached: Runs that reached the threshold.
        median_seconds: Median training seconds to the threshold, censored runs counted as
            never (infinite); ``inf`` when at least half the runs are censored.
        median_steps: Same in env steps.
        censored_at_seconds: Largest censoring time (for "> T" displays), or None.
        censored_at_steps: Largest censoring step count, or None.
    """

    n: int
    n_reached: int
    median_seconds: float
    median_steps: float
    censored_at_seconds: float | None
    censored_at_steps: float | None


def _median_with_censoring(values: Sequence[float]) -> float:
    """Median where ``inf`` marks a censored run; ``inf`` if the median falls on one.

    For an even count the median is the mean of the two middle values (``inf`` if either is).
    """
    v = sorted(values)
    n = len(v)
    if n == 0:
        return math.nan
    mid = n // 2
    if n % 2:
        return v[mid]
    lo, hi = v[mid - 1], v[mid]
    return math.inf if math.isinf(hi) else (lo + hi) / 2.0


def summarize_times(records: Sequence[ThresholdRecord]) -> TimeSummary:
    """Median time-to-threshold and success count of a group of runs (one threshold)."""
    secs = [r.seconds if r.reached else math.inf for r in records]
    steps = [float(r.steps) if r.reached else math.inf for r in records]
    censored = [r for r in records if not r.reached]
    return TimeSummary(
        n=len(records),
        n_reached=len(records) - len(censored),
        median_seconds=_median_with_censoring(secs),
        median_steps=_median_with_censoring(steps),
        censored_at_seconds=max((r.seconds for r in censored), default=None),
        censored_at_steps=max((float(r.steps) for r in censored), default=None),
    )


@dataclass(frozen=True)
class GridRobustness:
    """How robust an entry is to its hyperparameter grid, for one threshold.

    A grid point (configuration) *reaches* the threshold when its median time over seeds is
    finite (at least half its seeds reached it).

    Attributes:
        n_configs: Grid points.
        n_reaching: Grid points that reach the threshold.
        success_rate: Fraction of all runs (every point, every seed) that reached it.
        median_seconds: Per grid index, that point's median seconds (``inf``: does not reach).
        spread_seconds: Max / min of the finite medians (1.0 = equally fast; ``nan`` if fewer
            than one point reaches).
        iqr_seconds: Interquartile range of the finite medians (``nan`` if none).
    """

    n_configs: int
    n_reaching: int
    success_rate: float
    median_seconds: dict[int, float]
    spread_seconds: float
    iqr_seconds: float


def grid_robustness(records_by_point: dict[int, Sequence[ThresholdRecord]]) -> GridRobustness:
    """Robustness of one entry over its grid points (records grouped by grid index)."""
    medians = {gi: summarize_times(recs).median_seconds for gi, recs in records_by_point.items()}
    finite = np.asarray([m for m in medians.values() if math.isfinite(m)], dtype=np.float64)
    all_records = [r for recs in records_by_point.values() for r in recs]
    reached = sum(r.reached for r in all_records)
    if finite.size:
        spread = float(finite.max() / finite.min()) if finite.min() > 0 else math.inf
        q75, q25 = np.percentile(finite, [75, 25])
        iqr = float(q75 - q25)
    else:
        spread, iqr = math.nan, math.nan
    return GridRobustness(
        n_configs=len(records_by_point),
        n_reaching=int(finite.size),
        success_rate=reached / len(all_records) if all_records else math.nan,
        median_seconds=medians,
        spread_seconds=spread,
        iqr_seconds=iqr,
    )
