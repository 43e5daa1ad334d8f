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
        est = stats.bootstrap_ci([3.0])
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
        a = stats.iqm_ci(x, method="percentile_bootstrap", rng=7)
        b = stats.iqm_ci(x, method="percentile_bootstrap", rng=7)
        c = stats.iqm_ci(x, method="percentile_bootstrap", rng=8)
        assert a == b
        assert a != c
        assert a.low <= a.value <= a.high
        # its measured coverage travels with it (10 seeds, from the committed table)
        assert a.coverage == stats.measured_coverage("iqm", "percentile_bootstrap", 10)

    def test_infinite_values_do_not_produce_nan(self):
        est = stats.bootstrap_ci([1.0, 2.0, math.inf], np.median, rng=0)
        assert est.value == 2.0
        assert est.low == 1.0 and est.high == math.inf

    def test_rejects_nan_and_bad_level(self):
        with pytest.raises(ValueError, match="NaN"):
            stats.iqm_ci([1.0, math.nan])
        with pytest.raises(ValueError, match="confidence_level"):
            stats.iqm_ci([1.0], confidence_level=1.5)
        with pytest.raises(ValueError, match="unknown IQM interval method 'bca'"):
            stats.iqm_ci([1.0, 2.0], method="bca")

    def test_empty_is_nan_and_formats(self):
        est = stats.iqm_ci([])
        assert math.isnan(est.value) and est.format() == "n/a"
        assert stats.Estimate(12.345, 10.0, 14.5, coverage=0.95).format(3) == "12.3 [10, 14.5]"

    def test_format_says_when_coverage_falls_short(self):
        # 0.93 is accepted; below it the measured coverage, rounded down, follows the interval
        assert stats.Estimate(2.0, 1.0, 3.0, coverage=0.93).format() == "2 [1, 3]"
        assert stats.Estimate(2.0, 1.0, 3.0, coverage=0.9299).format() == "2 [1, 3] (92% CI)"
        assert stats.Estimate(1.8, 0.8, 2.8, coverage=0.5).format() == "1.8 [0.8, 2.8] (50% CI)"
        assert stats.Estimate(2.0, 1.0, 3.0).format() == "2 [1, 3] (coverage not measured)"
        assert stats.Estimate(3.0, math.nan, math.nan).format() == "3 (no CI)"

    def test_format_number(self):
        assert stats.format_number(1500.0) == "1,500"  # whole numbers >= 1000: env steps
        assert stats.format_number(1234.5) == "1234"  # 4 significant figures
        assert stats.format_number(25000.4) == "25,000"
        assert stats.format_number(0.000123) == "0.000123"
        assert stats.format_number(math.inf) == "∞" and stats.format_number(math.nan) == "n/a"


