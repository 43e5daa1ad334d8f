"""Statistics over seeds: IQM, its interval, censored medians, success, P(X > Y).

Every number that goes into a report or a leaderboard is computed here, so that the
conventions live in one place:

* **IQM** (interquartile mean) follows rliable (Agarwal et al., 2021): the mean of the middle
  50% of the scores, computed as ``scipy.stats.trim_mean(x, 0.25)``. When ``n`` is not a
  multiple of 4, ``trim_mean`` cuts ``floor(0.25 * n)`` scores from each end (it never cuts a
  fraction of a score), so with 5 seeds the IQM is the mean of the middle 3 and with fewer than
  4 scores it is the plain mean. We keep rliable's convention so our numbers are comparable
  with papers that use rliable.
* **The IQM's interval** is the distribution-free order-statistic interval
  ``[x_(j), x_(n+1-j)]`` (:func:`order_statistic_interval`), with ``j`` the largest rank whose
  interval covers the population median with probability at least 95% (``j = 1``, the seeds'
  range, below 9 seeds). It needs no seed. ``scripts/interval_coverage.py`` measures, by
  simulation, how often it covers the *population IQM* (the 25%-trimmed mean of the
  distribution) on normal, lognormal and learn/fail-mixture data at 2 to 20 seeds, next to the
  percentile bootstrap, BCa, the bootstrap-t and trimmed-mean t intervals, and writes the
  figures to ``data/interval_coverage.json``. It was chosen because it is the one that reaches
  :data:`ACCEPTED_COVERAGE` at 5 and at 10 seeds on normal and lognormal data (the percentile
  bootstrap, rliable's default, falls short at these seed counts; ``docs/reports.md`` quotes
  the figures). Every :class:`Estimate`
  carries the worst measured coverage of its method at its sample size, and its text shows it
  when it is below :data:`ACCEPTED_COVERAGE` (as ``"(NN% CI)"``) or was never measured.
* **Percentile bootstrap** intervals (:func:`bootstrap_ci`) remain for other statistics and for
  several strata: runs are resampled with replacement inside each stratum (task, env or grid
  configuration), never across strata, with a seeded :class:`numpy.random.Generator`, so the
  same data and seed always give the same interval.
* **Time-to-threshold** is a censored quantity: a run that never reaches the threshold has
  time ``+inf`` (it is *not* dropped). The median is therefore finite only when more than half
  of the runs succeeded, and is always reported with ``n/N success``. Runs compared with each
  other are first put on a **common horizon** (:func:`common_horizon`,
  :func:`truncate_at_horizon`): a run censored at ``h`` says nothing about what happens after
  ``h``, so a crossing later than the earliest censoring time among the compared runs counts
  as not reached. A Kaplan–Meier estimator is provided for runs censored at different times.
* **Success rate** CIs are Wilson score intervals (or Clopper–Pearson "exact") from
  :meth:`scipy.stats.binomtest`.
* **Probability of improvement** ``P(X > Y)`` is the Mann–Whitney statistic ``U / (n m)``: the
  fraction of (x, y) pairs with ``x > y``, ties counting one half; with several strata it is
  the average of the per-stratum values (rliable's definition). Its interval is Newcombe's
  (2006) score interval with the Hanley–McNeil variance (his "method 5",
  :func:`newcombe_interval`), deterministic, whose coverage the same script measures; a
  stratified percentile bootstrap is available for several strata.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats as sps

from es_bench.errors import EsBenchError
from es_bench.protocols.results.formatting import format_number

__all__ = [
    "ACCEPTED_COVERAGE",
    "COVERAGE_FILE",
    "IQM_METHODS",
    "POI_METHODS",
    "CensoredMedian",
    "Estimate",
    "KaplanMeier",
    "RngLike",
    "bootstrap_ci",
    "common_horizon",
    "coverage_table",
    "iqm",
    "iqm_ci",
    "iqm_ci_per_column",
    "kaplan_meier",
    "measured_coverage",
    "median_time_to_threshold",
    "newcombe_interval",
    "order_statistic_interval",
    "order_statistic_rank",
    "probability_of_improvement",
    "probability_of_improvement_ci",
    "success_rate",
    "truncate_at_horizon",
]

RngLike = int | np.random.Generator
"""A seed or a generator; an int seed makes the bootstrap reproducible."""

DEFAULT_RESAMPLES = 2000
"""Bootstrap resamples used by default (enough for stable 95% percentile bounds at 3 digits)."""

ACCEPTED_COVERAGE = 0.93
"""Measured coverage below which an interval's text carries its measured coverage.

