"""Statistics over seeds: IQM, stratified bootstrap CIs, censored medians, success, P(X > Y).

Every number that goes into a report or a leaderboard is computed here, so that the
conventions live in one place:

* **IQM** (interquartile mean) follows rliable (Agarwal et al., 2021): the mean of the middle
  50% of the scores, computed as ``scipy.stats.trim_mean(x, 0.25)``. When ``n`` is not a
  multiple of 4, ``trim_mean`` cuts ``floor(0.25 * n)`` scores from each end (it never cuts a
  fraction of a score), so with 5 seeds the IQM is the mean of the middle 3 and with fewer than
  4 scores it is the plain mean. We keep rliable's convention so our numbers are comparable
  with papers that use rliable.
* **Confidence intervals** are percentile bootstrap intervals (rliable's default). Resampling
  is *stratified*: runs are resampled with replacement inside each stratum (task, env or grid
  configuration), never across strata, so every resample keeps the design's shape. The
  resampling uses a seeded :class:`numpy.random.Generator`, so the same data and seed always
  give the same interval — a report regenerates byte for byte.
* **Time-to-threshold** is a censored quantity: a run that never reaches the threshold has
  time ``+inf`` (it is *not* dropped). The median is therefore finite only when more than half
  of the runs succeeded, and is always reported with ``n/N success``. A Kaplan–Meier estimator
  is provided for runs censored at different times (e.g. wall-clock budgets).
* **Success rate** CIs are Wilson score intervals (or Clopper–Pearson "exact") from
  :meth:`scipy.stats.binomtest`.
* **Probability of improvement** ``P(X > Y)`` is the Mann–Whitney statistic ``U / (n m)``: the
  fraction of (x, y) pairs with ``x > y``, ties counting one half; with several strata it is
  the average of the per-stratum values (rliable's definition). Its CI resamples X and Y
  independently inside each stratum.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats as sps

from es_bench.protocols.results.formatting import format_number

__all__ = [
    "CensoredMedian",
    "Estimate",
    "KaplanMeier",
    "RngLike",
    "bootstrap_ci",
    "iqm",
    "iqm_ci",
    "iqm_ci_per_column",
    "kaplan_meier",
    "median_time_to_threshold",
    "probability_of_improvement",
    "probability_of_improvement_ci",
    "success_rate",
]

RngLike = int | np.random.Generator
"""A seed or a generator; an int seed makes the bootstrap reproducible."""

DEFAULT_RESAMPLES = 2000
"""Bootstrap resamples used by default (enough for stable 95% percentile bounds at 3 digits)."""


@dataclass(frozen=True)
class Estimate:
    """A point estimate with a two-sided confidence interval.

    Attributes:
        value: The point estimate (NaN when there was no data).
        low: The lower confidence bound.
        high: The upper confidence bound.
        confidence_level: The interval's nominal coverage, e.g. 0.95.
    """

    value: float
    low: float
    high: float
    confidence_level: float = 0.95

    def format(self, digits: int = 4) -> str:
        """Render as ``"value [low, high]"`` with ``digits`` significant figures.

        Args:
            digits: Significant figures for each of the three numbers.

        Returns:
            The text used in report and leaderboard tables (``"n/a"`` when there was no data).
        """
        if math.isnan(self.value):
            return "n/a"
        value, low, high = (format_number(v, digits) for v in (self.value, self.low, self.high))
        return f"{value} [{low}, {high}]"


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
    n_resamples: int = DEFAULT_RESAMPLES,
    confidence_level: float = 0.95,
    rng: RngLike = 0,
) -> Estimate:
    """IQM with a stratified percentile bootstrap CI (see :func:`bootstrap_ci`).

    Args:
        data: One 1-D sample of scores (e.g. final return per seed), or one per stratum.
        n_resamples: Number of bootstrap resamples.
        confidence_level: Two-sided coverage of the interval.
        rng: A seed or a Generator.

    Returns:
        The IQM and its interval.
    """
    return bootstrap_ci(data, iqm, n_resamples=n_resamples, confidence_level=confidence_level, rng=rng)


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


def probability_of_improvement_ci(
    x: ArrayLike | Sequence[ArrayLike],
    y: ArrayLike | Sequence[ArrayLike],
    *,
    lower_is_better: bool = False,
    n_resamples: int = DEFAULT_RESAMPLES,
    confidence_level: float = 0.95,
    rng: RngLike = 0,
) -> Estimate:
    """:func:`probability_of_improvement` with a stratified bootstrap percentile CI.

    X and Y are resampled independently (they are different runs), inside each stratum.

    Args:
        x: Scores of X, one sample or one per stratum.
        y: Scores of Y, with the same strata.
        lower_is_better: If True, "beats" means "is smaller".
        n_resamples: Number of bootstrap resamples.
        confidence_level: Two-sided coverage.
        rng: A seed or a Generator.

    Returns:
        The probability of improvement and its interval.
    """
    if not 0.0 < confidence_level < 1.0:
        raise ValueError(f"confidence_level must be in (0, 1); got {confidence_level!r}")
    xs, ys = _paired_strata(x, y)
    sign = -1.0 if lower_is_better else 1.0
    point = probability_of_improvement(xs, ys, lower_is_better=lower_is_better)
    gen = _generator(rng)
    per_stratum = []
    for a, b in zip(xs, ys, strict=True):
        ia = gen.integers(0, a.size, size=(n_resamples, a.size))
        ib = gen.integers(0, b.size, size=(n_resamples, b.size))
        per_stratum.append(_poi_matrix(sign * a[ia], sign * b[ib]))
    boot = np.mean(per_stratum, axis=0)
    low, high = _percentile_interval(boot, confidence_level)
    return Estimate(point, low, high, confidence_level)