class TestOrderStatisticInterval:
    def test_ranks_hand_computed(self):
        # j grows when P(Bin(n, 1/2) <= j) <= 0.025: n=9: P(<=1) = 10/512 = 0.0195 -> j=2,
        # P(<=2) = 46/512 = 0.090 stops; n=12: P(<=2) = 79/4096 = 0.0193 -> 3, P(<=3) = 0.073;
        # n=20: P(<=5) = 21700/2^20 = 0.0207 -> 6, P(<=6) = 0.0577; n<=8: P(<=1) >= 9/256 -> 1
        assert [stats.order_statistic_rank(n) for n in range(1, 9)] == [1] * 8
        assert (stats.order_statistic_rank(9), stats.order_statistic_rank(11)) == (2, 2)
        assert (stats.order_statistic_rank(12), stats.order_statistic_rank(20)) == (3, 6)
        # at 90% the tail is 0.05: n=8, P(<=1) = 9/256 = 0.035 -> j=2 (P(<=2) = 37/256 stops)
        assert stats.order_statistic_rank(8, confidence_level=0.90) == 2
        with pytest.raises(ValueError, match="n must be >= 1"):
            stats.order_statistic_rank(0)

    def test_interval_is_the_range_at_five_and_drops_one_each_end_at_ten(self):
        est = stats.iqm_ci([100.0, 2, 1, 4, 3])
        assert (est.value, est.low, est.high) == (3.0, 1.0, 100.0)
        x = np.random.default_rng(3).permutation(np.arange(10.0))
        est = stats.iqm_ci(x)
        # n=10: IQM = mean of 2..7 = 4.5; j=2 -> [x_(2), x_(9)] = [1, 8]
        assert (est.value, est.low, est.high) == (4.5, 1.0, 8.0)

    def test_vectorised_matches_one_at_a_time(self):
        x = np.random.default_rng(0).lognormal(size=(7, 12))
        low, high = stats.order_statistic_interval(x, axis=1)
        for row, lo, hi in zip(x, low, high, strict=True):
            est = stats.iqm_ci(row)
            assert (est.low, est.high) == (lo, hi)
            assert est.low <= est.value <= est.high
        low_t, high_t = stats.order_statistic_interval(x.T, axis=0)
        np.testing.assert_array_equal(low_t, low)
        np.testing.assert_array_equal(high_t, high)

    def test_deterministic_and_carries_its_measured_coverage(self):
        x = [3.0, 9.0, 4.0, 7.0, 5.0]
        a = stats.iqm_ci(x)
        assert a == stats.iqm_ci(x, rng=123)  # no resampling: the seed is irrelevant
        assert a.coverage == stats.measured_coverage("iqm", "order_statistic", 5)
        assert a.coverage is not None and 0.0 < a.coverage <= 1.0

    def test_one_value_has_no_interval_and_strata_are_refused(self):
        est = stats.iqm_ci([3.0])
        assert est.value == 3.0 and math.isnan(est.low) and est.format() == "3 (no CI)"
        with pytest.raises(ValueError, match="order-statistic interval needs one sample; got 2 strata"):
            stats.iqm_ci([[1.0, 2.0], [3.0, 4.0]])
        est = stats.iqm_ci([[0.0, 0, 0], [10.0, 10, 10]], method="percentile_bootstrap")
        assert (est.value, est.low, est.high) == (5.0, 5.0, 5.0)

    def test_measured_coverage_lookup(self):
        table = stats.coverage_table()
        per_dist = table["iqm"]["methods"]["order_statistic"]["coverage"]
        assert stats.measured_coverage("iqm", "order_statistic", 5) == min(r["5"] for r in per_dist.values())
        assert stats.measured_coverage("iqm", "order_statistic", 500) is None  # not simulated
        assert stats.measured_coverage("iqm", "order_statistic", 5, confidence_level=0.9) is None
        assert stats.measured_coverage("iqm", "no_such_method", 5) is None
        assert stats.iqm_ci(np.arange(500.0)).format().endswith("(coverage not measured)")


class TestCommonHorizon:
    def test_hand_computed(self):
        # X reached at 10, 30, 50; Y reached at 20 and 35, and one run stopped at 40 unreached:
        # the horizon is 40, so X's crossing at 50 counts as not reached there
        x = ([10.0, 30.0, 50.0], [True, True, True])
        y = ([20.0, 40.0, 35.0], [True, False, True])
        h = stats.common_horizon(x, y)
        assert h == 40.0
        np.testing.assert_array_equal(stats.truncate_at_horizon(*x, h), [10, 30, math.inf])
        np.testing.assert_array_equal(stats.truncate_at_horizon(*y, h), [20, math.inf, 35])

    def test_probability_of_improvement_at_the_horizon(self):
        # at the horizon 40: X = 10, 30, inf; Y = 20, inf, 35 (lower is better)
        # 10 beats all three (3); 30 loses to 20, beats inf and 35 (2); inf loses to 20 and 35
        # and ties inf (0.5) -> 5.5 / 9. Without the horizon X's 50 would "beat" Y's run that
        # stopped at 40, giving 6 / 9.
        x = stats.truncate_at_horizon([10.0, 30.0, 50.0], [True] * 3, 40.0)
        y = stats.truncate_at_horizon([20.0, 40.0, 35.0], [True, False, True], 40.0)
        assert stats.probability_of_improvement(x, y, lower_is_better=True) == pytest.approx(5.5 / 9)
        naive = stats.probability_of_improvement([10, 30, 50], [20, math.inf, 35], lower_is_better=True)
        assert naive == pytest.approx(6 / 9)

    def test_no_censored_run_means_no_truncation(self):
        assert stats.common_horizon(([5.0, 7.0], [True, True])) == math.inf
        np.testing.assert_array_equal(stats.truncate_at_horizon([5.0, 7.0], [True, True], math.inf), [5, 7])
        # a run reaching the threshold exactly at the horizon has reached it
        np.testing.assert_array_equal(
            stats.truncate_at_horizon([7.0, 7.0], [True, False], 7.0), [7, math.inf]
        )
        with pytest.raises(ValueError, match="differ in length"):
            stats.common_horizon(([1.0, 2.0], [True]))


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

    def test_ci_all_pairs_won(self):
        # 3 vs 3, every pair won: theta = 1, upper bound 1; the lower bound solves
        # (1 - t)^2 = z^2 V(t), V from Hanley-McNeil with N* = 3 (checked in TestNewcombe)
        est = stats.probability_of_improvement_ci([5.0, 6, 7], [1.0, 2, 3])
        low, _ = stats.newcombe_interval(1.0, 3, 3)
        assert (est.value, est.low, est.high) == (1.0, float(low), 1.0)
        assert 0.4 < est.low < 0.7  # not the bootstrap's degenerate [1, 1]
        assert est.coverage == stats.measured_coverage("probability_of_improvement", "newcombe", 3, 3)

    def test_ci_deterministic_and_bootstrap_still_available(self):
        x = np.random.default_rng(0).normal(0.5, 1, size=8)
        y = np.random.default_rng(1).normal(0.0, 1, size=8)
        a = stats.probability_of_improvement_ci(x, y)
        assert a == stats.probability_of_improvement_ci(x, y, rng=99)
        assert 0.0 <= a.low <= a.value <= a.high <= 1.0
        b = stats.probability_of_improvement_ci(x, y, method="percentile_bootstrap", rng=3)
        assert b == stats.probability_of_improvement_ci(x, y, method="percentile_bootstrap", rng=3)
        assert b.value == a.value
        strata = stats.probability_of_improvement_ci(
            [[1.0, 2], [3.0, 4]], [[0.0, 1], [5.0, 6]], method="percentile_bootstrap"
        )
        assert strata.value == pytest.approx(0.5 * (3.5 / 4) + 0.5 * 0.0)
        with pytest.raises(ValueError, match="Newcombe's interval is for one stratum; got 2 strata"):
            stats.probability_of_improvement_ci([[1.0, 2], [3.0, 4]], [[0.0, 1], [5.0, 6]])

    def test_mismatched_strata(self):
        with pytest.raises(ValueError, match="strata"):
            stats.probability_of_improvement([[1.0], [2.0]], [[0.0]])