A nominal 95% interval whose worst measured coverage at its sample size is at least this is
shown plainly; below it, or where it was never measured, the text says so (see
:meth:`Estimate.format`).
"""

COVERAGE_FILE = "data/interval_coverage.json"
"""Measured coverages, relative to this package; written by ``scripts/interval_coverage.py``."""

IQM_METHODS = ("order_statistic", "percentile_bootstrap")
"""Interval methods :func:`iqm_ci` offers (the first is the default and the tables' method)."""

POI_METHODS = ("newcombe", "percentile_bootstrap")
"""Interval methods :func:`probability_of_improvement_ci` offers (the first is the default)."""


@dataclass(frozen=True)
class Estimate:
    """A point estimate with a two-sided confidence interval.

    Attributes:
        value: The point estimate (NaN when there was no data).
        low: The lower confidence bound (NaN when there is no interval, e.g. one value).
        high: The upper confidence bound.
        confidence_level: The interval's nominal coverage, e.g. 0.95.
        coverage: The coverage of the interval's method at this sample size measured by
            simulation: the worst over the simulated distributions (see
            :func:`measured_coverage`); None when it was not measured.
    """

    value: float
    low: float
    high: float
    confidence_level: float = 0.95
    coverage: float | None = None

    @property
    def coverage_note(self) -> str:
        """What the text adds after the interval: ``""``, ``"NN% CI"`` or ``"coverage not measured"``.

        Empty when the measured coverage reaches :data:`ACCEPTED_COVERAGE`; ``"NN% CI"`` (the
        measured coverage, rounded down) when it does not; ``"coverage not measured"`` when the
        method was never simulated at this sample size and confidence level.
        """
        if self.coverage is None:
            return "coverage not measured"
        if self.coverage < ACCEPTED_COVERAGE:
            return f"{math.floor(100 * self.coverage + 1e-9)}% CI"
        return ""

    def format(self, digits: int = 4) -> str:
        """Render as ``"value [low, high]"`` with ``digits`` significant figures.

        An interval whose measured coverage is below :data:`ACCEPTED_COVERAGE` is followed by
        it (``"1.8 [0.8, 2.8] (50% CI)"``), one never measured by ``"(coverage not
        measured)"``; a value without an interval (one run) reads ``"3 (no CI)"``.

        Args:
            digits: Significant figures for each of the three numbers.

        Returns:
            The text used in report and leaderboard tables (``"n/a"`` when there was no data).
        """
        if math.isnan(self.value):
            return "n/a"
        if math.isnan(self.low) or math.isnan(self.high):
            return f"{format_number(self.value, digits)} (no CI)"
        value, low, high = (format_number(v, digits) for v in (self.value, self.low, self.high))
        note = self.coverage_note
        return f"{value} [{low}, {high}]" + (f" ({note})" if note else "")


@dataclass(frozen=True)
class CensoredMedian:
    """The median of a censored sample (runs that never reached the threshold count as +inf).

    Attributes:
        median: The median time; ``inf`` unless more than half of the runs succeeded, NaN when
            there were no runs at all.
        n_success: How many runs reached the threshold.
        n_total: How many runs there were (successes and censored).
    """

    median: float
    n_success: int
    n_total: int

    @property
    def reached(self) -> bool:
        """Whether the median is finite (more than half of the runs reached the threshold)."""
        return math.isfinite(self.median)

    def format(self, digits: int = 4) -> str:
        """Render as ``"median [n/N]"``, or ``"not reached [n/N]"`` when the median is infinite.

        Args:
            digits: Significant figures for the median.

        Returns:
            The text used in report and leaderboard tables.
        """
        if self.n_total == 0:
            return "n/a"
        head = format_number(self.median, digits) if self.reached else "not reached"
        return f"{head} [{self.n_success}/{self.n_total}]"


@dataclass(frozen=True)
class KaplanMeier:
    """A Kaplan–Meier survival curve of time-to-threshold ("not yet reached" probability).

    Attributes:
        times: The distinct event (success) times, ascending.
        survival: ``S(t)`` just after each event time: the estimated probability that a run has
            not reached the threshold by then.
        median: The smallest event time with ``S(t) <= 0.5`` (``inf`` if the curve never drops
            that low).
    """

    times: NDArray[np.float64]
    survival: NDArray[np.float64]
    median: float


def _as_float_array(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """Convert to a 1-D float array, rejecting NaN (censoring must be explicit, as +inf)."""
    arr = np.asarray(values, dtype=np.float64).reshape(-1)
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN; encode a missing or censored value explicitly")
    return arr


def _as_strata(data: ArrayLike | Sequence[ArrayLike], name: str) -> list[NDArray[np.float64]]:
    """Normalise one sample or a sequence of per-stratum samples into a list of 1-D arrays."""
    if isinstance(data, np.ndarray) and data.ndim <= 1:
        return [_as_float_array(data, name)]
    if isinstance(data, Sequence) and data and all(np.ndim(d) == 1 for d in data):
        return [_as_float_array(d, name) for d in data]
    return [_as_float_array(data, name)]


def _generator(rng: RngLike) -> np.random.Generator:
    """Return ``rng`` itself if it is a Generator, else a fresh PCG64 generator seeded by it."""
    return rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)


def iqm(values: ArrayLike, axis: int | None = None) -> float | NDArray[np.float64]:
    """Interquartile mean: the mean of the middle 50% of the values (rliable's definition).

    ``floor(n / 4)`` values are cut from each end (``scipy.stats.trim_mean(x, 0.25)``), so for
    ``n < 4`` this is the plain mean and for ``n = 5`` the mean of the middle three.

    Args:
        values: The scores. Infinite values are allowed (they sort to the ends).
        axis: Axis along which to compute; ``None`` flattens first.

    Returns:
        The IQM (a float when ``axis`` is None, else an array); NaN for an empty input.
    """
    arr = np.asarray(values, dtype=np.float64)
    if axis is None:
        arr = arr.reshape(-1)
        if arr.size == 0:
            return math.nan
        return float(sps.trim_mean(arr, 0.25))
    return np.asarray(sps.trim_mean(arr, 0.25, axis=axis), dtype=np.float64)


def order_statistic_rank(n: int, confidence_level: float = 0.95) -> int:
    """The rank ``j`` of the order-statistic interval ``[x_(j), x_(n+1-j)]`` for ``n`` values.

    ``j`` is the largest rank with ``1 - 2 P(Bin(n, 1/2) <= j - 1) >= confidence_level``: the
    probability that the interval covers the population median, for any continuous
    distribution. When even ``j = 1`` (the sample's range) falls short — fewer than 6 values at
    95% — ``j`` is 1.

    Args:
        n: Number of values (>= 1).
        confidence_level: The nominal coverage of the median, in (0, 1).

    Returns:
        ``j`` (at 95%: 1 for ``n <= 8``, 2 for 9 to 11, 3 for 12 to 14, 4 for 15 and 16...).

    Raises:
        ValueError: If ``n < 1`` or ``confidence_level`` is not in (0, 1).
    """
    if n < 1:
        raise ValueError(f"n must be >= 1; got {n!r}")
    if not 0.0 < confidence_level < 1.0:
        raise ValueError(f"confidence_level must be in (0, 1); got {confidence_level!r}")
    tail = (1.0 - confidence_level) / 2.0
    j = 1
    while j < (n + 1) // 2 and sps.binom.cdf(j, n, 0.5) <= tail + 1e-12:
        j += 1
    return j


def order_statistic_interval(
    values: ArrayLike, axis: int = -1, confidence_level: float = 0.95
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The order-statistic interval ``[x_(j), x_(n+1-j)]`` along ``axis`` (vectorised).

    ``j`` is :func:`order_statistic_rank`. The interval always contains the sample's IQM (it
    spans at least the middle half of the sorted values) and is a function of the data alone:
    no resampling, no seed.

    Args:
        values: Samples, ``n`` values each along ``axis``.
        axis: The axis holding each sample's values.
        confidence_level: The nominal coverage of the population median.

    Returns:
        The lower and upper bounds (arrays with ``axis`` removed); NaN when ``n < 2``.
    """
    arr = np.moveaxis(np.asarray(values, dtype=np.float64), axis, -1)
    n = arr.shape[-1]
    if n < 2:
        nan = np.full(arr.shape[:-1], math.nan)
        return nan, nan.copy()
    j = order_statistic_rank(n, confidence_level)
    ordered = np.sort(arr, axis=-1)
    return ordered[..., j - 1], ordered[..., n - j]


def _percentile_interval(boot: NDArray[np.float64], confidence_level: float) -> tuple[float, float]:
    """Percentile interval of a bootstrap distribution that may contain +-inf values.

    Linear interpolation between a finite value and an infinite one is undefined (0 * inf), so
    when the distribution is not all finite the bounds are taken as order statistics
    ("inverted CDF") instead.
    """
    alpha = (1.0 - confidence_level) / 2.0
    method = "linear" if np.isfinite(boot).all() else "inverted_cdf"
    low, high = np.quantile(boot, [alpha, 1.0 - alpha], method=method)
    return float(low), float(high)


def _resample_indices(
    gen: np.random.Generator, sizes: Sequence[int], n_resamples: int
) -> list[NDArray[np.intp]]:
    """Draw, for each stratum of the given size, an ``(n_resamples, size)`` index matrix."""
    return [gen.integers(0, size, size=(n_resamples, size)) for size in sizes]


def bootstrap_ci(
    data: ArrayLike | Sequence[ArrayLike],
    statistic: Callable[..., float | NDArray[np.float64]] = iqm,
    *,
    n_resamples: int = DEFAULT_RESAMPLES,
    confidence_level: float = 0.95,
    rng: RngLike = 0,
) -> Estimate:
    """Stratified percentile bootstrap CI of ``statistic`` over the pooled sample.

    Each resample draws, independently inside each stratum, as many values (with replacement)
    as the stratum holds, then applies ``statistic`` to the concatenation of all strata. With a
    single stratum this is the ordinary percentile bootstrap.

    Args:
        data: One 1-D sample, or a sequence of 1-D samples (one per stratum: task, env or grid
            configuration). Strata may have different sizes.
        statistic: A function of an array and an ``axis`` keyword (like :func:`iqm` or
            ``numpy.median``) that reduces along ``axis``; it is called once, vectorised, on an
            ``(n_resamples, n)`` matrix with ``axis=-1``, and once on the data for the estimate.
        n_resamples: Number of bootstrap resamples.
        confidence_level: Two-sided coverage of the interval, in (0, 1).
        rng: A seed or a Generator; a seed makes the interval reproducible.

    Returns:
        The statistic on the observed data and its bootstrap interval (NaN when ``data`` is
        empty).

    Raises:
        ValueError: If ``confidence_level`` is not in (0, 1), ``n_resamples < 1`` or the data
            contain NaN.
    """
    if not 0.0 < confidence_level < 1.0:
        raise ValueError(f"confidence_level must be in (0, 1); got {confidence_level!r}")
    if n_resamples < 1:
        raise ValueError(f"n_resamples must be >= 1; got {n_resamples!r}")
    strata = [s for s in _as_strata(data, "data") if s.size > 0]
    if not strata:
        return Estimate(math.nan, math.nan, math.nan, confidence_level)
    pooled = np.concatenate(strata)
    point = float(statistic(pooled, axis=-1))
    gen = _generator(rng)
    indices = _resample_indices(gen, [s.size for s in strata], n_resamples)
    resampled = np.concatenate([s[idx] for s, idx in zip(strata, indices, strict=True)], axis=1)
    boot = np.asarray(statistic(resampled, axis=-1), dtype=np.float64)
    low, high = _percentile_interval(boot, confidence_level)
    return Estimate(point, low, high, confidence_level)


def iqm_ci(
    data: ArrayLike | Sequence[ArrayLike],
    *,
    method: str = "order_statistic",
    n_resamples: int = DEFAULT_RESAMPLES,
    confidence_level: float = 0.95,
    rng: RngLike = 0,
) -> Estimate:
    """IQM with a confidence interval and that interval's measured coverage.

    Args:
        data: One 1-D sample of scores (e.g. final return per seed); with
            ``method="percentile_bootstrap"`` also one sample per stratum.
        method: ``"order_statistic"`` (default, the tables' method:
            :func:`order_statistic_interval`, deterministic) or ``"percentile_bootstrap"``
            (:func:`bootstrap_ci`, rliable's default; below its nominal coverage at few seeds).
        n_resamples: Bootstrap resamples (percentile bootstrap only).
        confidence_level: Two-sided nominal coverage of the interval.
        rng: A seed or a Generator (percentile bootstrap only).

    Returns:
        The IQM, its interval (NaN bounds for fewer than 2 values with the order-statistic
        method) and the method's measured coverage at this sample size
        (:func:`measured_coverage`; None where it was not measured).

    Raises:
        ValueError: If ``method`` is unknown, the data contain NaN, or several strata are
            given to the order-statistic method.
    """
    if method not in IQM_METHODS:
        raise ValueError(f"unknown IQM interval method {method!r}; use one of {', '.join(IQM_METHODS)}")
    if method == "percentile_bootstrap":
        est = bootstrap_ci(data, iqm, n_resamples=n_resamples, confidence_level=confidence_level, rng=rng)
        strata = [s for s in _as_strata(data, "data") if s.size]
        sizes = [s.size for s in strata]
    else:
        if not 0.0 < confidence_level < 1.0:
            raise ValueError(f"confidence_level must be in (0, 1); got {confidence_level!r}")
        strata = [s for s in _as_strata(data, "data") if s.size]
        if len(strata) > 1:
            raise ValueError(
                f"the order-statistic interval needs one sample; got {len(strata)} strata; "
                "pass method='percentile_bootstrap' for a stratified interval"
            )
        if not strata:
            return Estimate(math.nan, math.nan, math.nan, confidence_level)
        x = strata[0]
        low, high = order_statistic_interval(x, confidence_level=confidence_level)
        est = Estimate(float(iqm(x)), float(low), float(high), confidence_level)
        sizes = [x.size]
    if len(sizes) != 1 or math.isnan(est.low):
        return est
    coverage = measured_coverage("iqm", method, sizes[0], confidence_level=confidence_level)
    return Estimate(est.value, est.low, est.high, confidence_level, coverage)


def iqm_ci_per_column(
    values: ArrayLike,
    *,
    n_resamples: int = 1000,
    confidence_level: float = 0.95,
    rng: RngLike = 0,
    max_chunk: int = 2_000_000,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """IQM over runs at each of many points (a learning curve), with bootstrap bands.

    Runs (rows) are the resampling unit: a resample draws whole runs with replacement and the
    same draw is used at every column, so the band reflects seed-to-seed variation of entire
    curves, as in rliable's IQM curves.

    Args:
        values: An ``(n_runs, n_points)`` matrix, e.g. each seed's return on a common grid.
        n_resamples: Number of bootstrap resamples.
        confidence_level: Two-sided coverage of the band.
        rng: A seed or a Generator.
        max_chunk: Largest number of floats materialised at once (columns are processed in
            chunks to bound memory).

    Returns:
        Three arrays of length ``n_points``: the IQM, the lower and the upper band.

    Raises:
        ValueError: If ``values`` is not 2-D with at least one row, or contains NaN.
    """
    mat = np.asarray(values, dtype=np.float64)
    if mat.ndim != 2 or mat.shape[0] == 0:
        raise ValueError(f"values must be an (n_runs, n_points) matrix; got shape {mat.shape}")
    if np.isnan(mat).any():
        raise ValueError("values contains NaN; evaluate every run on a common support first")
    n_runs, n_points = mat.shape
    point = np.asarray(iqm(mat, axis=0), dtype=np.float64)
    idx = _generator(rng).integers(0, n_runs, size=(n_resamples, n_runs))
    alpha = (1.0 - confidence_level) / 2.0
    low = np.empty(n_points)
    high = np.empty(n_points)
    step = max(1, max_chunk // max(1, n_resamples * n_runs))
    for start in range(0, n_points, step):
        cols = slice(start, start + step)
        boot = np.asarray(iqm(mat[:, cols][idx], axis=1), dtype=np.float64)  # (B, chunk)
        low[cols], high[cols] = np.quantile(boot, [alpha, 1.0 - alpha], axis=0)
    return point, low, high


def median_time_to_threshold(times: ArrayLike) -> CensoredMedian:
    """Median time-to-threshold with censored runs counted as never reaching it.

    Args:
        times: One time per run (seconds or env steps); ``+inf`` for a run that never reached
            the threshold (censored). ``None`` entries are treated as censored too.

    Returns:
        The sample median with censored runs at ``+inf`` — finite only when strictly more than
        half of the runs succeeded (for an even count the two middle values are averaged, so
        with exactly half succeeding it is ``inf``) — and the success count.

    Raises:
        ValueError: If a time is NaN or negative.
    """
    raw = [math.inf if t is None else t for t in np.asarray(times, dtype=object).reshape(-1)]
    arr = _as_float_array(raw, "times")
    if (arr < 0).any():
        raise ValueError("times must be >= 0 (use +inf for runs that never reached the threshold)")
    n_total = int(arr.size)
    n_success = int(np.isfinite(arr).sum())
    if n_total == 0:
        return CensoredMedian(math.nan, 0, 0)
    ordered = np.sort(arr)
    mid = n_total // 2
    if n_total % 2:
        median = float(ordered[mid])
    else:
        lo, hi = float(ordered[mid - 1]), float(ordered[mid])
        median = math.inf if math.isinf(hi) else (lo + hi) / 2.0
    return CensoredMedian(median, n_success, n_total)


def common_horizon(*samples: tuple[ArrayLike, ArrayLike]) -> float:
    """The horizon at which runs censored at different times can be compared.

    Each sample is ``(times, reached)`` per run: the time it reached the threshold, or, if it
    did not, the time it was last observed (its censoring time, e.g. its total training). A
    run censored at ``h`` says nothing about whether it would have reached the threshold
    after ``h``, so comparisons are made at the earliest censoring time among all the runs;
    with no censored run every crossing is comparable and the horizon is ``+inf``.

    Args:
        *samples: One ``(times, reached)`` pair per group of runs compared.

    Returns:
        The smallest censoring time over every sample (``inf`` if no run is censored).

    Raises:
        ValueError: If a sample's two arrays differ in length or a time is NaN.
    """
    horizon = math.inf
    for times, reached in samples:
        t = _as_float_array(times, "times")
        ok = np.asarray(reached, dtype=bool).reshape(-1)
        if t.shape != ok.shape:
            raise ValueError(f"times and reached differ in length: {t.size} vs {ok.size}")
        if (~ok).any():
            horizon = min(horizon, float(t[~ok].min()))
    return horizon


def truncate_at_horizon(times: ArrayLike, reached: ArrayLike, horizon: float) -> NDArray[np.float64]:
    """Times-to-threshold as seen at ``horizon``: a crossing after it counts as not reached.

    Args:
        times: Per run, the time it reached the threshold or its censoring time.
        reached: Per run, whether it reached the threshold.
        horizon: The common horizon (see :func:`common_horizon`).

    Returns:
        Per run, its crossing time if it reached the threshold at or before ``horizon``, else
        ``+inf`` — the input of :func:`median_time_to_threshold` and of
        :func:`probability_of_improvement` with ``lower_is_better=True``.

    Raises:
        ValueError: If the two arrays differ in length or a time is NaN.
    """
    t = _as_float_array(times, "times")
    ok = np.asarray(reached, dtype=bool).reshape(-1)
    if t.shape != ok.shape:
        raise ValueError(f"times and reached differ in length: {t.size} vs {ok.size}")
    return np.where(ok & (t <= horizon), t, math.inf)


def kaplan_meier(times: ArrayLike, reached: ArrayLike) -> KaplanMeier:
    """Kaplan–Meier estimate of the probability of *not yet* having reached the threshold.

    Use it when runs are censored at different times (e.g. a wall-clock budget, or a run still
    in progress); when every censored run was censored after every success it gives the same
    curve as the empirical one.

    Args:
        times: Per run, the time it reached the threshold, or the time it was last observed
            (its censoring time) if it did not.
        reached: Per run, whether it reached the threshold (``True``) or was censored.

    Returns:
        The distinct success times, ``S(t)`` just after each, and the KM median (the first
        success time with ``S(t) <= 0.5``; ``inf`` if none).

    Raises:
        ValueError: If the two inputs differ in length or a time is NaN.
    """
    t = _as_float_array(times, "times")
    event = np.asarray(reached, dtype=bool).reshape(-1)
    if t.shape != event.shape:
        raise ValueError(f"times and reached differ in length: {t.size} vs {event.size}")
    event_times = np.unique(t[event])
    survival = np.empty(event_times.size, dtype=np.float64)
    s = 1.0
    for i, ti in enumerate(event_times):
        at_risk = int((t >= ti).sum())
        deaths = int(((t == ti) & event).sum())
        s *= 1.0 - deaths / at_risk
        survival[i] = s
    below = np.flatnonzero(survival <= 0.5 + 1e-12)
    median = float(event_times[below[0]]) if below.size else math.inf
    return KaplanMeier(event_times, survival, median)


def success_rate(
    n_success: int,
    n_total: int,
    *,
    confidence_level: float = 0.95,
    method: str = "wilson",
) -> Estimate:
    """Success rate ``n_success / n_total`` with a binomial confidence interval.

    Args:
        n_success: Number of runs that reached the threshold.
        n_total: Number of runs.
        confidence_level: Two-sided coverage.
        method: ``"wilson"`` (Wilson score, default; good coverage at small n), ``"wilsoncc"``
            (with continuity correction) or ``"exact"`` (Clopper–Pearson, conservative).

    Returns:
        The rate and its interval (NaN when ``n_total == 0``).

    Raises:
        ValueError: If the counts are inconsistent.
    """
    if n_total < 0 or not 0 <= n_success <= n_total:
        raise ValueError(f"need 0 <= n_success <= n_total; got {n_success}/{n_total}")
    if n_total == 0:
        return Estimate(math.nan, math.nan, math.nan, confidence_level)
    ci = sps.binomtest(n_success, n_total).proportion_ci(confidence_level=confidence_level, method=method)
    return Estimate(n_success / n_total, float(ci.low), float(ci.high), confidence_level)


def _poi_matrix(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """``P(X > Y) + 0.5 P(X = Y)`` over the last two axes of broadcast ``x[..., :, None]``."""
    xx = x[..., :, None]
    yy = y[..., None, :]
    wins = (xx > yy).astype(np.float64) + 0.5 * (xx == yy)
    return wins.mean(axis=(-2, -1))


def _paired_strata(
    x: ArrayLike | Sequence[ArrayLike], y: ArrayLike | Sequence[ArrayLike]
) -> tuple[list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """Normalise X and Y into the same number of non-empty strata."""
    xs, ys = _as_strata(x, "x"), _as_strata(y, "y")
    if len(xs) != len(ys):
        raise ValueError(f"x and y have different numbers of strata: {len(xs)} vs {len(ys)}")
    if any(a.size == 0 or b.size == 0 for a, b in zip(xs, ys, strict=True)):
        raise ValueError("every stratum of x and y needs at least one value")
    return xs, ys


def probability_of_improvement(
    x: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    lower_is_better: bool = False,
) -> float:
    """Probability that a random run of X beats a random run of Y (ties count one half).

    This is the Mann–Whitney ``U / (n m)``; with several strata (tasks), the mean of the
    per-stratum values. Infinite values (censored times) compare as usual, two censored runs
    tie.

    Args:
        x: Scores of X (e.g. the pretrained runs), one sample or one per stratum.
        y: Scores of Y (e.g. the runs from scratch), with the same strata as ``x``.
        lower_is_better: If True (e.g. time-to-threshold), "beats" means "is smaller".

    Returns:
        ``P(X beats Y)`` in [0, 1]; 0.5 means no difference.
    """
    xs, ys = _paired_strata(x, y)
    sign = -1.0 if lower_is_better else 1.0
    return float(np.mean([_poi_matrix(sign * a, sign * b) for a, b in zip(xs, ys, strict=True)]))


def newcombe_interval(
    theta: ArrayLike, m: int, n: int, confidence_level: float = 0.95
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Newcombe's score interval for ``P(X > Y)`` from ``m`` and ``n`` runs (vectorised).

    Newcombe (2006, "Confidence intervals for an effect size measure based on the Mann–Whitney
    statistic. Part 2", method 5): the set of ``theta`` with ``(theta_hat - theta)^2 <= z^2
    V(theta)``, where ``V`` is the Hanley–McNeil variance of the Mann–Whitney estimate with both
    sample sizes replaced by their mean ``N* = (m + n) / 2``::

        V(t) = t (1 - t) / (m n) * [1 + (N* - 1) ((1 - t) / (2 - t) + t / (1 + t))]

    Like Wilson's interval for a proportion it stays inside [0, 1] and does not collapse when
    every pair is won (``theta_hat = 1``). The bounds are found by bisection (60 halvings, so
    to about 1e-18), deterministic.

    Args:
        theta: Estimates ``theta_hat`` in [0, 1] (any shape).
        m: Runs of X.
        n: Runs of Y.
        confidence_level: Two-sided nominal coverage.

    Returns:
        The lower and upper bounds, shaped like ``theta``.

    Raises:
        ValueError: If ``m`` or ``n`` is below 1, ``theta`` is outside [0, 1] or the level is
            not in (0, 1).
    """
    if m < 1 or n < 1:
        raise ValueError(f"need at least one run on each side; got m={m!r}, n={n!r}")
    if not 0.0 < confidence_level < 1.0:
        raise ValueError(f"confidence_level must be in (0, 1); got {confidence_level!r}")
    th = np.asarray(theta, dtype=np.float64)
    if np.isnan(th).any() or (th < 0).any() or (th > 1).any():
        raise ValueError("theta must lie in [0, 1]")
    z2 = float(sps.norm.ppf(0.5 + confidence_level / 2.0)) ** 2
    half = (m + n) / 2.0

    def excess(t: NDArray[np.float64]) -> NDArray[np.float64]:
        var = t * (1 - t) / (m * n) * (1 + (half - 1) * ((1 - t) / (2 - t) + t / (1 + t)))
        return (th - t) ** 2 - z2 * var

    # lower bound: excess > 0 at a, <= 0 at b (excess(0) = theta^2, excess(theta) <= 0)
    a, b = np.zeros_like(th), th.copy()
    # upper bound: excess <= 0 at c, > 0 at d (excess(1) = (1 - theta)^2)
    c, d = th.copy(), np.ones_like(th)
    for _ in range(60):
        mid = (a + b) / 2
        above = excess(mid) > 0
        a, b = np.where(above, mid, a), np.where(above, b, mid)
        mid = (c + d) / 2
        above = excess(mid) > 0
        c, d = np.where(above, c, mid), np.where(above, mid, d)
    low = np.where(th <= 0, 0.0, b)
    high = np.where(th >= 1, 1.0, c)
    return low, high


def probability_of_improvement_ci(
    x: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    lower_is_better: bool = False,
    method: str = "newcombe",
    n_resamples: int = DEFAULT_RESAMPLES,
    confidence_level: float = 0.95,
    rng: RngLike = 0,
) -> Estimate:
    """:func:`probability_of_improvement` with a confidence interval and its measured coverage.

    Args:
        x: Scores of X, one sample (or, for the bootstrap, one per stratum).
        y: Scores of Y, with the same strata.
        lower_is_better: If True, "beats" means "is smaller".
        method: ``"newcombe"`` (default, the tables' method: :func:`newcombe_interval`,
            deterministic, one stratum) or ``"percentile_bootstrap"`` (X and Y resampled
            independently inside each stratum, seeded).
        n_resamples: Bootstrap resamples (percentile bootstrap only).
        confidence_level: Two-sided nominal coverage.
        rng: A seed or a Generator (percentile bootstrap only).

    Returns:
        The probability of improvement, its interval and the method's measured coverage at
        these sample sizes (:func:`measured_coverage` with ``(len(x), len(y))``; None where it
        was not measured).

    Raises:
        ValueError: If ``method`` is unknown, the strata do not match, a stratum is empty, or
            several strata are given to Newcombe's interval.
    """
    if method not in POI_METHODS:
        raise ValueError(f"unknown interval method {method!r}; use one of {', '.join(POI_METHODS)}")
    if not 0.0 < confidence_level < 1.0:
        raise ValueError(f"confidence_level must be in (0, 1); got {confidence_level!r}")
    xs, ys = _paired_strata(x, y)
    sign = -1.0 if lower_is_better else 1.0
    point = probability_of_improvement(xs, ys, lower_is_better=lower_is_better)
    if method == "newcombe":
        if len(xs) > 1:
            raise ValueError(
                f"Newcombe's interval is for one stratum; got {len(xs)} strata; "
                "pass method='percentile_bootstrap' for a stratified interval"
            )
        lo, hi = newcombe_interval(point, xs[0].size, ys[0].size, confidence_level)
        low, high = float(lo), float(hi)
    else:
        gen = _generator(rng)
        per_stratum = []
        for a, b in zip(xs, ys, strict=True):
            ia = gen.integers(0, a.size, size=(n_resamples, a.size))
            ib = gen.integers(0, b.size, size=(n_resamples, b.size))
            per_stratum.append(_poi_matrix(sign * a[ia], sign * b[ib]))
        boot = np.mean(per_stratum, axis=0)
        low, high = _percentile_interval(boot, confidence_level)
    coverage = None
    if len(xs) == 1:
        coverage = measured_coverage(
            "probability_of_improvement",
            method,
            xs[0].size,
            ys[0].size,
            confidence_level=confidence_level,
        )
    return Estimate(point, low, high, confidence_level, coverage)


@functools.lru_cache(maxsize=1)
def coverage_table() -> Mapping[str, Any]:
    """The measured coverages, as written by ``scripts/interval_coverage.py``.

    Returns:
        The parsed ``es_bench/protocols/results/data/interval_coverage.json``: per statistic
        (``"iqm"``, ``"probability_of_improvement"``), its simulated distributions and, per
        interval method, the coverage on each distribution at each sample size.

    Raises:
        EsBenchError: If the file is missing or unreadable.
    """
    folder, name = COVERAGE_FILE.split("/")
    try:
        text = (resources.files("es_bench.protocols.results") / folder / name).read_text(encoding="utf-8")
        return json.loads(text)
    except (FileNotFoundError, json.JSONDecodeError) as exc:
        raise EsBenchError(
            f"cannot read the interval coverage table es_bench/protocols/results/{COVERAGE_FILE}: {exc}; "
            "regenerate it with: python scripts/interval_coverage.py"
        ) from exc


def measured_coverage(
    statistic: str, method: str, *sizes: int, confidence_level: float = 0.95
) -> float | None:
    """The worst simulated coverage of an interval method at a sample size.

    Looks the figures up in :func:`coverage_table`; the worst is taken over every distribution
    the script simulated (for the IQM: normal, lognormal and learn/fail mixtures; for the
    probability of improvement: shifts, skewed and censored pairs).

    Args:
        statistic: ``"iqm"`` or ``"probability_of_improvement"``.
        method: The interval method (e.g. ``"order_statistic"``, ``"newcombe"``).
        *sizes: The sample size (IQM) or the two sample sizes ``m, n`` (probability of
            improvement).
        confidence_level: The interval's nominal level; figures exist only for the level the
            script simulated (0.95).

    Returns:
        The smallest coverage over the distributions, or None when this method, size or level
        was not simulated.
    """
    table = coverage_table()
    if not math.isclose(confidence_level, float(table.get("confidence_level", math.nan))):
        return None
    per_distribution = table.get(statistic, {}).get("methods", {}).get(method, {}).get("coverage", {})
    key = "x".join(str(int(s)) for s in sizes)
    values = [float(by_size[key]) for by_size in per_distribution.values() if key in by_size]
    if not values or len(values) != len(per_distribution):
        return None
    return min(values)
