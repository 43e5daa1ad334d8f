"""Statistics against values computed by hand (the arithmetic is in the comments)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from es_bench.protocols.results import stats


class TestIQM:
    def test_multiple_of_four(self):
        # n=8: cut 2 from each end -> mean(3, 4, 5, 6) = 4.5
        assert stats.iqm([8, 1, 7, 2, 6, 3, 5, 4]) == pytest.approx(4.5)

    def test_five_seeds_is_mean_of_middle_three(self):
        # n=5: floor(5/4)=1 cut each end -> mean(2, 3, 4) = 3; the outlier 100 is ignored
        assert stats.iqm([100, 2, 1, 4, 3]) == pytest.approx(3.0)

    def test_nine(self):
        # n=9: floor(9/4)=2 cut each end; sorted 0 0 [0 0 10 10 10] 10 1000 -> 30/5 = 6
        assert stats.iqm([0, 0, 0, 0, 10, 10, 10, 10, 1000]) == pytest.approx(6.0)

    def test_fewer_than_four_is_plain_mean(self):
        # n=3: nothing cut -> (10 + 1 + 4) / 3 = 5
        assert stats.iqm([10, 1, 4]) == pytest.approx(5.0)

    def test_matches_scipy_trim_mean_and_axis(self):
        x = np.arange(24, dtype=float).reshape(3, 8) ** 2
        np.testing.assert_allclose(stats.iqm(x, axis=-1), sps.trim_mean(x, 0.25, axis=-1))
        # row 0 = 0 1 4 9 16 25 36 49 -> mean(4, 9, 16, 25) = 13.5
        assert stats.iqm(x, axis=-1)[0] == pytest.approx(13.5)

    def test_empty_is_nan(self):
        assert math.isnan(stats.iqm([]))


class TestBootstrap:
    def test_single_value_degenerate(self):
        est = stats.iqm_ci([3.0])
        assert (est.value, est.low, est.high) == (3.0, 3.0, 3.0)

    def test_two_values_mean(self):
        # resampled means of {0, 1} are 0, 0.5, 1 with prob 1/4, 1/2, 1/4: the 2.5% and 97.5%
        # quantiles are 0 and 1 (P(no 0 among 4000 resamples) is astronomically small)
        est = stats.bootstrap_ci([0.0, 1.0], np.mean, n_resamples=4000, rng=1)
        assert est.value == 0.5
        assert (est.low, est.high) == (0.0, 1.0)

    def test_stratified_keeps_strata_apart(self):
        # strata {0,0,0} and {10,10,10}: every stratified resample has mean exactly 5;
        # pooling them (unstratified) would give resample means anywhere in [0, 10]
        est = stats.bootstrap_ci([[0.0, 0, 0], [10.0, 10, 10]], np.mean, rng=0)
        assert (est.value, est.low, est.high) == (5.0, 5.0, 5.0)
        pooled = stats.bootstrap_ci(np.array([0.0, 0, 0, 10, 10, 10]), np.mean, rng=0)
        assert pooled.low < 5.0 < pooled.high

    def test_reproducible_with_seed(self):
        x = np.random.default_rng(5).normal(size=10)
        a = stats.iqm_ci(x, rng=7)
        b = stats.iqm_ci(x, rng=7)
        c = stats.iqm_ci(x, rng=8)
        assert a == b
        assert a != c
        assert a.low <= a.value <= a.high

    def test_infinite_values_do_not_produce_nan(self):
        est = stats.bootstrap_ci([1.0, 2.0, math.inf], np.median, rng=0)
        assert est.value == 2.0
        assert est.low == 1.0 and est.high == math.inf

    def test_rejects_nan_and_bad_level(self):
        with pytest.raises(ValueError, match="NaN"):
            stats.iqm_ci([1.0, math.nan])
        with pytest.raises(ValueError, match="confidence_level"):
            stats.iqm_ci([1.0], confidence_level=1.5)

    def test_empty_is_nan_and_formats(self):
        est = stats.iqm_ci([])
        assert math.isnan(est.value) and est.format() == "n/a"
        assert stats.Estimate(12.345, 10.0, 14.5).format(3) == "12.3 [10, 14.5]"

    def test_format_number(self):
        assert stats.format_number(1500.0) == "1,500"  # whole numbers >= 1000: env steps
        assert stats.format_number(1234.5) == "1234"  # 4 significant figures
        assert stats.format_number(25000.4) == "25,000"
        assert stats.format_number(0.000123) == "0.000123"
        assert stats.format_number(math.inf) == "∞" and stats.format_number(math.nan) == "n/a"


class TestTimeToThreshold:
    def test_majority_success(self):
        # sorted 10 20 [30] inf inf -> 30, 3 of 5 reached
        m = stats.median_time_to_threshold([10, 20, math.inf, 30, math.inf])
        assert (m.median, m.n_success, m.n_total) == (30.0, 3, 5)
        assert m.format() == "30 [3/5]"

    def test_minority_success_is_infinite(self):
        m = stats.median_time_to_threshold([10, math.inf, None])
        assert m.median == math.inf and not m.reached
        assert m.format() == "not reached [1/3]"

    def test_even_counts(self):
        # exactly half reached: middle pair (20, inf) -> inf
        assert stats.median_time_to_threshold([10, 20, math.inf, math.inf]).median == math.inf
        # 3 of 4: middle pair (20, 30) -> 25
        assert stats.median_time_to_threshold([30, 10, math.inf, 20]).median == 25.0

    def test_empty_and_negative(self):
        assert stats.median_time_to_threshold([]).format() == "n/a"
        with pytest.raises(ValueError, match=">= 0"):
            stats.median_time_to_threshold([-1.0])

    def test_kaplan_meier_hand_computed(self):
        # runs: success at 2, success at 3, censored at 3, success at 5
        # t=2: 4 at risk, 1 event -> S = 3/4; t=3: 3 at risk (3, 3, 5), 1 event -> S = 3/4*2/3 = 1/2
        # t=5: 1 at risk, 1 event -> S = 0; median = first t with S <= 1/2 = 3
        km = stats.kaplan_meier([2, 3, 3, 5], [True, True, False, True])
        np.testing.assert_allclose(km.times, [2, 3, 5])
        np.testing.assert_allclose(km.survival, [0.75, 0.5, 0.0])
        assert km.median == 3.0

    def test_kaplan_meier_never_below_half(self):
        km = stats.kaplan_meier([4, 9, 9], [True, False, False])
        np.testing.assert_allclose(km.survival, [2 / 3])
        assert km.median == math.inf


class TestSuccessRate:
    def test_wilson_three_of_five(self):
        # z = 1.959964, p = 0.6, n = 5: centre = (p + z^2/2n) / (1 + z^2/n) = 0.98415/1.76829
        # = 0.55655; half-width = z sqrt(p(1-p)/n + z^2/4n^2) / (1 + z^2/n) = 0.32583
        est = stats.success_rate(3, 5)
        assert est.value == pytest.approx(0.6)
        assert est.low == pytest.approx(0.55655 - 0.32583, abs=1e-4)
        assert est.high == pytest.approx(0.55655 + 0.32583, abs=1e-4)

    def test_exact_zero_of_five(self):
        # Clopper-Pearson upper bound for 0/n: 1 - (alpha/2)^(1/n) = 1 - 0.025^(1/5) = 0.52182
        est = stats.success_rate(0, 5, method="exact")
        assert est.low == 0.0
        assert est.high == pytest.approx(1 - 0.025 ** (1 / 5))

    def test_bad_counts(self):
        assert math.isnan(stats.success_rate(0, 0).value)
        with pytest.raises(ValueError):
            stats.success_rate(6, 5)


class TestProbabilityOfImprovement:
    def test_hand_computed_with_tie(self):
        # x = 3, 5 vs y = 1, 3, 4: 3>1 (1), 3=3 (0.5), 3<4 (0), 5 beats all (3) -> 4.5/6 = 0.75
        assert stats.probability_of_improvement([3, 5], [1, 3, 4]) == pytest.approx(0.75)
        u = sps.mannwhitneyu([3, 5], [1, 3, 4]).statistic
        assert u / 6 == pytest.approx(0.75)

    def test_censored_times_lower_is_better(self):
        # x = 10, inf vs y = 20, inf (times): 10<20 (1), 10<inf (1), inf>20 (0), inf=inf (0.5)
        # -> 2.5/4 = 0.625
        p = stats.probability_of_improvement([10, math.inf], [20, math.inf], lower_is_better=True)
        assert p == pytest.approx(0.625)

    def test_strata_are_averaged(self):
        # stratum 1: 1 > 0 -> 1; stratum 2: 2 < 3 -> 0; mean 0.5
        assert stats.probability_of_improvement([[1.0], [2.0]], [[0.0], [3.0]]) == 0.5

    def test_ci(self):
        est = stats.probability_of_improvement_ci([5.0, 6, 7], [1.0, 2, 3], rng=0)
        assert (est.value, est.low, est.high) == (1.0, 1.0, 1.0)
        x = np.random.default_rng(0).normal(0.5, 1, size=8)
        y = np.random.default_rng(1).normal(0.0, 1, size=8)
        a = stats.probability_of_improvement_ci(x, y, rng=3)
        assert a == stats.probability_of_improvement_ci(x, y, rng=3)
        assert 0.0 <= a.low <= a.value <= a.high <= 1.0

    def test_mismatched_strata(self):
        with pytest.raises(ValueError, match="strata"):
            stats.probability_of_improvement([[1.0], [2.0]], [[0.0]])