class TestNewcombe:
    def test_one_run_each_is_wilsons_interval_for_one_trial(self):
        # m = n = 1: N* = 1, so V(t) = t (1 - t): the Wilson score interval of 1 success in 1
        # trial, lower bound 1 / (1 + z^2) = 1 / (1 + 1.959964^2) = 0.206543
        low, high = stats.newcombe_interval(1.0, 1, 1)
        assert float(low) == pytest.approx(1 / (1 + 1.959963984540054**2), abs=1e-12)
        assert float(high) == 1.0
        wilson = stats.success_rate(1, 1)
        assert float(low) == pytest.approx(wilson.low, abs=1e-9)

    @pytest.mark.parametrize(("theta", "m", "n"), [(1.0, 5, 5), (0.5, 5, 5), (0.75, 3, 7), (0.0, 10, 10)])
    def test_bounds_are_the_roots_of_the_score_equation(self, theta, m, n):
        # (theta_hat - t)^2 = z^2 V(t) multiplied by (2 - t)(1 + t) is a quartic in t; its real
        # roots in [0, 1] on either side of theta_hat are the bounds
        z2 = 1.959963984540054**2
        half = (m + n) / 2
        P = np.polynomial.Polynomial
        t = P([0, 1])
        lhs = (theta - t) ** 2 * (2 - t) * (1 + t)
        rhs = z2 / (m * n) * t * (1 - t) * ((2 - t) * (1 + t) + (half - 1) * (1 + 2 * t - 2 * t**2))
        roots = [r.real for r in (lhs - rhs).roots() if abs(r.imag) < 1e-9 and -1e-9 <= r.real <= 1 + 1e-9]
        low, high = stats.newcombe_interval(theta, m, n)
        expect_low = 0.0 if theta == 0 else max(r for r in roots if r < theta - 1e-12)
        expect_high = 1.0 if theta == 1 else min(r for r in roots if r > theta + 1e-12)
        assert float(low) == pytest.approx(expect_low, abs=1e-10)
        assert float(high) == pytest.approx(expect_high, abs=1e-10)

    def test_symmetric_and_vectorised(self):
        thetas = np.linspace(0, 1, 21)
        low, high = stats.newcombe_interval(thetas, 4, 6)
        low_r, high_r = stats.newcombe_interval(1 - thetas, 6, 4)
        np.testing.assert_allclose(low, 1 - high_r, atol=1e-12)
        np.testing.assert_allclose(high, 1 - low_r, atol=1e-12)
        assert (low <= thetas).all() and (thetas <= high).all()
        assert (np.diff(low) > 0).all() and (np.diff(high) > 0).all()

    def test_rejects_bad_input(self):
        with pytest.raises(ValueError, match="at least one run"):
            stats.newcombe_interval(0.5, 0, 3)
        with pytest.raises(ValueError, match=r"\[0, 1\]"):
            stats.newcombe_interval(1.5, 3, 3)
