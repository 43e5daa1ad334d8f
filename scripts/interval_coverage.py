"""Measure, by simulation, how often each interval method covers the truth; write the JSON.

The tables' intervals are only as good as their coverage at the seed counts a study runs (2 to
10, typically). This script draws many synthetic studies from distributions whose truth is
known, computes each candidate interval on each, and counts how often it contains the truth:

* **IQM** — the truth is the *population* IQM, the 25%-trimmed mean of the distribution,
  ``2 * integral of Q(u) du over [0.25, 0.75]`` (``Q`` its quantile function), integrated
  numerically. Distributions: normal, lognormal (sigma = 1, strongly right-skewed) and
  "learn/fail" mixtures — a share of the seeds fail (return ~ N(0, 1)), the rest learn
  (return ~ N(10, 2^2)) — with 20%, 30% and 50% of seeds failing. Methods: the
  order-statistic interval (the tables' method, ``stats.order_statistic_interval``), the
  percentile bootstrap (rliable's default, the tables' former method), BCa, the bootstrap-t
  (studentized with Yuen's trimmed-mean standard error), and two t intervals on the trimmed
  mean with winsorized variance and ``n - 2g - 1`` degrees of freedom (``g`` values trimmed
  per end): Tukey–McLaughlin's standard error ``s_w / ((1 - 2g/n) sqrt(n))`` and Yuen's
  ``sqrt((n - 1) s_w^2 / (h (h - 1)))``, ``h = n - 2g``.
* **Probability of improvement** ``P(X > Y)`` (ties one half) — the truth is computed by
  numerical integration. Scenarios: normal shifts (truth 0.5, 0.76, 0.92), lognormal against
  normal, two learn/fail mixtures, and times-to-threshold censored at a common horizon (many
  ties). Methods: Newcombe's score interval (the tables' method,
  ``stats.newcombe_interval``), the percentile bootstrap and the Brunner–Munzel t interval.

Every simulated study is seeded from ``--seed``, the distribution's name and the sample size,
so a figure can be recomputed on its own (``tests/protocols/results/test_coverage.py`` does)
and rerunning the script rewrites the same file. The tables read the figures from the JSON
(``stats.measured_coverage``): an interval whose worst coverage at its sample size is below
``stats.ACCEPTED_COVERAGE`` is printed with that coverage.

Usage::

    python scripts/interval_coverage.py            # everything (a few minutes on one core)
    python scripts/interval_coverage.py --quick    # fewer replications, printed, not written
    python scripts/interval_coverage.py --markdown # the summary table of docs/reports.md
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy import integrate, optimize
from scipy import stats as sps

from es_bench.protocols.results import stats

DEFAULT_OUTPUT = (
    Path(__file__).resolve().parents[1] / "es_bench" / "protocols" / "results" / stats.COVERAGE_FILE
)
DEFAULT_SEED = 0
CONFIDENCE_LEVEL = 0.95
REPS = 20_000
"""Replications per figure for the deterministic methods (binomial s.e. about 0.0017 at 0.95)."""
BOOT_REPS = 2_000
"""Replications per figure for the bootstrap methods (s.e. about 0.005 at 0.95)."""
RESAMPLES = 1_000
"""Bootstrap resamples per replication."""
IQM_SIZES = tuple(range(2, 21))
IQM_BOOT_SIZES = tuple(range(2, 11))
POI_SIZES = tuple(range(2, 13))
POI_BOOT_SIZES = ((3, 3), (5, 5), (10, 10))

Sampler = Callable[[np.random.Generator, tuple[int, ...]], NDArray[np.float64]]


class Measured(NamedTuple):
    """One method on one distribution at one sample size.

    Attributes:
        coverage: Share of simulated studies whose interval contains the truth.
        median_width: Median interval width (in population IQRs for the IQM); inf when more
            than half of the intervals are unbounded.
        infinite: Share of studies whose interval is unbounded (the bootstrap-t's, when a
            resample's standard error is 0).
    """

    coverage: float
    median_width: float
    infinite: float


def _measure(low: NDArray[np.float64], high: NDArray[np.float64], truth: float, unit: float) -> Measured:
    covered = (low <= truth + 1e-12) & (truth - 1e-12 <= high)
    width = high - low
    return Measured(float(covered.mean()), float(np.median(width) / unit), float(np.isinf(width).mean()))


@dataclass(frozen=True)
class Distribution:
    """A distribution of per-seed scores with a known population IQM.

    Attributes:
        name: Key in the JSON.
        description: What it is, in words.
        sample: Draws an array of the given shape.
        ppf: Its quantile function (scalar).
    """

    name: str
    description: str
    sample: Sampler
    ppf: Callable[[float], float]

    @functools.cached_property
    def iqm(self) -> float:
        """The population IQM: ``2 * integral_{0.25}^{0.75} Q(u) du``, by adaptive quadrature."""
        value, _ = integrate.quad(self.ppf, 0.25, 0.75, limit=200, epsabs=1e-11, epsrel=1e-11)
        return 2.0 * value

    @functools.cached_property
    def iqr(self) -> float:
        """``Q(0.75) - Q(0.25)``: the unit interval widths are reported in."""
        return self.ppf(0.75) - self.ppf(0.25)


def _learn_fail(fail: float) -> Distribution:
    """Seeds that fail (N(0, 1)) with probability ``fail``, else learn (N(10, 2^2))."""

    def sample(rng: np.random.Generator, shape: tuple[int, ...]) -> NDArray[np.float64]:
        failed = rng.random(shape) < fail
        return np.where(failed, rng.normal(0.0, 1.0, shape), rng.normal(10.0, 2.0, shape))

    def cdf(x: float) -> float:
        return fail * sps.norm.cdf(x, 0.0, 1.0) + (1 - fail) * sps.norm.cdf(x, 10.0, 2.0)

    def ppf(u: float) -> float:
        return optimize.brentq(lambda x: cdf(x) - u, -20.0, 40.0, xtol=1e-13, rtol=1e-13)

    pct = round(100 * fail)
    return Distribution(
        f"learn/fail {pct}%",
        f"{pct}% of seeds fail (N(0, 1)), the rest learn (N(10, 2^2))",
        sample,
        ppf,
    )


DISTRIBUTIONS = {
    d.name: d
    for d in [
        Distribution(
            "normal", "N(0, 1)", lambda r, s: r.normal(0.0, 1.0, s), lambda u: float(sps.norm.ppf(u))
        ),
        Distribution(
            "lognormal",
            "exp(N(0, 1)): right-skewed (skewness 6.2)",
            lambda r, s: r.lognormal(0.0, 1.0, s),
            lambda u: float(sps.lognorm.ppf(u, 1.0)),
        ),
        _learn_fail(0.2),
        _learn_fail(0.3),
        _learn_fail(0.5),
    ]
}
"""The IQM's simulated distributions, by name."""


def _rng(seed: int, *parts: str | int) -> np.random.Generator:
    """A generator seeded from ``seed`` and names/sizes (stable across runs and machines)."""
    return np.random.default_rng(
        [seed, *(zlib.crc32(p.encode()) if isinstance(p, str) else int(p) for p in parts)]
    )


# ---------------------------------------------------------------------------- IQM intervals


def _trim(n: int) -> tuple[int, int]:
    """``(g, h)``: values trimmed from each end by ``stats.iqm`` (``floor(n / 4)``) and kept."""
    g = n // 4
    return g, n - 2 * g


def _trimmed_parts(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per row: the IQM and the winsorized variance (``ddof=1``) at the IQM's trimming."""
    n = x.shape[-1]
    g, _ = _trim(n)
    ordered = np.sort(x, axis=-1)
    centre = ordered[..., g : n - g].mean(axis=-1)
    if g:
        ordered[..., :g] = ordered[..., g : g + 1]
        ordered[..., n - g :] = ordered[..., n - g - 1 : n - g]
    return centre, ordered.var(axis=-1, ddof=1)


def _yuen_se(winsorized_var: NDArray[np.float64], n: int) -> NDArray[np.float64]:
    _, h = _trim(n)
    return np.sqrt((n - 1) * winsorized_var / (h * (h - 1)))


def _t_interval(x: NDArray[np.float64], se_factor: Callable[[int], float] | None) -> tuple:
    """Trimmed mean +- t(h - 1) * se; ``se_factor(n)`` scales ``s_w`` (None: Yuen's s.e.)."""
    n = x.shape[-1]
    centre, wvar = _trimmed_parts(x)
    _, h = _trim(n)
    se = _yuen_se(wvar, n) if se_factor is None else np.sqrt(wvar) * se_factor(n)
    t = sps.t.ppf(0.5 + CONFIDENCE_LEVEL / 2, h - 1)
    return centre - t * se, centre + t * se


def _boot_chunks(x: NDArray[np.float64], resamples: int, rng: np.random.Generator):
    """Yield ``(rows, resampled)``: per chunk of replications, ``(k, resamples, n)`` resamples."""
    reps, n = x.shape
    step = max(1, 4_000_000 // (resamples * n))
    for start in range(0, reps, step):
        rows = slice(start, min(reps, start + step))
        idx = rng.integers(0, n, size=(rows.stop - rows.start, resamples, n))
        yield rows, np.take_along_axis(x[rows, None, :], idx, axis=-1)


def _percentile(x: NDArray[np.float64], resamples: int, rng: np.random.Generator) -> tuple:
    alpha = (1 - CONFIDENCE_LEVEL) / 2
    low, high = np.empty(x.shape[0]), np.empty(x.shape[0])
    for rows, boot in _boot_chunks(x, resamples, rng):
        theta = np.asarray(stats.iqm(boot, axis=-1))
        low[rows], high[rows] = np.quantile(theta, [alpha, 1 - alpha], axis=-1)
    return low, high


def _bca(x: NDArray[np.float64], resamples: int, rng: np.random.Generator) -> tuple:
    """BCa as in ``scipy.stats.bootstrap(method='BCa')``, bias proportion clipped off 0 and 1."""
    reps, n = x.shape
    theta_hat = np.asarray(stats.iqm(x, axis=-1))
    jack = np.stack([np.asarray(stats.iqm(np.delete(x, i, axis=1), axis=-1)) for i in range(n)], axis=1)
    d = jack.mean(axis=1, keepdims=True) - jack
    with np.errstate(divide="ignore", invalid="ignore"):
        accel = np.nan_to_num((d**3).sum(axis=1) / (6 * ((d**2).sum(axis=1)) ** 1.5))
    alpha = (1 - CONFIDENCE_LEVEL) / 2
    z_alpha = sps.norm.ppf([alpha, 1 - alpha])
    low, high = np.empty(reps), np.empty(reps)
    for rows, boot in _boot_chunks(x, resamples, rng):
        theta = np.asarray(stats.iqm(boot, axis=-1))
        th = theta_hat[rows, None]
        prop = ((theta < th).sum(axis=1) + (theta <= th).sum(axis=1)) / (2 * resamples)
        z0 = sps.norm.ppf(np.clip(prop, 0.5 / resamples, 1 - 0.5 / resamples))
        a = accel[rows]
        for bound, z in zip((low, high), z_alpha, strict=True):
            q = sps.norm.cdf(z0 + (z0 + z) / (1 - a * (z0 + z)))
            bound[rows] = [np.quantile(row, qi) for row, qi in zip(theta, q, strict=True)]
    return low, high


def _bootstrap_t(x: NDArray[np.float64], resamples: int, rng: np.random.Generator) -> tuple:
    """Studentized bootstrap with Yuen's s.e.; a resample with s.e. 0 has T = +-inf (or 0)."""
    reps, n = x.shape
    centre, wvar = _trimmed_parts(x)
    se = _yuen_se(wvar, n)
    alpha = (1 - CONFIDENCE_LEVEL) / 2
    low, high = np.empty(reps), np.empty(reps)
    for rows, boot in _boot_chunks(x, resamples, rng):
        bc, bvar = _trimmed_parts(boot.reshape(-1, n))
        bc, bse = bc.reshape(boot.shape[:2]), _yuen_se(bvar, n).reshape(boot.shape[:2])
        diff = bc - centre[rows, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(bse > 0, diff / bse, np.sign(diff) * np.inf)
        q_low, q_high = np.quantile(t, [alpha, 1 - alpha], axis=-1, method="inverted_cdf")
        s = se[rows]
        with np.errstate(invalid="ignore"):
            low[rows] = np.where(s > 0, centre[rows] - q_high * s, centre[rows])
            high[rows] = np.where(s > 0, centre[rows] - q_low * s, centre[rows])
    return low, high


IQM_METHODS: dict[str, tuple[str, bool]] = {
    "order_statistic": ("[x_(j), x_(n+1-j)], j from Bin(n, 1/2) (stats.order_statistic_interval)", False),
    "percentile_bootstrap": ("percentile bootstrap (rliable's default)", True),
    "bca": ("bias-corrected and accelerated bootstrap", True),
    "bootstrap_t": ("studentized bootstrap, Yuen's trimmed-mean s.e.", True),
    "tukey_mclaughlin": ("trimmed mean +- t(n-2g-1) s_w / ((1 - 2g/n) sqrt(n))", False),
    "yuen": ("trimmed mean +- t(n-2g-1) sqrt((n-1) s_w^2 / (h (h-1)))", False),
}
"""Method -> (description, uses the bootstrap)."""


def iqm_intervals(
    method: str, x: NDArray[np.float64], resamples: int, rng: np.random.Generator
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The ``method``'s 95% interval of the IQM of each row of ``x`` (``(reps, n)``).

    Args:
        method: A key of :data:`IQM_METHODS`.
        x: One simulated study per row.
        resamples: Bootstrap resamples (bootstrap methods only).
        rng: Resampling generator (bootstrap methods only).

    Returns:
        Lower and upper bounds per row.
    """
    if method == "order_statistic":
        return stats.order_statistic_interval(x, confidence_level=CONFIDENCE_LEVEL)
    if method == "percentile_bootstrap":
        return _percentile(x, resamples, rng)
    if method == "bca":
        return _bca(x, resamples, rng)
    if method == "bootstrap_t":
        return _bootstrap_t(x, resamples, rng)
    if method == "tukey_mclaughlin":
        return _t_interval(x, lambda n: math.sqrt(n) / _trim(n)[1])
    if method == "yuen":
        return _t_interval(x, None)
    raise ValueError(f"unknown method {method!r}; use one of {', '.join(IQM_METHODS)}")


def iqm_coverage(
    method: str, distribution: str, n: int, reps: int, seed: int = DEFAULT_SEED, resamples: int = RESAMPLES
) -> Measured:
    """Coverage of the population IQM by one method, with the widths of its intervals.

    Args:
        method: A key of :data:`IQM_METHODS`.
        distribution: A key of :data:`DISTRIBUTIONS`.
        n: Seeds per simulated study.
        reps: Simulated studies.
        seed: Base seed; the studies depend on ``(seed, distribution, n)`` only, so every
            method sees the same studies.
        resamples: Bootstrap resamples per study.

    Returns:
        Coverage, median width in population IQRs, share of unbounded intervals.
    """
    dist = DISTRIBUTIONS[distribution]
    x = dist.sample(_rng(seed, distribution, n), (reps, n))
    low, high = iqm_intervals(method, x, resamples, _rng(seed, distribution, n, method))
    return _measure(low, high, dist.iqm, dist.iqr)


# --------------------------------------------------------------- probability of improvement


@dataclass(frozen=True)
class Scenario:
    """Two distributions of scores (X, Y) with a known ``P(X > Y) + P(X = Y) / 2``.

    Attributes:
        name: Key in the JSON.
        description: What it is, in words.
        sample_x: Draws X (larger is better; times enter negated).
        sample_y: Draws Y.
        truth: The population probability of improvement.
    """

    name: str
    description: str
    sample_x: Sampler
    sample_y: Sampler
    truth: float


def _mixture_truth(fail_x: float, fail_y: float) -> float:
    """P(X > Y) for learn/fail mixtures: sum over the components of Phi(mean gap / sd)."""
    comps = {"fail": (0.0, 1.0), "learn": (10.0, 2.0)}
    wx = {"fail": fail_x, "learn": 1 - fail_x}
    wy = {"fail": fail_y, "learn": 1 - fail_y}
    return sum(
        wx[a] * wy[b] * sps.norm.cdf((comps[a][0] - comps[b][0]) / math.hypot(comps[a][1], comps[b][1]))
        for a in comps
        for b in comps
    )


def _censored_truth() -> float:
    """X sooner than Y: X reaches w.p. 0.8 at Exp(1), Y w.p. 0.5 at 0.5 + Exp(1); horizon 2."""
    horizon = 2.0
    p_x = 0.8 * (1 - math.exp(-horizon))
    p_y = 0.5 * (1 - math.exp(-(horizon - 0.5)))

    def y_later(t: float) -> float:  # P(Y reaches, after t, by the horizon)
        start = max(t, 0.5)
        return 0.5 * (math.exp(-(start - 0.5)) - math.exp(-(horizon - 0.5)))

    both, _ = integrate.quad(lambda t: 0.8 * math.exp(-t) * y_later(t), 0.0, horizon, points=[0.5])
    return both + p_x * (1 - p_y) + 0.5 * (1 - p_x) * (1 - p_y)


def _censored_times(p: float, shift: float) -> Sampler:
    """Negated times to threshold at a common horizon of 2 (not reached: -inf, all tied)."""

    def sample(rng: np.random.Generator, shape: tuple[int, ...]) -> NDArray[np.float64]:
        t = shift + rng.exponential(1.0, shape)
        reached = (rng.random(shape) < p) & (t <= 2.0)
        return np.where(reached, -t, -np.inf)

    return sample


def _lognormal_vs_normal_truth() -> float:
    value, _ = integrate.quad(
        lambda x: sps.norm.cdf((x - 1.0) / 0.5) * sps.lognorm.pdf(x, 1.0), 0.0, np.inf, limit=200
    )
    return value


def _mixture(fail: float) -> Sampler:
    return lambda r, s: np.where(r.random(s) < fail, r.normal(0.0, 1.0, s), r.normal(10.0, 2.0, s))


SCENARIOS = {
    s.name: s
    for s in [
        Scenario(
            "equal normals",
            "X, Y ~ N(0, 1)",
            lambda r, s: r.normal(0, 1, s),
            lambda r, s: r.normal(0, 1, s),
            0.5,
        ),
        Scenario(
            "normal shift 1",
            "X ~ N(1, 1), Y ~ N(0, 1)",
            lambda r, s: r.normal(1, 1, s),
            lambda r, s: r.normal(0, 1, s),
            float(sps.norm.cdf(1 / math.sqrt(2))),
        ),
        Scenario(
            "normal shift 2",
            "X ~ N(2, 1), Y ~ N(0, 1)",
            lambda r, s: r.normal(2, 1, s),
            lambda r, s: r.normal(0, 1, s),
            float(sps.norm.cdf(2 / math.sqrt(2))),
        ),
        Scenario(
            "lognormal vs normal",
            "X ~ exp(N(0, 1)), Y ~ N(1, 0.5^2)",
            lambda r, s: r.lognormal(0, 1, s),
            lambda r, s: r.normal(1.0, 0.5, s),
            _lognormal_vs_normal_truth(),
        ),
        Scenario(
            "learn/fail 20% vs 60%",
            "learn/fail mixtures (fail N(0, 1), learn N(10, 2^2)), X fails 20%, Y 60%",
            _mixture(0.2),
            _mixture(0.6),
            _mixture_truth(0.2, 0.6),
        ),
        Scenario(
            "censored times",
            "sooner to a threshold at a common horizon of 2: X reaches w.p. 0.8 at Exp(1), "
            "Y w.p. 0.5 at 0.5 + Exp(1); runs not reached by 2 tie",
            _censored_times(0.8, 0.0),
            _censored_times(0.5, 0.5),
            _censored_truth(),
        ),
    ]
}
"""The probability of improvement's simulated scenarios, by name."""


def _theta(x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """``P(X > Y) + P(X = Y) / 2`` over the last axis of each (vectorised Mann–Whitney U / nm)."""
    xx, yy = x[..., :, None], y[..., None, :]
    return ((xx > yy) + 0.5 * (xx == yy)).mean(axis=(-2, -1))


def _brunner_munzel(x: NDArray[np.float64], y: NDArray[np.float64]) -> tuple:
    """Brunner–Munzel t interval for P(X > Y) + P(X = Y)/2, clipped to [0, 1]."""
    m, n = x.shape[-1], y.shape[-1]
    ranks = sps.rankdata(np.concatenate([x, y], axis=-1), axis=-1)
    rx, ry = ranks[:, :m], ranks[:, m:]
    ix, iy = sps.rankdata(x, axis=-1), sps.rankdata(y, axis=-1)
    p = (rx.mean(axis=1) - (m + 1) / 2) / n
    vx = ((rx - ix - (rx.mean(axis=1, keepdims=True) - (m + 1) / 2)) ** 2).sum(axis=1) / (m - 1)
    vy = ((ry - iy - (ry.mean(axis=1, keepdims=True) - (n + 1) / 2)) ** 2).sum(axis=1) / (n - 1)
    ax, ay = vx / (m * n * n), vy / (n * m * m)
    with np.errstate(divide="ignore", invalid="ignore"):
        df = np.nan_to_num((ax + ay) ** 2 / (ax**2 / (m - 1) + ay**2 / (n - 1)), nan=1.0)
    t = sps.t.ppf(0.5 + CONFIDENCE_LEVEL / 2, np.maximum(df, 1.0))
    se = np.sqrt(ax + ay)
    return np.clip(p - t * se, 0, 1), np.clip(p + t * se, 0, 1)


def _poi_percentile(x: NDArray[np.float64], y: NDArray[np.float64], resamples: int, rng) -> tuple:
    reps, m = x.shape
    n = y.shape[1]
    alpha = (1 - CONFIDENCE_LEVEL) / 2
    low, high = np.empty(reps), np.empty(reps)
    step = max(1, 2_000_000 // (resamples * m * n))
    for start in range(0, reps, step):
        rows = slice(start, min(reps, start + step))
        k = rows.stop - rows.start
        bx = np.take_along_axis(x[rows, None, :], rng.integers(0, m, (k, resamples, m)), axis=-1)
        by = np.take_along_axis(y[rows, None, :], rng.integers(0, n, (k, resamples, n)), axis=-1)
        low[rows], high[rows] = np.quantile(_theta(bx, by), [alpha, 1 - alpha], axis=-1)
    return low, high


POI_METHODS: dict[str, tuple[str, bool]] = {
    "newcombe": ("Newcombe's score interval, Hanley-McNeil variance (stats.newcombe_interval)", False),
    "percentile_bootstrap": ("percentile bootstrap, X and Y resampled independently", True),
    "brunner_munzel": ("Brunner-Munzel t interval, clipped to [0, 1]", False),
}
"""Method -> (description, uses the bootstrap)."""


def poi_coverage(
    method: str,
    scenario: str,
    m: int,
    n: int,
    reps: int,
    seed: int = DEFAULT_SEED,
    resamples: int = RESAMPLES,
) -> Measured:
    """Coverage of the population probability of improvement by one method.

    Args:
        method: A key of :data:`POI_METHODS`.
        scenario: A key of :data:`SCENARIOS`.
        m: Runs of X per simulated comparison.
        n: Runs of Y.
        reps: Simulated comparisons.
        seed: Base seed; the comparisons depend on ``(seed, scenario, m, n)`` only.
        resamples: Bootstrap resamples per comparison.

    Returns:
        Coverage, median width, share of unbounded intervals (none: all lie in [0, 1]).
    """
    sc = SCENARIOS[scenario]
    rng = _rng(seed, scenario, m, n)
    x, y = sc.sample_x(rng, (reps, m)), sc.sample_y(rng, (reps, n))
    if method == "newcombe":
        low, high = stats.newcombe_interval(_theta(x, y), m, n, CONFIDENCE_LEVEL)
    elif method == "percentile_bootstrap":
        low, high = _poi_percentile(x, y, resamples, _rng(seed, scenario, m, n, method))
    elif method == "brunner_munzel":
        low, high = _brunner_munzel(x, y)
    else:
        raise ValueError(f"unknown method {method!r}; use one of {', '.join(POI_METHODS)}")
    return _measure(low, high, sc.truth, 1.0)


# ---------------------------------------------------------------------------------- driver


def _record(rows: dict, name: str, key: str, measured: Measured) -> None:
    """File one measurement under ``rows[field][name][key]`` (an unbounded width as None)."""
    width = measured.median_width
    for field, value in (
        ("coverage", round(measured.coverage, 4)),
        ("median_width", round(width, 3) if math.isfinite(width) else None),
        ("infinite", round(measured.infinite, 4)),
    ):
        rows.setdefault(field, {}).setdefault(name, {})[key] = value


def _iqm_section(reps: int, boot_reps: int, resamples: int, seed: int, sizes: Sequence[int]) -> dict:
    methods = {}
    for method, (description, boot) in IQM_METHODS.items():
        ns = [n for n in sizes if not boot or n in IQM_BOOT_SIZES]
        r = boot_reps if boot else reps
        rows: dict[str, dict[str, dict[str, float | None]]] = {}
        for name in DISTRIBUTIONS:
            for n in ns:
                _record(rows, name, str(n), iqm_coverage(method, name, n, r, seed, resamples))
            print(f"  iqm {method:22s} {name:16s} done", file=sys.stderr, flush=True)
        methods[method] = {
            "description": description,
            "replications": r,
            "resamples": resamples if boot else None,
            "coverage": rows["coverage"],
            "median_width_in_iqrs": rows["median_width"],
            "unbounded_share": rows["infinite"],
        }
    return {
        "truth": "the population IQM: 2 * integral of the quantile function over [0.25, 0.75]",
        "distributions": {
            name: {"description": d.description, "iqm": round(d.iqm, 6)} for name, d in DISTRIBUTIONS.items()
        },
        "methods": methods,
    }


def _poi_section(reps: int, boot_reps: int, resamples: int, seed: int, sizes: Sequence[int]) -> dict:
    methods = {}
    for method, (description, boot) in POI_METHODS.items():
        pairs = (
            [p for p in POI_BOOT_SIZES if p[0] in sizes] if boot else [(m, n) for m in sizes for n in sizes]
        )
        r = boot_reps if boot else reps
        rows: dict[str, dict[str, dict[str, float | None]]] = {}
        for name in SCENARIOS:
            for m, n in pairs:
                _record(rows, name, f"{m}x{n}", poi_coverage(method, name, m, n, r, seed, resamples))
            print(f"  poi {method:22s} {name:24s} done", file=sys.stderr, flush=True)
        methods[method] = {
            "description": description,
            "replications": r,
            "resamples": resamples if boot else None,
            "coverage": rows["coverage"],
            "median_width": rows["median_width"],
        }
    return {
        "truth": "P(X > Y) + P(X = Y) / 2 of the two distributions, by numerical integration",
        "scenarios": {
            name: {"description": s.description, "truth": round(s.truth, 6)} for name, s in SCENARIOS.items()
        },
        "methods": methods,
    }


def _print_table(title: str, section: dict, keys: Sequence[str]) -> None:
    print(f"\n{title}: coverage of a nominal {CONFIDENCE_LEVEL:.0%} interval")
    print("(* = unbounded in more than half of the simulated studies; worst = lowest bounded figure)")
    for method, body in section["methods"].items():
        cov = body["coverage"]
        unbounded = body.get("unbounded_share", {})
        cols = [k for k in keys if any(k in row for row in cov.values())]
        print(f"\n{method} ({body['description']}; {body['replications']} replications)")
        print(f"{'':24s}" + "".join(f"{k:>8s}" for k in cols))
        worst = dict.fromkeys(cols, math.inf)
        for name, row in cov.items():
            cells = []
            for k in cols:
                if k not in row:
                    cells.append(" " * 8)
                    continue
                star = unbounded.get(name, {}).get(k, 0.0) > 0.5
                cells.append(f"{row[k]:7.3f}" + ("*" if star else " "))
                if not star:
                    worst[k] = min(worst[k], row[k])
            print(f"{name:24s}" + "".join(cells))
        print(
            f"{'worst':24s}"
            + "".join(f"{w:7.3f} " if math.isfinite(w) else f"{'-':>7s} " for w in worst.values())
        )


def markdown_summary(table: dict, iqm_sizes: Sequence[int] = (2, 3, 4, 5, 8, 10, 15, 20)) -> str:
    """The worst coverage per method and sample size, as the markdown table in docs/reports.md.

    Args:
        table: The JSON this script writes.
        iqm_sizes: Seed counts to show for the IQM (the probability of improvement shows
            equal sample sizes 3, 5 and 10).

    Returns:
        Two markdown tables (IQM; probability of improvement); a figure is ``∞`` where more
        than half of the intervals are unbounded.
    """

    def worst(body: dict, key: str) -> str:
        rows = [name for name, row in body["coverage"].items() if key in row]
        if not rows:
            return ""
        unbounded = body.get("unbounded_share", {})
        bounded = [body["coverage"][n][key] for n in rows if unbounded.get(n, {}).get(key, 0.0) <= 0.5]
        return f"{min(bounded):.3f}" if len(bounded) == len(rows) else "∞"

    out = []
    for title, section, keys in (
        ("IQM, seeds", table["iqm"], [str(n) for n in iqm_sizes]),
        ("P(X > Y), runs per side", table["probability_of_improvement"], ["3x3", "5x5", "10x10"]),
    ):
        head = [k.split("x")[0] for k in keys]
        out.append("| " + " | ".join([title, *head]) + " |")
        out.append("|" + "---|" * (len(keys) + 1))
        for method, body in section["methods"].items():
            out.append("| " + " | ".join([f"`{method}`", *(worst(body, k) for k in keys)]) + " |")
        out.append("")
    return "\n".join(out)


def _dumps(value: object, indent: int = 0) -> str:
    """JSON with each innermost mapping (one distribution's figures by size) on one line."""
    if isinstance(value, dict) and value and any(isinstance(v, dict) for v in value.values()):
        pad = " " * (indent + 1)
        items = [f"{pad}{json.dumps(k)}: {_dumps(v, indent + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}"
    return json.dumps(value, ensure_ascii=False)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the simulations, print the tables and write the JSON.

    Args:
        argv: Command-line arguments (default: ``sys.argv[1:]``).

    Returns:
        The exit status.
    """
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUTPUT, help="JSON to write")
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--reps", type=int, default=REPS, help="replications, deterministic methods")
    parser.add_argument("--boot-reps", type=int, default=BOOT_REPS, help="replications, bootstrap methods")
    parser.add_argument("--resamples", type=int, default=RESAMPLES, help="bootstrap resamples")
    parser.add_argument("--quick", action="store_true", help="2000/200 replications at n = 5, 10; no file")
    parser.add_argument(
        "--markdown", action="store_true", help="print the docs' summary of --out; no simulation"
    )
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown_summary(json.loads(args.out.read_text(encoding="utf-8"))))
        return 0
    if args.quick:
        args.reps, args.boot_reps, args.resamples = 2000, 200, 500
    iqm_sizes = (5, 10) if args.quick else IQM_SIZES
    poi_sizes = (5, 10) if args.quick else POI_SIZES
    result = {
        "about": "Coverage of each interval method, measured by simulation; written by "
        "scripts/interval_coverage.py, read by es_bench.protocols.results.stats.measured_coverage.",
        "command": "python scripts/interval_coverage.py",
        "seed": args.seed,
        "confidence_level": CONFIDENCE_LEVEL,
        "iqm": _iqm_section(args.reps, args.boot_reps, args.resamples, args.seed, iqm_sizes),
        "probability_of_improvement": _poi_section(
            args.reps, args.boot_reps, args.resamples, args.seed, poi_sizes
        ),
    }
    _print_table("IQM", result["iqm"], [str(n) for n in IQM_SIZES])
    poi_keys = [f"{n}x{n}" for n in POI_SIZES]
    _print_table("P(X > Y), equal sample sizes", result["probability_of_improvement"], poi_keys)
    if not args.quick:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(_dumps(result) + "\n", encoding="utf-8")
        print(f"\nwrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
