"""The intervals' coverage, by simulation: they hold at the seed counts studies run.

The simulations are those of ``scripts/interval_coverage.py`` (loaded from the file), with the
same seeds, so a figure recomputed here must equal the one in the committed JSON that the
tables read. Truths are population values: the 25%-trimmed mean of each distribution, and
``P(X > Y) + P(X = Y) / 2`` of each pair.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize
from scipy import stats as sps

from es_bench.protocols.results import stats

SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "interval_coverage.py"


def _load_script():
    spec = importlib.util.spec_from_file_location("interval_coverage", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve their module
    spec.loader.exec_module(module)
    return module


ic = _load_script()
TABLE = stats.coverage_table()
IQM_TABLE = TABLE["iqm"]["methods"]
POI_TABLE = TABLE["probability_of_improvement"]["methods"]
SKEWED = ["lognormal", "learn/fail 20%", "learn/fail 30%", "learn/fail 50%"]


def test_population_iqm_by_hand():
    # normal: symmetric -> 0. lognormal: E[e^Z; a < Z < b] = e^(1/2) (Phi(b - 1) - Phi(a - 1)),
    # a, b = -+0.6745 the quartiles of Z, so IQM = 2 e^(1/2) (Phi(-0.3255) - Phi(-1.6745)) = 1.0729
    assert ic.DISTRIBUTIONS["normal"].iqm == pytest.approx(0.0, abs=1e-10)
    q = sps.norm.ppf(0.75)
    expected = 2 * math.exp(0.5) * (sps.norm.cdf(q - 1) - sps.norm.cdf(-q - 1))
    assert ic.DISTRIBUTIONS["lognormal"].iqm == pytest.approx(expected, rel=1e-9)
    # a mixture against a large sample's 25%-trimmed mean
    big = ic.DISTRIBUTIONS["learn/fail 30%"].sample(np.random.default_rng(0), (2_000_000,))
    assert ic.DISTRIBUTIONS["learn/fail 30%"].iqm == pytest.approx(sps.trim_mean(big, 0.25), abs=0.01)


@pytest.mark.parametrize("n", [5, 10])
@pytest.mark.parametrize("distribution", ["normal", "lognormal"])
def test_iqm_interval_covers_normal_and_skewed(distribution, n):
    reps = IQM_TABLE["order_statistic"]["replications"]
    coverage = ic.iqm_coverage("order_statistic", distribution, n, reps, TABLE["seed"]).coverage
    assert coverage >= stats.ACCEPTED_COVERAGE
    # the committed table is what the script computes
    assert round(coverage, 4) == IQM_TABLE["order_statistic"]["coverage"][distribution][str(n)]


@pytest.mark.parametrize("n", [5, 10])
@pytest.mark.parametrize("distribution", list(ic.DISTRIBUTIONS))
def test_iqm_coverage_matches_the_binomial_formula(distribution, n):
    # [x_(j), x_(n+1-j)] covers theta iff j <= #{x < theta} <= n - j, and #{x < theta} is
    # Bin(n, F(theta)): the simulation must agree with that exact figure (within 4 s.e.)
    dist = ic.DISTRIBUTIONS[distribution]
    u = optimize.brentq(lambda p: dist.ppf(p) - dist.iqm, 1e-9, 1 - 1e-9, xtol=1e-12)
    j = stats.order_statistic_rank(n)
    exact = sps.binom.cdf(n - j, n, u) - sps.binom.cdf(j - 1, n, u)
    measured = IQM_TABLE["order_statistic"]["coverage"][distribution][str(n)]
    reps = IQM_TABLE["order_statistic"]["replications"]
    assert measured == pytest.approx(exact, abs=4 * math.sqrt(exact * (1 - exact) / reps) + 1e-4)


def test_learn_fail_at_five_seeds_is_below_target_and_the_tables_say_so():
    # with 30% of seeds failing, F(IQM) = 0.42 and the range of 5 covers the IQM
    # 1 - 0.42^5 - 0.58^5 = 92% of the time: no method reaches 93% there, so the cell shows it
    worst = stats.measured_coverage("iqm", "order_statistic", 5)
    assert worst == min(IQM_TABLE["order_statistic"]["coverage"][d]["5"] for d in ic.DISTRIBUTIONS)
    assert worst < stats.ACCEPTED_COVERAGE
    # no other method reaches 93% there with a bounded interval (the bootstrap-t's "covers"
    # because a resample of 5 with a zero standard error makes its interval unbounded)
    for method, body in IQM_TABLE.items():
        cov, unbounded = (
            body["coverage"]["learn/fail 30%"]["5"],
            body["unbounded_share"]["learn/fail 30%"]["5"],
        )
        assert cov < stats.ACCEPTED_COVERAGE or unbounded > 0.5, method
    est = stats.iqm_ci([1.0, 2.0, 3.0, 10.0, 11.0])
    assert est.format().endswith(f"({math.floor(100 * worst)}% CI)")
    # at 10 seeds every simulated distribution is covered at least 93%: no mark
    assert stats.measured_coverage("iqm", "order_statistic", 10) >= stats.ACCEPTED_COVERAGE
    assert stats.iqm_ci(np.arange(10.0)).format() == "4.5 [1, 8]"


def test_the_old_percentile_bootstrap_falls_short_at_five_seeds():
    # rliable's percentile bootstrap, the tables' former interval: about 90% at 5 seeds
    coverage = ic.iqm_coverage(
        "percentile_bootstrap", "normal", 5, 2000, TABLE["seed"], resamples=500
    ).coverage
    assert coverage < stats.ACCEPTED_COVERAGE
    assert IQM_TABLE["percentile_bootstrap"]["coverage"]["normal"]["5"] < stats.ACCEPTED_COVERAGE


@pytest.mark.parametrize("size", [5, 10])
@pytest.mark.parametrize("scenario", list(ic.SCENARIOS))
def test_probability_of_improvement_interval_covers(scenario, size):
    reps = POI_TABLE["newcombe"]["replications"]
    coverage = ic.poi_coverage("newcombe", scenario, size, size, reps, TABLE["seed"]).coverage
    assert coverage >= stats.ACCEPTED_COVERAGE
    assert round(coverage, 4) == POI_TABLE["newcombe"]["coverage"][scenario][f"{size}x{size}"]


def test_the_old_bootstrap_of_the_probability_of_improvement_falls_short():
    # with a clear difference (truth 0.92) 5 vs 5 often wins every pair; the bootstrap then
    # says [1, 1] and misses
    coverage = ic.poi_coverage(
        "percentile_bootstrap", "normal shift 2", 5, 5, 1000, TABLE["seed"], 500
    ).coverage
    assert coverage < 0.8


def test_scenario_truths_by_hand():
    assert ic.SCENARIOS["normal shift 1"].truth == pytest.approx(sps.norm.cdf(1 / math.sqrt(2)))
    # censored times: a big simulation of the same pair agrees with the integral
    sc = ic.SCENARIOS["censored times"]
    rng = np.random.default_rng(1)
    x, y = sc.sample_x(rng, (400_000,)), sc.sample_y(rng, (400_000,))
    mc = np.mean((x > y) + 0.5 * (x == y))
    assert sc.truth == pytest.approx(mc, abs=0.004)


def test_the_table_covers_the_sizes_the_tables_use():
    order = IQM_TABLE["order_statistic"]
    assert set(order["coverage"]) == set(ic.DISTRIBUTIONS) == {"normal", *SKEWED}
    assert all(set(row) == {str(n) for n in range(2, 21)} for row in order["coverage"].values())
    newcombe = POI_TABLE["newcombe"]["coverage"]
    assert set(newcombe) == set(ic.SCENARIOS)
    assert all(len(row) == 11 * 11 for row in newcombe.values())
    assert TABLE["confidence_level"] == 0.95


@pytest.mark.slow
def test_the_script_regenerates_the_committed_table(tmp_path):
    """The whole simulation (a few minutes): the committed JSON is exactly what it writes."""
    out = tmp_path / "coverage.json"
    assert ic.main(["--out", str(out)]) == 0
    assert json.loads(out.read_text()) == TABLE
